"""The global task: obstacles, height maps, refused strikes and the collision penalty (a batch of 2),
and the MJX environment against the plain-MuJoCo twin on the same scenes."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike import EnvConfig, StrikeEnv
from mjx_strike.core import layouts
from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD, strike_outcome
from mjx_strike.core.shapes import ShapeKind, bounding_radius
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv, scene_to_params
from mjx_strike.evaluation import metrics
from mjx_strike.scene.schema import Obstacle, Scene

N = 2


@pytest.fixture(scope="module")
def env():
    """The global task with episodes that end on a disturbed obstacle (the shield's rule)."""
    return StrikeEnv(EnvConfig(task="global", end_on_collision=True))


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


def sampled_layouts(env, count=64, seed=5):
    """Parameters and layouts of ``count`` environments, as reset draws them."""
    keys = jax.random.split(jax.random.PRNGKey(seed), count)

    def layout(key):
        params = env.sample_params(key)
        return params, env.sample_layout(jax.random.fold_in(key, 1), params)

    params, (target, obstacles, goal) = jax.jit(jax.vmap(layout))(keys)
    return params, np.asarray(target), np.asarray(obstacles), np.asarray(goal)


def assert_no_overlap(params, target, obstacles, goal):
    target_r = bounding_radius(ShapeKind.BOX, params.target_size)
    obstacle_r = bounding_radius(params.obstacle_kind, params.obstacle_size)
    centres = np.concatenate([target[:, None, :2], obstacles[..., :2]], 1)
    radii = np.concatenate([np.asarray(target_r)[:, None], np.asarray(obstacle_r)], 1)
    for c, r, g in zip(centres, radii, goal):
        for i in range(3):
            assert np.all(np.abs(c[i]) + r[i] <= 0.25 + 1e-6)
            for j in range(i + 1, 3):
                assert np.linalg.norm(c[i] - c[j]) > r[i] + r[j]
        assert np.all(np.linalg.norm(g[:2] - c[1:], axis=1) > r[0] + r[1:])


def test_sampled_layouts_do_not_overlap(env):
    # Enough layouts to catch a sampler that overlaps one in a thousand.
    assert_no_overlap(*sampled_layouts(env, count=8192))


def on_the_straight_path(target, obstacles, goal):
    """Per layout: whether the first obstacle stands where core.layouts puts a blocker (along
    the target-to-goal line, close to it) with the goal at a blocked layout's distance."""
    line = goal[:, :2] - target[:, :2]
    length = np.linalg.norm(line, axis=1)
    offset = obstacles[:, 0, :2] - target[:, :2]
    along = np.sum(offset * line, 1) / length**2
    across = np.abs(line[:, 0] * offset[:, 1] - line[:, 1] * offset[:, 0]) / length
    return (
        (layouts.GOAL_DISTANCE[0] - 1e-6 <= length) & (length <= layouts.GOAL_DISTANCE[1] + 1e-6)
        & (layouts.BLOCKING_ALONG[0] - 1e-6 <= along) & (along <= layouts.BLOCKING_ALONG[1] + 1e-6)
        & (across <= layouts.BLOCKING_OFFSET + 1e-6)
    )


def test_blocked_layouts_put_the_first_obstacle_on_the_straight_path(env):
    blocked = StrikeEnv(EnvConfig(task="global", blocked_fraction=1.0))
    params, target, obstacles, goal = sampled_layouts(blocked)
    # A layout with no blocked candidate that fits on the table falls back to a uniform one.
    assert on_the_straight_path(target, obstacles, goal).mean() >= 0.9
    assert_no_overlap(params, target, obstacles, goal)
    # Uniform layouts rarely look like that; half-blocked ones do about half the time.
    assert on_the_straight_path(*sampled_layouts(env)[1:]).mean() < 0.1
    share = on_the_straight_path(*sampled_layouts(StrikeEnv(EnvConfig(task="global", blocked_fraction=0.5)))[1:]).mean()
    assert 0.3 <= share <= 0.7, share
    with pytest.raises(ValueError, match="blocked_fraction must be in"):
        EnvConfig(task="global", blocked_fraction=1.5).validate()
    with pytest.raises(ValueError, match="the low-level one has no obstacles"):
        EnvConfig(task="lowlevel", blocked_fraction=0.5).validate()


# Two scenes of two obstacles each (every obstacle slot filled, as MJX samples them), run in the
# MJX environment and in the plain-MuJoCo twin: "blocked" (the conftest scene and a far cylinder),
# struck along +x onto its cube; "contact", a cylinder 1 cm beyond the target's +y face and a
# turned cuboid, struck along +y (the cylinder is pushed too).
CONTACT = Scene(
    "contact",
    (0.10, 0.08, 0.03),
    (0.0, 0.0, 0.0),
    (0.0, -0.15, 0.0),
    (Obstacle("cylinder", (0.025, 0.05), (0.0, 0.075, 0.0)), Obstacle("cuboid", (0.06, 0.03, 0.04), (-0.15, 0.12, 0.4))),
)
ACTIONS = (0, 4)


@pytest.fixture(scope="module")
def both_engines(env, start, step, blocked_scene):
    """(scenes, MJX state at the scenes, MJX state after one strike, twin observations at reset,
    twin outcomes and observations after the strike)."""
    far = Obstacle("cylinder", (0.02, 0.04), (0.15, -0.15, 0.0))
    blocked = dataclasses.replace(blocked_scene, obstacles=blocked_scene.obstacles + (far,))
    scenes = (blocked, CONTACT)
    converted = [scene_to_params(scene) for scene in scenes]
    params = jax.tree.map(lambda ref, *leaves: jnp.asarray(np.stack(leaves), ref.dtype), start.params,
                          *[c[0] for c in converted])
    targets = jnp.asarray(np.stack([c[1] for c in converted]), jnp.float32)
    obstacles = jnp.asarray(np.stack([c[2] for c in converted]), jnp.float32)
    goal = jnp.asarray([scene.goal for scene in scenes], jnp.float32)
    data = jax.jit(jax.vmap(env.place))(params, targets, obstacles)
    obs = jax.jit(jax.vmap(env.observe))(data, params, goal)
    state = start.replace(data=data, params=params, goal=goal, obs=obs, final_obs=obs,
                          info={**start.info, "obstacles_start": obstacles})
    after = step(state, jnp.asarray(ACTIONS, jnp.int32))
    twins = [MujocoStrikeEnv(scene, env.config) for scene in scenes]
    twin_start = [twin.observe() for twin in twins]
    twin_outcomes = [twin.step(action) for twin, action in zip(twins, ACTIONS)]
    twin_after = [twin.observe() for twin in twins]
    return scenes, state, after, twin_start, twin_outcomes, twin_after


def assert_close_observations(mjx_obs, twin_obs, pose_atol, yaw_atol, map_tolerance):
    assert set(mjx_obs) == set(twin_obs)
    np.testing.assert_array_equal(mjx_obs["object_kinds"], twin_obs["object_kinds"])
    np.testing.assert_allclose(mjx_obs["object_sizes"], twin_obs["object_sizes"], atol=1e-6)
    for name, poses in (("vector", lambda o: o["vector"].reshape(2, 3)), ("object_poses", lambda o: o["object_poses"])):
        a, b = poses(mjx_obs), poses(twin_obs)
        np.testing.assert_allclose(a[:, :2], b[:, :2], atol=pose_atol, err_msg=name)
        np.testing.assert_allclose(metrics.yaw_change(a[:, 2], b[:, 2]), 0.0, atol=yaw_atol, err_msg=name)
    maps = np.abs(mjx_obs["heightmap"] - twin_obs["heightmap"])
    assert np.mean(maps > 1e-3) <= map_tolerance, np.mean(maps > 1e-3)


def test_mjx_and_the_twin_observe_the_same_scene_alike(both_engines):
    scenes, state, after, twin_start, _, twin_after = both_engines
    for i, scene in enumerate(scenes):
        mjx_start = jax.tree.map(lambda x, i=i: np.asarray(x[i]), state.obs)
        np.testing.assert_allclose(mjx_start["vector"], np.r_[scene.target_pose, scene.goal], atol=1e-6)
        # At the start both read the same poses: the same observation up to float32 rounding.
        assert_close_observations(mjx_start, twin_start[i], 1e-6, 1e-6, 0.0)
        # After a strike the physics differ (the arm against a lone tip): poses within 1.5 cm and
        # 0.3 rad, and maps that agree outside the moved objects' edges.
        mjx_after = jax.tree.map(lambda x, i=i: np.asarray(x[i]), after.final_obs)
        assert_close_observations(mjx_after, twin_after[i], 0.015, 0.3, 0.03)


def test_both_engines_refuse_a_strike_onto_an_obstacle(both_engines):
    scenes, state, after, _, twin_outcomes, _ = both_engines
    assert twin_outcomes[0].status == "blocked" and twin_outcomes[0].reward == 0.0
    assert bool(after.metrics["blocked"][0]) and not bool(after.metrics["blocked"][1])
    # The objects only settle (by microns) while the tip stays home.
    assert abs(float(after.reward[0])) < 1e-3 and float(after.metrics["obstacle_displacement"][0]) < 1e-5
    before = np.asarray(state.obs["object_poses"][0])
    np.testing.assert_allclose(np.asarray(after.final_obs["object_poses"][0]), before, atol=1e-5)
    np.testing.assert_allclose(twin_outcomes[0].target_pose, scenes[0].target_pose, atol=1e-6)
    np.testing.assert_allclose(twin_outcomes[0].obstacle_poses, [o.pose for o in scenes[0].obstacles], atol=1e-6)


def test_the_collision_penalty_reaches_the_mjx_reward(env, both_engines):
    _, state, after, _, twin_outcomes, _ = both_engines
    # The contact strike pushes the cylinder: both engines see it moved by centimetres.
    moved = float(after.metrics["obstacle_displacement"][1])
    assert moved > 0.005 and twin_outcomes[1].obstacle_displacement.sum() > 0.005
    before, final = np.asarray(state.obs["object_poses"][1]), np.asarray(after.final_obs["object_poses"][1])
    goal = np.asarray(state.goal[1])
    expected = strike_outcome(env.config, before[0], final[0], 0.015, before[1:], final[1:], goal, before[1:])
    np.testing.assert_allclose(moved, float(expected.obstacle_displacement), atol=1e-5)
    np.testing.assert_allclose(float(after.reward[1]), float(expected.reward), atol=1e-3)
    undisturbed = strike_outcome(env.config, before[0], final[0], 0.015, before[1:], before[1:], goal, before[1:])
    assert float(after.reward[1]) < float(undisturbed.reward) - 0.5


def test_a_disturbed_obstacle_ends_the_episode_in_both_engines(env, both_engines):
    """Under ``end_on_collision`` the contact strike, which shoves the cylinder further than the
    collision-free threshold, ends its episode as a failure and pays the penalty; the refused
    strike disturbs nothing and goes on. The fresh episode starts its own count from its poses."""
    _, state, after, _, twin_outcomes, _ = both_engines
    moved = np.asarray(after.metrics["obstacle_moved"][1])
    assert moved.max() > COLLISION_FREE_THRESHOLD
    assert [bool(x) for x in after.metrics["collided"]] == [False, True]
    assert [bool(x) for x in after.terminal] == [False, True] and not bool(after.metrics["success"][1])
    assert [o.collided for o in twin_outcomes] == [False, True] and twin_outcomes[1].done
    before, final = np.asarray(state.obs["object_poses"][1]), np.asarray(after.final_obs["object_poses"][1])
    goal = np.asarray(state.goal[1])
    lenient = dataclasses.replace(env.config, end_on_collision=False)
    kept_on = strike_outcome(lenient, before[0], final[0], 0.015, before[1:], final[1:], goal)
    np.testing.assert_allclose(float(after.reward[1]), float(kept_on.reward) - env.config.collision_end_penalty,
                               atol=1e-3)
    # The auto-reset's fresh episode counts from its own obstacles; the first goes on from its start.
    np.testing.assert_allclose(np.asarray(after.info["obstacles_start"][1]), np.asarray(after.obs["object_poses"][1][1:]),
                               atol=1e-6)
    np.testing.assert_allclose(np.asarray(after.info["obstacles_start"][0]), np.asarray(state.obs["object_poses"][0][1:]),
                               atol=1e-6)


def test_only_the_global_task_ends_episodes_on_collisions():
    with pytest.raises(ValueError, match="end_on_collision is for the global task"):
        EnvConfig(end_on_collision=True).validate()


def test_the_vector_api_gives_the_dict_with_the_height_map_rendered_on_the_device(env, start, step):
    """The global task behind Gymnasium's vector API: this module's environment and batch, whose
    compiled programs the session's cache hands over."""
    pytest.importorskip("gymnasium", reason='Gymnasium is not installed (pip install -e ".[gym]")')
    from mjx_strike.gym.vector import StrikeVectorEnv

    vector = StrikeVectorEnv(N, task="global", end_on_collision=True)
    actions = jnp.array([0, 8], jnp.int32)
    expected = step(start, actions)
    obs, _ = vector.reset(seed=0)
    assert set(obs) == {"vector", "object_kinds", "object_poses", "object_sizes", "heightmap"}
    assert isinstance(obs["heightmap"], jax.Array) and obs["heightmap"].shape == (N, 224, 224, 1)
    assert vector.observation_space.contains(jax.device_get(obs))
    for name in obs:
        np.testing.assert_array_equal(np.asarray(obs[name]), np.asarray(start.obs[name]), err_msg=name)
    after, reward, terminated, truncated, info = vector.step(np.asarray(actions))
    for name in after:
        np.testing.assert_allclose(np.asarray(after[name]), np.asarray(expected.obs[name]), atol=1e-6, err_msg=name)
    np.testing.assert_allclose(np.asarray(reward), np.asarray(expected.reward), atol=1e-5)
    np.testing.assert_array_equal(np.asarray(terminated), np.asarray(expected.terminal))
    assert info["obstacle_displacement"].shape == (N, 2)
    np.testing.assert_array_equal(np.asarray(info["obstacle_displacement"]), np.asarray(expected.metrics["obstacle_moved"]))
    assert vector.observation_space.contains(jax.device_get(after))
