"""What a policy observes, for both engines: pure ``jax.numpy`` functions of the object poses.

"lowlevel": the vector (x, y, yaw of the target, then of the goal) [6]. "global": a dict of that
vector, the scene geometry the height map is drawn from (``object_kinds`` [K], ``object_poses``
[K, 3], ``object_sizes`` [K, 3]; the target first) and, where asked for, the height map
[R, R, 1] itself.
"""

import jax.numpy as jnp

from mjx_strike.core import heightmap as heightmap_lib
from mjx_strike.core.shapes import ShapeKind
from mjx_strike.core.tasks import LOWLEVEL


def scene_geometry(target, obstacles, target_size, obstacle_kinds, obstacle_sizes):
    """Kinds [K], poses [K, 3] and sizes [K, 3] of the target (a box) and the obstacles."""
    kinds = jnp.concatenate([jnp.asarray([ShapeKind.BOX]), jnp.asarray(obstacle_kinds)]).astype(jnp.int32)
    poses = jnp.concatenate([target[None], obstacles])
    sizes = jnp.concatenate([target_size[None], obstacle_sizes])
    return kinds, poses, sizes


def heightmap(kinds, poses, sizes):
    """The height map [R, R, 1] of one scene's geometry, with the channel axis the network reads."""
    valid = jnp.ones(kinds.shape, bool)
    return heightmap_lib.render_heightmap(kinds, poses, sizes, valid)[..., None]


def observe(task, render_heightmap, target, obstacles, goal, target_size, obstacle_kinds, obstacle_sizes):
    """The observation of ``task`` for the target's and obstacles' poses and the goal (see the
    module docstring); ``render_heightmap`` False leaves the height map out."""
    vector = jnp.concatenate([target, goal])
    if task == LOWLEVEL:
        return vector
    kinds, poses, sizes = scene_geometry(target, obstacles, target_size, obstacle_kinds, obstacle_sizes)
    obs = {"vector": vector, "object_kinds": kinds, "object_poses": poses, "object_sizes": sizes}
    if render_heightmap:
        obs["heightmap"] = heightmap(kinds, poses, sizes)
    return obs
