"""The MJX environment on the CPU, with a batch of 16 and every function compiled once."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike import EnvConfig, StrikeEnv, random_policy, rollout
from mjx_strike.agent.dqn import epsilon_greedy
from mjx_strike.agent.networks import LowLevelQNetwork
from mjx_strike.core.shapes import TABLE_HALF_EXTENT, ShapeKind, bounding_radius

N = 16


@pytest.fixture(scope="module")
def env():
    return StrikeEnv(EnvConfig(task="lowlevel"))


@pytest.fixture(scope="module")
def fns(env):
    return {
        "reset": jax.jit(env.reset),
        "step": jax.jit(env.step),
        "place": jax.jit(jax.vmap(env.place)),
    }


@pytest.fixture(scope="module")
def start(fns):
    return fns["reset"](jax.random.split(jax.random.PRNGKey(0), N))


def placed(env, fns, state, target_xy, yaw=0.0, goal=None):
    """``state`` with every target moved to ``target_xy`` [N, 2] and the goal set to ``goal``."""
    target = jnp.concatenate([jnp.asarray(target_xy, jnp.float32), jnp.full((N, 1), yaw)], 1)
    data = fns["place"](state.params, target, jnp.zeros((N, 0, 3)))
    goal = state.goal if goal is None else jnp.asarray(goal, jnp.float32)
    return state.replace(data=data, goal=goal, obs=jnp.concatenate([target, goal], 1))


def test_shapes(env, start):
    assert start.obs.shape == (N, 6)
    assert start.reward.shape == (N,)
    assert start.done.shape == (N,)
    assert start.info["strikes"].shape == (N,)
    # Every sampled goal is within the low-level range of the target and not already reached.
    offset = np.asarray(start.obs[:, 3:5] - start.obs[:, :2])
    assert np.all(np.abs(offset) <= env.config.lowlevel_goal_range + 1e-6)
    assert np.all(np.linalg.norm(offset, axis=1) > env.config.goal_threshold)
    # Randomised physics differs between environments.
    assert np.unique(np.asarray(start.params.friction)).size == N
    assert np.unique(np.asarray(start.params.target_size[:, 0])).size == N


def test_same_seed_same_states(fns, start):
    again = fns["reset"](jax.random.split(jax.random.PRNGKey(0), N))
    for a, b in zip(jax.tree.leaves(start), jax.tree.leaves(again)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    actions = jnp.arange(N, dtype=jnp.int32)
    one, two = fns["step"](start, actions), fns["step"](again, actions)
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(two)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other = fns["reset"](jax.random.split(jax.random.PRNGKey(1), N))
    assert not np.allclose(np.asarray(other.obs), np.asarray(start.obs))


@pytest.fixture(scope="module")
def centre_strikes(env, fns, start):
    """Strike i from the middle of the empty table, for every i, goals far away."""
    state = placed(env, fns, start, np.zeros((N, 2)), goal=np.tile([0.2, 0.2, 0.0], (N, 1)))
    return state, fns["step"](state, jnp.arange(N, dtype=jnp.int32))


def test_strike_i_moves_the_target_along_direction_i(env, centre_strikes):
    before, after = centre_strikes
    moved = np.asarray(after.final_obs[:, :2] - before.obs[:, :2])
    angles = 2 * np.pi * np.arange(N) / N
    along = moved[:, 0] * np.cos(angles) + moved[:, 1] * np.sin(angles)
    across = -moved[:, 0] * np.sin(angles) + moved[:, 1] * np.cos(angles)
    assert np.all(along > 0.01), along
    assert np.all(along < 0.08), along
    # A lowest-torque push mostly goes where it is aimed.
    assert np.all(np.abs(across) < along)
    assert not bool(np.any(after.metrics["unreachable"]))


def test_distance_reward_is_the_decrease_of_goal_distance(env, centre_strikes):
    before, after = centre_strikes
    goal = np.asarray(before.goal[:, :2])
    d0 = np.linalg.norm(np.asarray(before.obs[:, :2]) - goal, axis=1)
    d1 = np.linalg.norm(np.asarray(after.final_obs[:, :2]) - goal, axis=1)
    assert not bool(np.any(after.terminal))
    np.testing.assert_allclose(np.asarray(after.reward), env.config.distance_reward_scale * (d0 - d1), atol=1e-3)
    assert np.all(np.asarray(after.info["strikes"]) == 1)


def test_goal_reward_and_auto_reset(env, fns, start):
    # Every goal 3 cm along its strike: the target lands within the 5 cm threshold.
    angles = 2 * np.pi * np.arange(N) / N
    goal = np.stack([0.03 * np.cos(angles), 0.03 * np.sin(angles), np.zeros(N)], 1)
    state = placed(env, fns, start, np.zeros((N, 2)), goal=goal)
    after = fns["step"](state, jnp.arange(N, dtype=jnp.int32))
    assert bool(np.all(after.terminal)) and bool(np.all(after.metrics["success"]))
    d1 = np.linalg.norm(np.asarray(after.final_obs[:, :2]) - goal[:, :2], axis=1)
    scale, bonus = env.config.distance_reward_scale, env.config.goal_reward
    np.testing.assert_allclose(np.asarray(after.reward), scale * (0.03 - d1) + bonus, atol=1e-3)
    # Finished environments were reset inside the batch: new episode, fresh observation,
    # while final_obs keeps where the strike really left the target.
    assert np.all(np.asarray(after.info["strikes"]) == 0)
    # The fresh episode's return starts at zero (the finished one's is this strike's reward).
    np.testing.assert_array_equal(np.asarray(after.info["episode_return"]), 0.0)
    assert np.all(np.asarray(after.info["episode_success"]))
    assert not np.allclose(np.asarray(after.obs), np.asarray(after.final_obs))
    np.testing.assert_allclose(np.asarray(after.obs[:, :2]), np.asarray(after.data.qpos[:, :2]), atol=1e-6)


def test_out_of_bounds(env, fns, start):
    # Targets near the +x edge struck outwards (+x): they leave the table.
    xy = np.tile([0.235, 0.0], (N, 1))
    state = placed(env, fns, start, xy, goal=np.tile([-0.1, 0.0, 0.0], (N, 1)))
    after = fns["step"](state, jnp.zeros(N, jnp.int32))
    assert bool(np.all(after.metrics["out_of_bounds"]))
    assert bool(np.all(after.terminal)) and not bool(np.any(after.metrics["success"]))
    assert np.all(np.asarray(after.reward) < -env.config.out_of_bounds_penalty + 1.0)


def test_truncation_is_not_terminal(fns, start, env):
    state = start.replace(info={**start.info, "strikes": jnp.full((N,), env.config.max_strikes - 1, jnp.int32)})
    far = np.tile([0.2, 0.2, 0.0], (N, 1))
    state = placed(env, fns, state, np.zeros((N, 2)), goal=far)
    after = fns["step"](state, jnp.full((N,), 8, jnp.int32))  # away from the goal
    assert bool(np.all(after.truncated)) and not bool(np.any(after.terminal))
    assert bool(np.all(after.done))


@pytest.mark.parametrize(
    "axis, speed", [(2, jnp.nan), (2, 1e4), (0, 15.0)], ids=["non-finite", "kilometres up", "metres off the table"]
)
def test_diverged_physics_is_reset_and_marked(env, fns, start, axis, speed):
    # The finite cases stay finite through the strike (free flight) but end where no push sends
    # a box: kilometres up, or metres beside the table within every joint's bound.
    dof = env.index.target_qvel + axis
    bad = start.replace(data=start.data.replace(qvel=start.data.qvel.at[0, dof].set(speed)))
    after = fns["step"](bad, jnp.zeros(N, jnp.int32))
    assert not bool(after.valid[0]) and bool(np.all(after.valid[1:]))
    assert bool(after.metrics["diverged"][0])
    assert int(after.info["diverged_count"][0]) == 1
    assert int(after.info["strikes"][0]) == 0  # reset
    assert np.all(np.isfinite(np.asarray(after.obs)))
    assert np.all(np.isfinite(np.asarray(after.data.qpos)))


@pytest.fixture(scope="module")
def mlp_rollout(env):
    network = LowLevelQNetwork()

    def policy(params, obs, key):
        variables, epsilon = params
        return epsilon_greedy(key, network.apply(variables, obs), epsilon)

    @jax.jit
    def run(params, state, key):
        return rollout(env, policy, params, state, key, 3)

    variables = network.init(jax.random.PRNGKey(0), jnp.zeros((1, 6)))
    return run, variables


@pytest.mark.parametrize("epsilon", [0.0, 1.0], ids=["flax-mlp", "random"])
def test_rollout_with_mlp_and_random_policy(mlp_rollout, start, epsilon):
    run, variables = mlp_rollout
    final, tr = run((variables, jnp.float32(epsilon)), start, jax.random.PRNGKey(3))
    assert tr.obs.shape == (3, N, 6) and tr.next_obs.shape == (3, N, 6)
    assert tr.action.shape == (3, N) and tr.action.dtype == jnp.int32
    assert tr.reward.shape == tr.done.shape == (3, N)
    # next_obs is the true next observation: where the following obs starts unless it reset.
    not_done = ~np.asarray(tr.done[0])
    np.testing.assert_allclose(np.asarray(tr.next_obs[0])[not_done], np.asarray(tr.obs[1])[not_done])
    # Strikes count from each environment's last reset.
    done = np.asarray(tr.done)
    last_done = np.where(done.any(0), 2 - np.argmax(done[::-1], axis=0), -1)
    np.testing.assert_array_equal(np.asarray(final.info["strikes"]), 2 - last_done)
    if epsilon == 0.0:
        q = LowLevelQNetwork().apply(variables, tr.obs[0])
        np.testing.assert_array_equal(np.asarray(tr.action[0]), np.asarray(jnp.argmax(q, -1)))


def test_random_policy_covers_every_strike():
    policy = random_policy(16)
    actions = np.asarray(policy(None, jnp.zeros((4096, 6)), jax.random.PRNGKey(0)))
    assert actions.shape == (4096,)
    assert set(np.unique(actions)) == set(range(16))


def test_start_margin_keeps_targets_off_the_edge():
    def starts(config, count=2048):
        env = StrikeEnv(config)

        def start(key):
            params = env.sample_params(key)
            target, _, _ = env.sample_layout(jax.random.fold_in(key, 1), params)
            return target, bounding_radius(ShapeKind.BOX, params.target_size)

        target, radius = jax.jit(jax.vmap(start))(jax.random.split(jax.random.PRNGKey(3), count))
        # How far each target's bounding circle reaches towards its nearest edge.
        return np.abs(np.asarray(target[:, :2])).max(1) + np.asarray(radius)

    default = starts(EnvConfig(task="lowlevel"))
    assert default.max() <= TABLE_HALF_EXTENT - EnvConfig.start_margin + 1e-6
    anywhere = starts(EnvConfig(task="lowlevel", start_margin=0.0))
    assert anywhere.max() <= TABLE_HALF_EXTENT + 1e-6
    # Without the margin a fifth or more of the starts lie where the default never puts one.
    assert np.mean(anywhere > TABLE_HALF_EXTENT - EnvConfig.start_margin) > 0.2
    with pytest.raises(ValueError, match="start_margin must be in"):
        EnvConfig(start_margin=0.2).validate()


# ------------------------------------------- the same batch behind Gymnasium's vector API
# The vector environment compiles the programs of this module's fixtures (the same
# environment and batch): the session's compilation cache hands them over.
@pytest.fixture(scope="module")
def vector(fns):
    pytest.importorskip("gymnasium", reason='Gymnasium is not installed (pip install -e ".[gym]")')
    from mjx_strike.gym.vector import StrikeVectorEnv

    return StrikeVectorEnv(N)


VECTOR_SEED = 3
VECTOR_STRIKES = EnvConfig.max_strikes  # the limit: every episode ends within these strikes


@pytest.fixture(scope="module")
def vector_run(vector, fns):
    """The vector API's outputs over a full episode's strikes from ``VECTOR_SEED``, and the
    environment's own states for the same strikes."""
    # The environment's own functions run first, so that they compile (or load) first.
    state = fns["reset"](jax.random.split(jax.random.PRNGKey(VECTOR_SEED), N))
    obs, _ = vector.reset(seed=VECTOR_SEED)
    first_obs, steps, states = obs, [], [state]
    for t in range(VECTOR_STRIKES):
        actions = (np.arange(N) * 5 + 3 * t) % 16
        state = fns["step"](state, jnp.asarray(actions, jnp.int32))
        steps.append(vector.step(actions))
        states.append(state)
    return first_obs, steps, states


