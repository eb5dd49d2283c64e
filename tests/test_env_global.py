"""The global task: obstacles, height maps and the collision penalty (a batch of 2)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike import EnvConfig, StrikeEnv
from mjx_strike.core.shapes import ShapeKind, bounding_radius

N = 2


@pytest.fixture(scope="module")
def env():
    return StrikeEnv(EnvConfig(task="global"))


@pytest.fixture(scope="module")
def start(env):
    return jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), N))


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


def test_observation_holds_pose_goal_and_height_map(env, start):
    obs = start.obs
    assert obs["vector"].shape == (N, 6)
    assert obs["heightmap"].shape == (N, 224, 224, 1)
    assert obs["object_poses"].shape == (N, 3, 3)
    expected = jax.vmap(env.heightmap)(obs["object_kinds"], obs["object_poses"], obs["object_sizes"])
    np.testing.assert_array_equal(np.asarray(obs["heightmap"]), np.asarray(expected))
    # The tallest pixel is the tallest object.
    tallest = np.asarray(obs["object_sizes"][:, :, 2]).max(axis=1)
    np.testing.assert_allclose(np.asarray(obs["heightmap"]).max(axis=(1, 2, 3)), tallest, rtol=1e-6)


def test_sampled_layouts_do_not_overlap(env):
    keys = jax.random.split(jax.random.PRNGKey(5), 64)

    def layout(key):
        params = env.sample_params(key)
        return params, env.sample_layout(jax.random.fold_in(key, 1), params)

    params, (target, obstacles, goal) = jax.jit(jax.vmap(layout))(keys)
    target_r = bounding_radius(ShapeKind.BOX, params.target_size)
    obstacle_r = bounding_radius(params.obstacle_kind, params.obstacle_size)
    centres = np.concatenate([np.asarray(target)[:, None, :2], np.asarray(obstacles)[..., :2]], 1)
    radii = np.concatenate([np.asarray(target_r)[:, None], np.asarray(obstacle_r)], 1)
    for c, r, g in zip(centres, radii, np.asarray(goal)):
        for i in range(3):
            assert np.all(np.abs(c[i]) + r[i] <= 0.25 + 1e-6)
            for j in range(i + 1, 3):
                assert np.linalg.norm(c[i] - c[j]) > r[i] + r[j]
        assert np.all(np.linalg.norm(g[:2] - c[1:], axis=1) > r[0] + r[1:])


def test_collision_penalty_is_the_obstacle_displacement(env, start, step):
    # Target at the centre, a box obstacle right in front of it along +x, struck along +x.
    params = start.params.replace(
        obstacle_kind=jnp.full((N, 2), ShapeKind.BOX),
        obstacle_size=jnp.tile(jnp.array([0.04, 0.04, 0.04]), (N, 2, 1)),
        target_size=jnp.tile(jnp.array([0.1, 0.1, 0.03]), (N, 1)),
    )
    target = jnp.zeros((N, 3))
    obstacles = jnp.tile(jnp.array([[0.075, 0.0, 0.0], [-0.2, 0.2, 0.0]]), (N, 1, 1))
    data = jax.vmap(env.place)(params, target, obstacles)
    goal = jnp.tile(jnp.array([0.0, 0.2, 0.0]), (N, 1))
    state = start.replace(data=data, params=params, goal=goal)
    after = step(state, jnp.zeros(N, jnp.int32))
    moved = np.asarray(after.final_obs["object_poses"][:, 1:, :2] - obstacles[:, :, :2])
    displacement = np.linalg.norm(moved, axis=-1).sum(axis=1)
    assert np.all(displacement > 0.005)
    d0 = 0.2
    d1 = np.linalg.norm(np.asarray(after.final_obs["vector"][:, :2] - goal[:, :2]), axis=1)
    np.testing.assert_allclose(
        np.asarray(after.reward), 100.0 * (d0 - d1) - 100.0 * displacement, atol=1e-3
    )
    np.testing.assert_allclose(np.asarray(after.metrics["obstacle_displacement"]), displacement, atol=1e-5)
