"""Fixtures shared by several test modules."""

import pytest

from mjx_strike.scene.schema import Obstacle, Scene


@pytest.fixture(scope="session")
def blocked_scene():
    """A cube right behind the target's -x face: pushing +x (action 0) would bring the tip down on it."""
    return Scene(
        "blocked",
        (0.10, 0.10, 0.03),
        (0.0, 0.0, 0.0),
        (0.15, 0.0, 0.0),
        (Obstacle("cube", (0.05, 0.05, 0.04), (-0.085, 0.0, 0.0)),),
    )