def test_the_vector_api_gives_the_environments_strikes(vector_run):
    first_obs, steps, states = vector_run
    np.testing.assert_array_equal(np.asarray(first_obs), np.asarray(states[0].obs))
    for (obs, reward, terminated, truncated, info), state in zip(steps, states[1:], strict=True):
        np.testing.assert_allclose(np.asarray(obs), np.asarray(state.obs), atol=1e-6)
        np.testing.assert_allclose(np.asarray(info["final_obs"]), np.asarray(state.final_obs), atol=1e-6)
        np.testing.assert_allclose(np.asarray(reward), np.asarray(state.reward), atol=1e-5)
        np.testing.assert_array_equal(np.asarray(terminated), np.asarray(state.terminal))
        np.testing.assert_array_equal(np.asarray(truncated), np.asarray(state.truncated | ~state.valid))
        for name in ("success", "out_of_bounds", "goal_distance", "diverged"):
            np.testing.assert_array_equal(np.asarray(info[name]), np.asarray(state.metrics[name]), err_msg=name)
        np.testing.assert_array_equal(np.asarray(info["obstacle_displacement"]), np.asarray(state.metrics["obstacle_moved"]))


def test_the_vector_api_resets_an_ended_episode_within_its_step(vector_run):
    first_obs, steps, _ = vector_run
    ended_any = np.zeros(N, bool)
    goals = np.asarray(first_obs)[:, 3:]
    for obs, _, terminated, truncated, info in steps:
        ended = np.asarray(terminated | truncated)
        np.testing.assert_array_equal(np.asarray(info["_final_obs"]), ended)
        obs, reached = np.asarray(obs), np.asarray(info["final_obs"])
        # Going on: the observation is what the strike reached, towards the same goal.
        np.testing.assert_array_equal(obs[~ended], reached[~ended])
        np.testing.assert_array_equal(reached[:, 3:], goals)
        # Ended: the strike's end is in final_obs, the observation is a fresh episode's (a new goal).
        assert not np.any(np.all(np.isclose(obs[ended, 3:], reached[ended, 3:]), axis=1))
        goals = np.where(ended[:, None], obs[:, 3:], goals)
        ended_any |= ended
    assert ended_any.all()


