import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike.agent.dqn import (
    DQNConfig,
    compute_targets,
    create_train_state,
    double_dqn_targets,
    dqn_update,
    epsilon_at,
    epsilon_greedy,
    masked_huber_loss,
    online_variables,
)
from mjx_strike.agent.networks import NUM_ACTIONS, apply_q, init_network, make_network
from mjx_strike.agent.replay import replay_add_batch, replay_init, replay_sample

CONFIG = DQNConfig(batch_size=128, epsilon_decay_steps=1000)


@pytest.fixture(scope="module")
def lowlevel():
    network = make_network("lowlevel")
    init = jax.jit(lambda key: create_train_state(init_network("lowlevel", key), CONFIG))
    update = jax.jit(functools.partial(dqn_update, network=network, config=CONFIG))
    make_batch = jax.jit(lowlevel_batch)
    return network, init, update, make_batch


def lowlevel_batch(key, valid):
    size = valid.shape[0]
    keys = jax.random.split(key, 4)
    return {
        "obs": jax.random.uniform(keys[0], (size, 6), minval=-0.25, maxval=0.25),
        "action": jax.random.randint(keys[1], (size,), 0, NUM_ACTIONS, dtype=jnp.int32),
        "reward": jax.random.normal(keys[2], (size,)),
        "next_obs": jax.random.uniform(keys[3], (size, 6), minval=-0.25, maxval=0.25),
        "terminal": jnp.arange(size) % 3 == 0,
        "valid": valid,
    }


def test_double_dqn_targets_by_hand():
    q_next_online = jnp.array([[1.0, 5.0, 2.0], [3.0, 0.0, 1.0], [0.0, 2.0, 7.0]])
    q_next_target = jnp.array([[10.0, 4.0, 8.0], [6.0, 9.0, -1.0], [2.0, 3.0, 5.0]])
    reward = jnp.array([1.0, 2.0, -1.0])
    # Item 1 is terminal; item 2 was truncated by the time limit, which is not
    # terminal, so it bootstraps like item 0.
    terminal = jnp.array([False, True, False])
    targets = double_dqn_targets(q_next_online, q_next_target, reward, terminal, 0.9)
    # Item 0: online argmax is action 1, valued 4 by the target (not the target's max 10):
    #   1 + 0.9 * 4 = 4.6.  Item 1: 2.  Item 2: online argmax 2, target value 5: -1 + 0.9 * 5 = 3.5.
    np.testing.assert_allclose(targets, [4.6, 2.0, 3.5], rtol=1e-6)
    np.testing.assert_allclose(double_dqn_targets(q_next_online, q_next_target, reward, terminal, 0.0), reward)


def test_huber_loss_by_hand():
    predictions = jnp.array([0.0, 0.5, 3.0, -2.0])
    targets = jnp.array([0.2, 0.0, 0.0, 0.0])
    # |error| <= 1: 0.5 e^2 -> 0.02, 0.125.  |error| > 1: |e| - 0.5 -> 2.5, 1.5.
    all_valid = masked_huber_loss(predictions, targets, jnp.ones(4, bool), 1.0)
    np.testing.assert_allclose(all_valid, (0.02 + 0.125 + 2.5 + 1.5) / 4, rtol=1e-6)
    masked = masked_huber_loss(predictions, targets, jnp.array([True, True, True, False]), 1.0)
    np.testing.assert_allclose(masked, (0.02 + 0.125 + 2.5) / 3, rtol=1e-6)
    # delta 2: error 3 -> 2 * (3 - 1) = 4, error -2 -> 0.5 * 4 = 2.
    wide = masked_huber_loss(predictions, targets, jnp.ones(4, bool), 2.0)
    np.testing.assert_allclose(wide, (0.02 + 0.125 + 4.0 + 2.0) / 4, rtol=1e-6)
    assert float(masked_huber_loss(predictions, targets, jnp.zeros(4, bool), 1.0)) == 0.0


def test_soft_target_update(lowlevel):
    _, init, update, make_batch = lowlevel
    distinct_target = init(jax.random.key(7)).params
    state = init(jax.random.key(0)).replace(target_params=distinct_target)
    new_state, metrics = update(state, make_batch(jax.random.key(1), jnp.ones(8, bool)))
    assert int(new_state.step) == 1 and np.isfinite(float(metrics["loss"]))

    def check(new_target, new_online, old_target):
        assert not np.allclose(new_online, old_target)
        expected = np.float32(0.005) * np.asarray(new_online) + np.float32(0.995) * np.asarray(old_target)
        np.testing.assert_allclose(new_target, expected, rtol=1e-6, atol=1e-7)

    jax.tree_util.tree_map(check, new_state.target_params, new_state.params, distinct_target)


