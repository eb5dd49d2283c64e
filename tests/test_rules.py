"""The reward, success and out-of-bounds rule that both engines share (``core.rules``): a pure
function, checked here without compiling any physics."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike.core.rules import strike_outcome
from mjx_strike.envs.config import EnvConfig

# Scales unlike each other and unlike the defaults, so that a term scaled by the wrong one shows.
GLOBAL = EnvConfig(task="global", distance_reward_scale=10.0, goal_reward=7.0, out_of_bounds_penalty=3.0,
                   collision_penalty_scale=2.0, goal_threshold=0.05)
LOWLEVEL = dataclasses.replace(GLOBAL, task="lowlevel")


def outcome(config, target_before, target_after, target_z=0.015, obstacles_before=None, obstacles_after=None,
            goal=(0.0, 0.2, 0.0), obstacles_start=None):
    obstacles_before = np.zeros((2, 3)) if obstacles_before is None else obstacles_before
    obstacles_after = obstacles_before if obstacles_after is None else obstacles_after
    result = strike_outcome(
        config, jnp.asarray(target_before, jnp.float32), jnp.asarray(target_after, jnp.float32),
        jnp.float32(target_z), jnp.asarray(obstacles_before, jnp.float32),
        jnp.asarray(obstacles_after, jnp.float32), jnp.asarray(goal, jnp.float32),
        None if obstacles_start is None else jnp.asarray(obstacles_start, jnp.float32),
    )
    return jax.tree.map(np.asarray, result)


def test_global_reward_is_distance_decrease_minus_the_collision_penalty():
    before = np.array([[0.1, 0.0, 0.0], [-0.1, 0.1, 0.3]])
    after = before + np.array([[0.03, 0.04, 0.5], [0.0, -0.01, 0.0]])  # moved 5 cm and 1 cm
    result = outcome(GLOBAL, (0.0, 0.0, 0.0), (0.0, 0.05, 0.1), obstacles_before=before, obstacles_after=after)
    np.testing.assert_allclose(result.obstacle_displacement, 0.06, rtol=1e-5)
    np.testing.assert_allclose(result.goal_distance, 0.15, rtol=1e-5)
    # 10 * (0.2 - 0.15) - 2 * 0.06: the yaw changes count for nothing.
    np.testing.assert_allclose(result.reward, 0.5 - 0.12, rtol=1e-5)
    assert not result.success and not result.out_of_bounds
    # The low-level task measures the displacement but is not penalised for it.
    low = outcome(LOWLEVEL, (0.0, 0.0, 0.0), (0.0, 0.05, 0.1), obstacles_before=before, obstacles_after=after)
    np.testing.assert_allclose(low.obstacle_displacement, 0.06, rtol=1e-5)
    np.testing.assert_allclose(low.reward, 0.5, rtol=1e-5)


def test_a_fixed_cost_for_each_obstacle_moved_beyond_the_threshold():
    config = dataclasses.replace(GLOBAL, obstacle_moved_penalty=5.0, obstacle_moved_threshold=0.02)
    before = np.array([[0.1, 0.0, 0.0], [-0.1, 0.1, 0.3]])
    after = before + np.array([[0.03, 0.04, 0.0], [0.0, -0.01, 0.0]])  # 5 cm: beyond; 1 cm: within
    result = outcome(config, (0.0, 0.0, 0.0), (0.0, 0.05, 0.1), obstacles_before=before, obstacles_after=after)
    np.testing.assert_allclose(result.obstacle_moved, [0.05, 0.01], rtol=1e-5)
    np.testing.assert_allclose(result.reward, 0.5 - 0.12 - 5.0, rtol=1e-5)
    # The penalties' part of it, which the lookahead relaxes where it stalls.
    np.testing.assert_allclose(result.obstacle_penalty, 0.12 + 5.0, rtol=1e-5)
    both = outcome(config, (0.0, 0.0, 0.0), (0.0, 0.05, 0.1), obstacles_before=before, obstacles_after=before + 0.03)
    np.testing.assert_allclose(both.reward, 0.5 - 2.0 * 2 * np.hypot(0.03, 0.03) - 10.0, rtol=1e-5)
    low = outcome(dataclasses.replace(config, task="lowlevel"), (0.0, 0.0, 0.0), (0.0, 0.05, 0.1),
                  obstacles_before=before, obstacles_after=after)
    np.testing.assert_allclose(low.reward, 0.5, rtol=1e-5)
    assert low.obstacle_penalty == 0.0


def test_an_obstacle_beyond_the_collision_free_threshold_from_its_start_ends_the_episode():
    """Under end_on_collision the distance from the episode's start counts, not the strike's
    own move: two 6 mm nudges of one obstacle end the episode at the second."""
    config = dataclasses.replace(GLOBAL, end_on_collision=True, collision_end_penalty=40.0)
    start = np.array([[0.1, 0.0, 0.0], [-0.1, 0.1, 0.3]])
    once = start + np.array([[0.006, 0.0, 0.0], [0.0, 0.0, 0.0]])
    twice = once + np.array([[0.006, 0.0, 0.0], [0.0, 0.0, 0.0]])
    first = outcome(config, (0.0, 0.0, 0.0), (0.0, 0.05, 0.1), obstacles_before=start, obstacles_after=once,
                    obstacles_start=start)
    second = outcome(config, (0.0, 0.05, 0.1), (0.0, 0.05, 0.1), obstacles_before=once, obstacles_after=twice,
                     obstacles_start=start)
    assert not first.collided and second.collided
    np.testing.assert_allclose(first.reward, 0.5 - 2.0 * 0.006, rtol=1e-5)
    np.testing.assert_allclose(second.reward, -2.0 * 0.006 - 40.0, rtol=1e-4)
    assert not outcome(GLOBAL, (0.0, 0.05, 0.1), (0.0, 0.05, 0.1), obstacles_before=once, obstacles_after=twice,
                       obstacles_start=start).collided
    with pytest.raises(ValueError, match="needs the obstacles' poses at the episode's start"):
        outcome(config, (0.0, 0.0, 0.0), (0.0, 0.05, 0.1), obstacles_before=start, obstacles_after=once)


@pytest.mark.parametrize("config", [GLOBAL, LOWLEVEL], ids=["global", "lowlevel"])
def test_goal_bonus_within_the_threshold_only(config):
    reached = outcome(config, (0.0, 0.1, 0.0), (0.0, 0.16, 0.0))  # 4 cm from the goal
    assert reached.success and not reached.out_of_bounds
    np.testing.assert_allclose(reached.reward, 10.0 * (0.1 - 0.04) + 7.0, rtol=1e-5)
    short = outcome(config, (0.0, 0.1, 0.0), (0.0, 0.14, 0.0))  # 6 cm from the goal
    assert not short.success
    np.testing.assert_allclose(short.reward, 10.0 * 0.04, rtol=1e-5)


@pytest.mark.parametrize(
    "target_after, target_z",
    [((0.26, 0.0, 0.0), 0.015), ((0.0, -0.26, 0.0), 0.015), ((0.1, 0.0, 0.0), -0.01)],
    ids=["off +x", "off -y", "fell"],
)
def test_leaving_the_table_is_penalised_and_never_a_success(target_after, target_z):
    goal = target_after  # even on the goal
    result = outcome(GLOBAL, (0.1, 0.0, 0.0), target_after, target_z=target_z, goal=goal)
    assert result.out_of_bounds and not result.success
    distance_before = np.linalg.norm(np.subtract((0.1, 0.0), goal[:2]))
    np.testing.assert_allclose(result.reward, 10.0 * distance_before - 3.0, rtol=1e-5, atol=1e-6)
