"""The table and the shapes on it: one shape kind, one size convention, one bounding radius.

The table frame has its origin at the centre of the table top, x to the right, y away from the
robot, z up; the top spans x, y in [-TABLE_HALF_EXTENT, TABLE_HALF_EXTENT].

Every object's size is a 3-vector of its bounding box's extents in its own frame, except that a
cylinder gives its radius where a box gives its full length and breadth:

- box (the target, a scene's "cube" and "cuboid"): (length, breadth, height);
- cylinder: (radius, radius, height).

The simulation models, the height maps, the strike rules and both environments read sizes this
way. A scene (its file and its ``Obstacle``) writes a cylinder as [radius, height]; the twin's
``scene_to_params`` is where that becomes [radius, radius, height].
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp
import numpy as np

TABLE_HALF_EXTENT = 0.25


class ShapeKind(enum.IntEnum):
    """What the physics and the height map distinguish: a box or a cylinder."""

    BOX = 0
    CYLINDER = 1


# A scene's shape names; a cube is a box whose length equals its breadth.
SHAPE_NAMES = ("cube", "cuboid", "cylinder")
KIND_OF_SHAPE = {"cube": ShapeKind.BOX, "cuboid": ShapeKind.BOX, "cylinder": ShapeKind.CYLINDER}


def bounding_radius(kind, size):
    """Largest distance from an object's centre to its footprint's boundary: half the diagonal of
    a box, the radius of a cylinder. ``kind`` [...] and ``size`` [..., 3] (JAX or NumPy arrays,
    or a Python kind and size) broadcast over leading axes."""
    if isinstance(size, jax.Array):
        box = jnp.linalg.norm(size[..., :2], axis=-1) / 2
        return jnp.where(jnp.asarray(kind) == ShapeKind.BOX, box, size[..., 0])
    # On the host the C library's hypot, as the planner has always computed it (bit for bit).
    size = np.asarray(size, float)
    box = 0.5 * np.hypot(size[..., 0], size[..., 1])
    return np.where(np.asarray(kind) == ShapeKind.BOX, box, size[..., 0])