def test_invalid_transitions_are_ignored(lowlevel):
    _, init, update, make_batch = lowlevel
    state = init(jax.random.key(0))
    valid = jnp.array([True, False, True, True, False, True, True, False])
    batch = make_batch(jax.random.key(2), valid)
    # What a physics blow-up leaves behind: NaN and inf in the invalid items.
    broken = dict(batch)
    broken["obs"] = batch["obs"].at[1].set(jnp.nan)
    broken["next_obs"] = batch["next_obs"].at[4].set(jnp.inf)
    broken["reward"] = batch["reward"].at[7].set(jnp.nan).at[1].set(1e9)
    only_valid = jax.tree_util.tree_map(lambda x: x[np.asarray(valid)], batch)

    state_broken, metrics_broken = update(state, broken)
    state_valid, metrics_valid = update(state, only_valid)
    np.testing.assert_allclose(metrics_broken["loss"], metrics_valid["loss"], rtol=1e-5)
    np.testing.assert_allclose(metrics_broken["valid_fraction"], 5 / 8)
    jax.tree_util.tree_map(
        lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7), state_broken.params, state_valid.params
    )


def global_batch(key):
    """Three global transitions; the third is invalid and its height map is NaN."""
    keys = jax.random.split(key, 4)
    heightmaps = jax.random.uniform(keys[0], (2, 3, 224, 224, 1), maxval=0.08)
    vectors = jax.random.uniform(keys[1], (2, 3, 6), minval=-0.25, maxval=0.25)
    return {
        "obs": {"heightmap": heightmaps[0].at[2].set(jnp.nan), "vector": vectors[0]},
        "action": jnp.array([0, 5, 9], jnp.int32),
        "reward": jnp.array([1.0, -0.5, 0.0]),
        "next_obs": {"heightmap": heightmaps[1], "vector": vectors[1]},
        "terminal": jnp.array([False, True, False]),
        "valid": jnp.array([True, True, False]),
    }


def test_global_update_with_batch_norm():
    network = make_network("global")
    state = jax.jit(lambda key: create_train_state(init_network("global", key), CONFIG))(jax.random.key(3))
    batch = jax.jit(global_batch)(jax.random.key(4))
    new_state, metrics = jax.jit(functools.partial(dqn_update, network=network, config=CONFIG))(state, batch)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree_util.tree_leaves(new_state))
    assert np.isfinite(float(metrics["loss"]))

    old_stats = jax.tree_util.tree_leaves(state.batch_stats)
    new_stats = jax.tree_util.tree_leaves(new_state.batch_stats)
    assert all(not np.allclose(old, new) for old, new in zip(old_stats, new_stats))
    for old, new, target in zip(old_stats, new_stats, jax.tree_util.tree_leaves(new_state.target_batch_stats)):
        np.testing.assert_allclose(target, 0.005 * new + 0.995 * old, rtol=1e-6, atol=1e-7)


def test_epsilon_schedule():
    config = DQNConfig(epsilon_start=1.0, epsilon_end=0.05, epsilon_decay_steps=1000)
    np.testing.assert_allclose(epsilon_at(0, config), 1.0)
    np.testing.assert_allclose(epsilon_at(500, config), 0.525, rtol=1e-6)
    np.testing.assert_allclose(epsilon_at(1000, config), 0.05, rtol=1e-6)
    np.testing.assert_allclose(epsilon_at(10**6, config), 0.05, rtol=1e-6)


def test_epsilon_greedy():
    q_values = jax.random.normal(jax.random.key(5), (16000, NUM_ACTIONS))
    greedy = np.asarray(epsilon_greedy(jax.random.key(6), q_values, 0.0))
    assert greedy.dtype == np.int32 and greedy.shape == (16000,)
    np.testing.assert_array_equal(greedy, np.argmax(q_values, axis=-1))

    uniform = np.asarray(epsilon_greedy(jax.random.key(7), q_values, 1.0))
    counts = np.bincount(uniform, minlength=NUM_ACTIONS)
    assert counts.min() > 850 and counts.max() < 1150  # 1000 expected, sd ~30
    assert abs(np.mean(uniform == greedy) - 1 / NUM_ACTIONS) < 0.01

    half = np.asarray(epsilon_greedy(jax.random.key(8), q_values, 0.5))
    assert abs(np.mean(half == greedy) - (0.5 + 0.5 / NUM_ACTIONS)) < 0.02


