"""The MJX batch behind Gymnasium's vector API: the single environment's observations, rewards and
episode ends strike for strike, same-step autoreset, seeds that repeat, actions from NumPy, JAX or
DLPack, both tasks. Skipped without the gym extra."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason='Gymnasium is not installed (pip install -e ".[gym]")')

import mjx_strike.gym as strike_gym  # noqa: E402  (registers the environments)
from mjx_strike.envs.config import EnvConfig  # noqa: E402
from mjx_strike.envs.strike_env import SingleStrikeEnv  # noqa: E402
from mjx_strike.envs.wrappers import AutoReset  # noqa: E402
from mjx_strike.gym.vector import StrikeVectorEnv  # noqa: E402

N = 4
MAX_STRIKES = 2
SEED = 3


@pytest.fixture(scope="module")
def vector():
    """Low-level episodes of two strikes, so that every environment resets within the test."""
    return gymnasium.make_vec("mjx_strike/StrikeLowLevel-v0", num_envs=N, max_strikes=MAX_STRIKES)


@pytest.fixture(scope="module")
def single():
    """The single environment the batch is made of, auto-resetting, compiled once."""
    env = AutoReset(SingleStrikeEnv(EnvConfig(task="lowlevel", max_strikes=MAX_STRIKES)))
    return jax.jit(env.reset), jax.jit(env.step)


@pytest.fixture(scope="module")
def three_strikes(vector):
    """The batch's outputs over three strikes from ``SEED`` (the second ends every episode)."""
    obs, info = vector.reset(seed=SEED)
    actions = [np.array([0, 5, 10, 15]), jnp.array([3, 3, 8, 12]), np.array([1, 2, 4, 6])]
    steps = [vector.step(a) for a in actions]
    return obs, info, actions, steps


def test_make_vec_builds_the_batch_with_batched_spaces_and_same_step_autoreset(vector):
    env = vector.unwrapped
    assert isinstance(env, StrikeVectorEnv) and env.num_envs == N
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    assert env.single_action_space == gymnasium.spaces.Discrete(16)
    assert env.action_space == gymnasium.spaces.MultiDiscrete([16] * N)
    assert env.observation_space == gymnasium.vector.utils.batch_space(env.single_observation_space, N)
    assert env.single_observation_space == strike_gym.StrikeGymEnv("lowlevel").observation_space
    assert env.config.max_strikes == MAX_STRIKES and env.config.impl == EnvConfig.impl


def test_each_environment_strikes_as_the_single_environment_does(vector, single, three_strikes):
    reset, step = single
    obs, _, actions, steps = three_strikes
    keys = jax.random.split(jax.random.PRNGKey(SEED), N)
    for i in range(N):
        state = reset(keys[i])
        np.testing.assert_allclose(np.asarray(obs[i]), np.asarray(state.obs), atol=1e-6)
        for action, (next_obs, reward, terminated, truncated, info) in zip(actions, steps, strict=True):
            state = step(state, jnp.asarray(action[i], jnp.int32))
            np.testing.assert_allclose(np.asarray(next_obs[i]), np.asarray(state.obs), atol=1e-5)
            np.testing.assert_allclose(np.asarray(info["final_obs"][i]), np.asarray(state.final_obs), atol=1e-5)
            np.testing.assert_allclose(float(reward[i]), float(state.reward), rtol=1e-4, atol=1e-4)
            assert bool(terminated[i]) == bool(state.terminal)
            assert bool(truncated[i]) == bool(state.truncated | ~state.valid)
            assert bool(info["success"][i]) == bool(state.metrics["success"])


def test_an_episode_that_ends_returns_the_fresh_episodes_observation(three_strikes):
    obs, _, _, steps = three_strikes
    first, second = steps[0], steps[1]
    # Nothing ended after one strike: the observation is what the strike reached.
    assert not np.any(np.asarray(first[2] | first[3]))
    np.testing.assert_array_equal(np.asarray(first[0]), np.asarray(first[4]["final_obs"]))
    # Every episode ends at its second strike at the latest (the limit truncates those still going).
    ended = np.asarray(second[2] | second[3])
    assert ended.all() and np.array_equal(np.asarray(second[4]["_final_obs"]), ended)
    np.testing.assert_array_equal(np.asarray(second[3]), ~np.asarray(second[2]))
    # The returned observation is a fresh episode's: a new goal, unlike what the strike reached.
    after, reached = np.asarray(second[0]), np.asarray(second[4]["final_obs"])
    assert not np.allclose(after[:, 3:], reached[:, 3:])
    np.testing.assert_array_equal(reached[:, 3:], np.asarray(obs)[:, 3:])
    # The info describes the strike that ended each episode.
    info = second[4]
    assert info["obstacle_displacement"].shape == (N, 0)
    assert set(info) >= {"success", "out_of_bounds", "goal_distance", "executed", "diverged"}
    distance = np.linalg.norm(reached[:, :2] - reached[:, 3:5], axis=1)
    np.testing.assert_allclose(np.asarray(info["goal_distance"]), distance, atol=1e-5)


