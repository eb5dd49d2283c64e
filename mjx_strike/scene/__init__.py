"""Scenes: the schema with its validation and JSON files, the shipped scene set (``paper12.json``,
package data) and perturbed replicas of a scene."""