def test_the_vector_api_repeats_a_seed_and_takes_numpy_jax_or_dlpack_actions(vector, vector_run):
    first_obs, steps, _ = vector_run
    obs, _ = vector.reset(seed=VECTOR_SEED)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(first_obs))
    actions = np.arange(N) * 5 % 16  # the run's first strikes

    class Tensor:
        """A DLPack producer other than JAX and NumPy (as a PyTorch tensor is one)."""

        def __dlpack__(self, **kwargs):
            return actions.__dlpack__(**kwargs)

        def __dlpack_device__(self):
            return actions.__dlpack_device__()

    for given in (actions, jnp.asarray(actions), Tensor()):
        vector.reset(seed=VECTOR_SEED)
        repeated = vector.step(given)
        for a, b in zip(jax.tree.leaves(repeated[:4]), jax.tree.leaves(steps[0][:4]), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other, _ = vector.reset(seed=VECTOR_SEED + 1)
    assert not np.allclose(np.asarray(other), np.asarray(first_obs))
    rows = np.asarray(vector.reset(seed=[VECTOR_SEED] * N)[0])
    assert all(np.array_equal(rows[0], row) for row in rows[1:])
    with pytest.raises(ValueError, match=f"actions must be {N} integers, one per environment, got shape \\(3,\\)"):
        vector.step(np.array([1, 2, 3]))
    with pytest.raises(ValueError, match=f"actions must be {N} integers.*float32"):
        vector.step(np.zeros(N, np.float32))
    with pytest.raises(ValueError, match="actions must lie in \\[0, 16\\)"):
        vector.step(np.full(N, 16))
    with pytest.raises(ValueError, match=f"seed must be an integer or {N} integers"):
        vector.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="reset takes no options"):
        vector.reset(seed=0, options={"scene": "s01"})


