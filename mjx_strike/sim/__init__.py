"""Simulation models: the UR5 table model (``ur5_table.xml``, package data) and the MJX and plain-MuJoCo
models built from it, with per-environment object parameters."""
