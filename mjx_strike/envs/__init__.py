"""Environments: the batched MJX strike environment, its plain-MuJoCo twin with the whole arm, and
``rollout`` for user JAX code."""
