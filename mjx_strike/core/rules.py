"""What a strike earns and when an episode ends, for both engines."""

import jax
import jax.numpy as jnp
from flax import struct

from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.core.tasks import GLOBAL

# Collision-free success: the goal reached with no obstacle moved further than this (metres).
COLLISION_FREE_THRESHOLD = 0.01


@struct.dataclass
class StrikeScore:
    """What one strike earned (a pytree; arrays carry any leading batch axes). Success or out of
    bounds ends the episode."""

    reward: jax.Array
    obstacle_penalty: jax.Array  # the part of the reward's cost that disturbing obstacles took
    success: jax.Array
    out_of_bounds: jax.Array
    goal_distance: jax.Array
    obstacle_displacement: jax.Array  # summed over obstacles
    obstacle_moved: jax.Array  # [M] each obstacle's displacement
    # Under ``end_on_collision``: an obstacle stands further than COLLISION_FREE_THRESHOLD from
    # where it started the episode, which ends it as a failure.
    collided: jax.Array


def strike_outcome(
    config, target_before, target_after, target_z, obstacles_before, obstacles_after, goal, obstacles_start=None
) -> StrikeScore:
    """What one strike earned under ``config`` (an ``EnvConfig``: its task, goal threshold and
    reward scales).

    Poses are (x, y, yaw); ``target_z`` is the target centre's height after the strike. The
    global task pays for disturbing obstacles in two forms: per metre of summed displacement, and
    a fixed cost for each obstacle moved further than ``config.obstacle_moved_threshold`` in the
    strike. Under ``config.end_on_collision`` it also ends the episode, at a cost of
    ``config.collision_end_penalty``, once an obstacle stands further than
    ``COLLISION_FREE_THRESHOLD`` from ``obstacles_start`` (the episode's first poses): the rule of
    collision-free success, learnt as the shield enforces it.
    """
    distance_before = jnp.linalg.norm(target_before[:2] - goal[:2])
    distance = jnp.linalg.norm(target_after[:2] - goal[:2])
    fell = target_z < 0.0  # its centre below the table top: it left the table
    out_of_bounds = jnp.any(jnp.abs(target_after[:2]) > TABLE_HALF_EXTENT) | fell
    success = (distance < config.goal_threshold) & ~out_of_bounds
    moved = jnp.linalg.norm(obstacles_after[:, :2] - obstacles_before[:, :2], axis=-1)
    displacement = jnp.sum(moved)
    reward = config.distance_reward_scale * (distance_before - distance)
    reward += jnp.where(success, config.goal_reward, 0.0)
    reward -= jnp.where(out_of_bounds, config.out_of_bounds_penalty, 0.0)
    obstacle_penalty = jnp.zeros(())
    if config.task == GLOBAL:
        obstacle_penalty = config.collision_penalty_scale * displacement
        obstacle_penalty += config.obstacle_moved_penalty * jnp.sum(moved > config.obstacle_moved_threshold)
    collided = jnp.zeros((), bool)
    if config.task == GLOBAL and config.end_on_collision:
        if obstacles_start is None:
            raise ValueError("end_on_collision needs the obstacles' poses at the episode's start")
        from_start = jnp.linalg.norm(obstacles_after[:, :2] - obstacles_start[:, :2], axis=-1)
        collided = jnp.any(from_start > COLLISION_FREE_THRESHOLD)
        obstacle_penalty += jnp.where(collided, config.collision_end_penalty, 0.0)
    reward -= obstacle_penalty
    return StrikeScore(
        reward=reward,
        obstacle_penalty=obstacle_penalty,
        success=success,
        out_of_bounds=out_of_bounds,
        goal_distance=distance,
        obstacle_displacement=displacement,
        obstacle_moved=moved,
        collided=collided,
    )