def test_a_seed_repeats_and_another_differs(vector, three_strikes):
    obs, _, actions, steps = three_strikes
    again, _ = vector.reset(seed=SEED)
    np.testing.assert_array_equal(np.asarray(again), np.asarray(obs))
    repeated = vector.step(actions[0])
    for a, b in zip(jax.tree.leaves(repeated[:4]), jax.tree.leaves(steps[0][:4]), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other, _ = vector.reset(seed=SEED + 1)
    assert not np.allclose(np.asarray(other), np.asarray(obs))
    per_env, _ = vector.reset(seed=[SEED] * N)
    rows = np.asarray(per_env)
    assert all(np.array_equal(rows[0], row) for row in rows[1:])


class Tensor:
    """A producer of DLPack capsules other than JAX and NumPy (as a PyTorch tensor is one)."""

    def __init__(self, values):
        self._values = np.asarray(values)

    def __dlpack__(self, **kwargs):
        return self._values.__dlpack__(**kwargs)

    def __dlpack_device__(self):
        return self._values.__dlpack_device__()


def test_actions_come_from_numpy_jax_or_dlpack_and_bad_ones_are_named(vector):
    env = vector.unwrapped
    results = []
    for actions in (np.array([7, 1, 9, 4]), jnp.array([7, 1, 9, 4]), Tensor([7, 1, 9, 4])):
        env.reset(seed=SEED)
        results.append(np.asarray(env.step(actions)[0]))
    np.testing.assert_array_equal(results[0], results[1])
    np.testing.assert_array_equal(results[0], results[2])
    with pytest.raises(ValueError, match=f"actions must be {N} integers, one per environment, got shape \\(3,\\)"):
        env.step(np.array([1, 2, 3]))
    with pytest.raises(ValueError, match="actions must be 4 integers.*float32"):
        env.step(np.zeros(N, np.float32))
    with pytest.raises(ValueError, match="actions must lie in \\[0, 16\\)"):
        env.step(np.array([0, 1, 16, 2]))
    with pytest.raises(ValueError, match="seed must be an integer or 4 integers"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="reset takes no options"):
        env.reset(seed=0, options={"scene": "s01"})


def test_observations_stay_on_the_device_or_come_back_as_numpy(vector):
    env = vector.unwrapped
    obs, _ = env.reset(seed=SEED)
    assert isinstance(obs, jax.Array) and env.observation_space.contains(np.asarray(obs))
    # On the CPU, DLPack hands the same memory over (as torch.from_dlpack does on a GPU).
    shared = np.from_dlpack(obs)
    assert shared.__array_interface__["data"][0] == obs.unsafe_buffer_pointer()
    env.array = "numpy"
    try:
        obs_np, reward, terminated, truncated, info = env.step(np.arange(N))
    finally:
        env.array = "jax"
    for value in (obs_np, reward, terminated, truncated, info["final_obs"], info["success"]):
        assert isinstance(value, np.ndarray)
    assert reward.dtype == np.float32 and terminated.dtype == np.bool_ and env.observation_space.contains(obs_np)


def test_bad_constructor_arguments_are_named():
    with pytest.raises(ValueError, match="num_envs must be a positive integer, got 0"):
        StrikeVectorEnv(0)
    with pytest.raises(ValueError, match="array must be one of"):
        StrikeVectorEnv(2, array="torch")
    with pytest.raises(TypeError, match="unknown EnvConfig field\\(s\\) \\['max_strike'\\]"):
        StrikeVectorEnv(2, max_strike=3)
    with pytest.raises(ValueError, match="max_strikes"):
        StrikeVectorEnv(2, max_strikes=0)


def test_the_global_task_gives_its_dict_with_the_height_map_rendered_on_the_device():
    # The global environment's own tests compile this batch (2 environments, episodes that end on
    # a disturbed obstacle): the session's compilation cache holds it.
    env = gymnasium.make_vec("mjx_strike/StrikeGlobal-v0", num_envs=2, end_on_collision=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"vector", "object_kinds", "object_poses", "object_sizes", "heightmap"}
    assert isinstance(obs["heightmap"], jax.Array) and obs["heightmap"].shape == (2, 224, 224, 1)
    assert env.observation_space.contains(jax.device_get(obs))
    # The map is the scene's: drawn again from the geometry in the same observation.
    expected = SingleStrikeEnv.heightmap(*(obs[name][1] for name in ("object_kinds", "object_poses", "object_sizes")))
    np.testing.assert_array_equal(np.asarray(obs["heightmap"][1]), np.asarray(expected))
    assert float(obs["heightmap"][1].max()) > 0.0
    after, reward, terminated, truncated, info = env.step(np.array([0, 8]))
    assert info["obstacle_displacement"].shape == (2, 2) and np.all(np.isfinite(np.asarray(reward)))
    assert env.observation_space.contains(jax.device_get(after))


def test_the_documented_dqn_example_trains_on_the_vector_environment(vector):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "vector_dqn.py"
    spec = importlib.util.spec_from_file_location("vector_dqn", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    result = example.main(["--num-envs", str(N), "--max-strikes", str(MAX_STRIKES), "--strikes", "96",
                           "--batch-size", "16", "--target-every", "4", "--seed", "0"])
    # 24 iterations of 4 strikes; updates begin once 16 transitions are stored.
    assert result["strikes"] == 96 and result["updates"] == 21 and len(result["losses"]) == 21
    # Every episode lasts at most two strikes.
    assert result["episodes"] >= 96 // MAX_STRIKES and 0 <= result["successes"] <= result["episodes"]
    assert np.all(np.isfinite(result["losses"]))
    initial = example.QNetwork(16).init(jax.random.split(jax.random.PRNGKey(0))[1], jnp.zeros((N, 6)))
    moved = [float(jnp.abs(a - b).max()) for a, b in zip(jax.tree.leaves(initial), jax.tree.leaves(result["params"]))]
    assert max(moved) > 1e-4
