"""Top-down height maps of the tabletop, rasterised analytically from poses and sizes.

Image convention (the picture a camera above the table sees, robot at the bottom):

- The image covers the table square x, y in [-half_extent, half_extent] of the table frame
  (origin at the centre of the table top, x right, y away from the robot, z up).
- ``hmap[row, col]``: row 0 is the far edge y = +half_extent (top of the picture) and rows go
  towards -y; column 0 is the left edge x = -half_extent and columns go towards +x.
- Pixel centres: ``x = -h + (col + 0.5) * (2h / resolution)`` and
  ``y = +h - (row + 0.5) * (2h / resolution)``.
- A pixel holds the largest top height (in metres above the table top, z = 0) of the objects
  whose footprint covers the pixel centre, or 0 where only the table is seen. Objects rest flat
  on the table, so an object's top is at z = height.

Objects are described by arrays over K slots (target plus obstacles, padded as needed):
``shape_kinds`` int32 [K] (``shapes.ShapeKind``), ``poses`` [K, 3] = (x, y, yaw), ``sizes`` [K, 3]
in the convention of ``shapes``, ``valid`` bool [K] (absent slots contribute nothing).

Everything is jax.numpy in float32 and jit/vmap-clean; ``resolution`` and ``half_extent`` are
static Python numbers.
"""

import jax.numpy as jnp

from mjx_strike.core.shapes import TABLE_HALF_EXTENT, ShapeKind

# The side of every height map, in pixels: what the environments render and the network reads.
HEIGHTMAP_RESOLUTION = 224
# The kinds under this module's former names, which the training tests build observations with.
SHAPE_BOX, SHAPE_CYLINDER = ShapeKind.BOX, ShapeKind.CYLINDER


def _pixel_axes(resolution, half_extent):
    """Column x coordinates [R] (increasing) and row y coordinates [R] (decreasing)."""
    pixel_size = 2.0 * half_extent / resolution
    offsets = (jnp.arange(resolution, dtype=jnp.float32) + 0.5) * pixel_size
    xs = -half_extent + offsets
    ys = half_extent - offsets
    return xs, ys


def render_heightmap(shape_kinds, poses, sizes, valid, resolution=HEIGHTMAP_RESOLUTION, half_extent=TABLE_HALF_EXTENT):
    """Height map float32 [resolution, resolution] of K boxes and cylinders (see module docstring)."""
    shape_kinds = jnp.asarray(shape_kinds, dtype=jnp.int32)
    poses = jnp.asarray(poses, dtype=jnp.float32)
    sizes = jnp.asarray(sizes, dtype=jnp.float32)
    valid = jnp.asarray(valid, dtype=bool)

    xs, ys = _pixel_axes(resolution, half_extent)

    def per_object(values):
        return values[:, None, None]

    # Offsets are separable (x varies along columns, y along rows), so only [K, R, R] is formed
    # by the broadcast below and XLA fuses it into the final max.
    dx = xs[None, None, :] - per_object(poses[:, 0])
    dy = ys[None, :, None] - per_object(poses[:, 1])
    cos_yaw = per_object(jnp.cos(poses[:, 2]))
    sin_yaw = per_object(jnp.sin(poses[:, 2]))
    # Pixel centre in the object's frame: rotate the world offset by -yaw.
    u = cos_yaw * dx + sin_yaw * dy
    v = cos_yaw * dy - sin_yaw * dx

    half_length = per_object(0.5 * sizes[:, 0])
    half_breadth = per_object(0.5 * sizes[:, 1])
    radius = per_object(sizes[:, 0])
    inside_box = (jnp.abs(u) <= half_length) & (jnp.abs(v) <= half_breadth)
    inside_cylinder = u * u + v * v <= radius * radius
    is_cylinder = per_object(shape_kinds == ShapeKind.CYLINDER)
    covered = jnp.where(is_cylinder, inside_cylinder, inside_box) & per_object(valid)

    heights = jnp.where(covered, per_object(sizes[:, 2]), 0.0)
    return jnp.max(heights, axis=0, initial=0.0).astype(jnp.float32)

