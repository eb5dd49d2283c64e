"""What a strike earns and when an episode ends, for both engines."""

import jax.numpy as jnp

from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.core.tasks import GLOBAL

# Collision-free success: the goal reached with no obstacle moved further than this (metres).
COLLISION_FREE_THRESHOLD = 0.01


def strike_outcome(config, target_before, target_after, target_z, obstacles_before, obstacles_after, goal):
    """What one strike earned under ``config`` (an ``EnvConfig``: its task, goal threshold and
    reward scales).

    Poses are (x, y, yaw); ``target_z`` is the target centre's height after the strike.
    Returns a dict of reward, obstacle_penalty (the part of the reward's cost that disturbing
    obstacles took), success, out_of_bounds, goal_distance, obstacle_displacement (summed over
    obstacles) and obstacle_moved (each obstacle's displacement, [M]). Success or out
    of bounds ends the episode. The global task pays for disturbing obstacles in two forms: per
    metre of summed displacement, and a fixed cost for each obstacle moved further than
    ``config.obstacle_moved_threshold`` in the strike.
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
    reward -= obstacle_penalty
    return {
        "reward": reward,
        "obstacle_penalty": obstacle_penalty,
        "success": success,
        "out_of_bounds": out_of_bounds,
        "goal_distance": distance,
        "obstacle_displacement": displacement,
        "obstacle_moved": moved,
    }