def test_the_vector_api_keeps_arrays_on_the_device_or_returns_numpy(vector):
    obs, _ = vector.reset(seed=VECTOR_SEED)
    assert isinstance(obs, jax.Array) and vector.observation_space.contains(np.asarray(obs))
    # On the CPU, DLPack hands the same memory over (as torch.from_dlpack does on a GPU).
    assert np.from_dlpack(obs).__array_interface__["data"][0] == obs.unsafe_buffer_pointer()
    vector.array = "numpy"
    try:
        obs, reward, terminated, truncated, info = vector.step(np.arange(N) % 16)
    finally:
        vector.array = "jax"
    for value in (obs, reward, terminated, truncated, info["final_obs"], info["success"]):
        assert isinstance(value, np.ndarray)
    assert reward.dtype == np.float32 and terminated.dtype == np.bool_ and vector.observation_space.contains(obs)


def test_the_documented_dqn_example_trains_on_the_vector_environment(vector):
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "vector_dqn.py"
    spec = importlib.util.spec_from_file_location("vector_dqn", path)
    example = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = example  # flax's modules look their own module up
    try:
        spec.loader.exec_module(example)
        result = example.main(["--num-envs", str(N), "--strikes", str(16 * N), "--batch-size", "32",
                               "--target-every", "4", "--seed", "0"])
    finally:
        del sys.modules[spec.name]
    # 16 iterations of N strikes; updates begin once a batch's transitions are stored.
    assert result["strikes"] == 16 * N and result["updates"] == 15 and len(result["losses"]) == 15
    # Every environment ends an episode within its 15-strike limit.
    assert result["episodes"] >= N and 0 <= result["successes"] <= result["episodes"]
    assert np.all(np.isfinite(result["losses"]))
    initial = example.QNetwork(16).init(jax.random.split(jax.random.PRNGKey(0))[1], jnp.zeros((N, 6)))
    moved = [float(jnp.abs(a - b).max()) for a, b in zip(jax.tree.leaves(initial), jax.tree.leaves(result["params"]))]
    assert max(moved) > 1e-4