def best_strike(obs):
    """The sector (of 16) that the direction of (obs[0], obs[1]) falls in."""
    angle = jnp.mod(jnp.arctan2(obs[:, 1], obs[:, 0]), 2 * jnp.pi)
    return jnp.floor(angle / (2 * jnp.pi / NUM_ACTIONS)).astype(jnp.int32) % NUM_ACTIONS


def test_learns_contextual_bandit(lowlevel):
    """Reward 1 for the best of 16 actions, which depends on the observation.

    Runs the real acting, replay and update path in one jitted scan. A learner
    that ignores the observation (or never learns) picks the best action on
    about 1/16 of observations; the greedy policy must get it on > 80 %.
    """
    network, init, _, _ = lowlevel
    num_envs, num_steps = 16, 3000

    def random_obs(key):
        return jax.random.uniform(key, (num_envs, 6), minval=-1.0, maxval=1.0)

    def train_step(carry, key):
        state, buffer = carry
        obs_key, act_key, next_key, sample_key = jax.random.split(key, 4)
        obs = random_obs(obs_key)
        q_values, _ = apply_q(network, online_variables(state), obs)
        action = epsilon_greedy(act_key, q_values, epsilon_at(state.step, CONFIG))
        transitions = {
            "obs": obs,
            "action": action,
            "reward": (action == best_strike(obs)).astype(jnp.float32),
            "next_obs": random_obs(next_key),
            "terminal": jnp.ones(num_envs, bool),
            "valid": jnp.ones(num_envs, bool),
        }
        buffer = replay_add_batch(buffer, transitions)
        batch = replay_sample(buffer, sample_key, CONFIG.batch_size)
        state, metrics = dqn_update(state, batch, network, CONFIG)
        return (state, buffer), metrics["loss"]

    @jax.jit
    def train(state, key):
        example = {
            "obs": jnp.zeros(6),
            "action": jnp.zeros((), jnp.int32),
            "reward": jnp.zeros(()),
            "next_obs": jnp.zeros(6),
            "terminal": jnp.zeros((), bool),
            "valid": jnp.zeros((), bool),
        }
        buffer = replay_init(example, 10_000)
        (state, _), losses = jax.lax.scan(train_step, (state, buffer), jax.random.split(key, num_steps))
        return state, losses

    state, losses = train(init(jax.random.key(10)), jax.random.key(11))
    test_obs = jax.random.uniform(jax.random.key(12), (4096, 6), minval=-1.0, maxval=1.0)
    q_values, _ = apply_q(network, online_variables(state), test_obs)
    accuracy = float(jnp.mean(jnp.argmax(q_values, axis=-1) == best_strike(test_obs)))
    assert accuracy > 0.8, f"greedy accuracy {accuracy:.3f}; final loss {float(losses[-1]):.4f}"


def test_compute_targets_bootstrap_from_the_target_network():
    """Non-terminal items: y = r + gamma * Q_target(s', argmax_a Q_online(s', a)), with target
    parameters unlike the online ones; terminal items: y = r."""
    network = make_network("lowlevel")
    state = create_train_state(init_network("lowlevel", jax.random.PRNGKey(0)), CONFIG)
    other = init_network("lowlevel", jax.random.PRNGKey(1))["params"]
    state = state.replace(target_params=other)
    batch = lowlevel_batch(jax.random.PRNGKey(2), jnp.ones(12, bool))
    targets = np.asarray(compute_targets(state, batch, network, 0.9))
    q_online = np.asarray(apply_q(network, {"params": state.params}, batch["next_obs"])[0])
    q_target = np.asarray(apply_q(network, {"params": other}, batch["next_obs"])[0])
    assert not np.allclose(q_online, q_target)
    # The two networks rank the next actions differently on some items: their argmaxes differ.
    assert (q_online.argmax(1) != q_target.argmax(1)).any()
    chosen = q_target[np.arange(12), q_online.argmax(1)]
    terminal = np.asarray(batch["terminal"])
    expected = np.asarray(batch["reward"]) + 0.9 * np.where(terminal, 0.0, chosen)
    assert (~terminal).sum() >= 6
    np.testing.assert_allclose(targets, expected, rtol=1e-5, atol=1e-6)
