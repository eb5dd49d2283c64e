"""PQN: its λ-returns against their definition as a mixture of n-step returns, its update, the
LayerNorm networks it learns with, and training and resuming by ``train.py --algorithm pqn`` on a
tiny low-level configuration."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import cli_matmul_precision, run_all_chunks

from mjx_strike import flags
from mjx_strike import train as train_cli
from mjx_strike.agent import checkpoint, dqn, networks, pqn
from mjx_strike.agent.config import PQN, default_config
from mjx_strike.agent.train import checkpoint_tree, make_train
from mjx_strike.decision.policies import load_policy

TINY = flags.replaced(
    default_config("lowlevel", PQN),
    {"num_envs": 4, "total_strikes": 32, "strikes_per_iteration": 4, "iterations_per_chunk": 1, "eval_episodes": 4,
     "env.max_strikes": 3, "pqn.minibatches": 2, "pqn.epochs": 2, "dqn.epsilon_decay_steps": 16},
)
TINY_FLAGS = [
    "--agent", "lowlevel", "--algorithm", "pqn", "--num-envs", "4", "--total-strikes", "32",
    "--strikes-per-iteration", "4", "--chunk-iterations", "1", "--eval-episodes", "4", "--max-strikes", "3",
    "--pqn-minibatches", "2", "--pqn-epochs", "2", "--epsilon-decay-strikes", "16", "--no-progress",
]  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def train_py_precision():
    with cli_matmul_precision():
        yield


def reference_lambda_returns(reward, next_value, terminal, done, valid, discount, td_lambda):
    """G^λ_t = (1 - λ) Σ_{n<H} λ^(n-1) G^(n)_t + λ^(H-1) G^(H)_t, with H the strikes from t to the
    end of its chain (its episode's end, the strike before an invalid one, or the last strike),
    and G^(n)_t the n-step return bootstrapped from the value after strike t + n - 1."""
    steps, envs = reward.shape
    ends = done | np.concatenate([~valid[1:], np.ones((1, envs), bool)])
    out = np.zeros((steps, envs))
    for e in range(envs):
        for t in range(steps):
            end = next(k for k in range(t, steps) if ends[k, e])
            horizon = end - t + 1

            def n_step(n, t=t, e=e):
                rewards = sum(discount**k * reward[t + k, e] for k in range(n))
                last = t + n - 1
                return rewards + discount**n * (1.0 - terminal[last, e]) * next_value[last, e]

            mixture = sum((1 - td_lambda) * td_lambda ** (n - 1) * n_step(n) for n in range(1, horizon))
            out[t, e] = mixture + td_lambda ** (horizon - 1) * n_step(horizon)
    return out


def random_strikes(seed, steps=7, envs=6):
    rng = np.random.default_rng(seed)
    done = rng.uniform(size=(steps, envs)) < 0.25
    terminal = done & (rng.uniform(size=(steps, envs)) < 0.6)  # the other ends are truncations
    valid = rng.uniform(size=(steps, envs)) > 0.1
    done |= ~valid  # a blown-up strike ends its episode
    return (rng.normal(size=(steps, envs)), rng.normal(size=(steps, envs)), terminal, done, valid)


@pytest.mark.parametrize("td_lambda", [0.0, 0.65, 1.0])
def test_lambda_returns_are_the_mixture_of_n_step_returns(td_lambda):
    for seed in range(3):
        strikes = random_strikes(seed)
        got = pqn.lambda_returns(*map(jnp.asarray, strikes), 0.9, td_lambda)
        want = reference_lambda_returns(*strikes, 0.9, td_lambda)
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)


def test_lambda_zero_gives_one_step_targets_and_a_terminal_strike_its_reward():
    reward, value, terminal, done, valid = random_strikes(4)
    got = np.asarray(pqn.lambda_returns(reward, value, terminal, done, valid, 0.9, 0.0))
    np.testing.assert_allclose(got, reward + 0.9 * (1 - terminal) * value, rtol=1e-5, atol=1e-5)
    assert terminal.any()
    np.testing.assert_allclose(got[terminal], reward[terminal], rtol=1e-6)


def test_a_blown_up_strike_reaches_no_other_strike_s_return():
    reward, value, terminal, done, valid = (np.zeros((3, 1)), np.ones((3, 1)), np.zeros((3, 1), bool),
                                            np.zeros((3, 1), bool), np.ones((3, 1), bool))
    valid[1], done[1] = False, True
    reward[1], value[1] = np.nan, np.nan
    got = np.asarray(pqn.lambda_returns(reward, value, terminal, done, valid, 0.9, 0.8))
    assert got[0, 0] == pytest.approx(0.9) and got[2, 0] == pytest.approx(0.9)


@pytest.fixture(scope="module")
def lowlevel_layer_network():
    return networks.make_network("lowlevel", "layer")


def update_batch(seed, count=32):
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.uniform(-0.2, 0.2, (count, 6)).astype(np.float32),
        "action": rng.integers(0, 16, count).astype(np.int32),
        "target": rng.normal(size=count).astype(np.float32),
        "valid": np.ones(count, bool),
    }


def test_pqn_updates_move_the_taken_q_values_to_their_targets(lowlevel_layer_network):
    network, config = lowlevel_layer_network, dqn.DQNConfig(learning_rate=3e-3)
    state = pqn.create_train_state(networks.init_network("lowlevel", jax.random.PRNGKey(0), "layer"), config)
    batch = update_batch(0)
    update = jax.jit(lambda s, b: pqn.pqn_update(s, b, network, config))
    state, first = update(state, batch)
    for _ in range(200):
        state, metrics = update(state, batch)
    assert float(metrics["loss"]) < 0.1 * float(first["loss"])
    q = networks.apply_q(network, dqn.online_variables(state), batch["obs"])[0]
    taken = np.take_along_axis(np.asarray(q), batch["action"][:, None], -1)[:, 0]
    assert np.mean(np.abs(taken - batch["target"])) < 0.01 and int(state.step) == 201


def test_invalid_items_leave_no_trace_in_a_pqn_update(lowlevel_layer_network):
    network, config = lowlevel_layer_network, dqn.DQNConfig()
    state = pqn.create_train_state(networks.init_network("lowlevel", jax.random.PRNGKey(1), "layer"), config)
    clean, garbage = update_batch(2), update_batch(2)
    clean["valid"][::3] = garbage["valid"][::3] = False
    garbage["obs"][::3], garbage["target"][::3] = np.nan, np.inf
    clean["obs"][::3], clean["target"][::3], clean["action"][::3] = 0.3, 5.0, 7
    update = jax.jit(lambda s, b: pqn.pqn_update(s, b, network, config)[0].params)
    for a, b in zip(jax.tree.leaves(update(state, clean)), jax.tree.leaves(update(state, garbage)), strict=True):
        np.testing.assert_array_equal(a, b)
        assert np.all(np.isfinite(a))


@pytest.mark.parametrize("agent", networks.AGENTS)
def test_each_network_s_normalisation_is_told_by_its_variables(agent):
    for normalization in networks.allowed_normalizations(agent):
        variables = jax.eval_shape(lambda k, n=normalization: networks.init_network(agent, k, n), jax.random.PRNGKey(0))
        assert networks.normalization_of(variables) == normalization
    assert networks.normalization_of(jax.eval_shape(lambda k: networks.init_network(agent, k),
                                                    jax.random.PRNGKey(0))) == networks.DEFAULT_NORMALIZATION[agent]
    with pytest.raises(ValueError, match="normalization 'group'"):
        networks.make_network(agent, "group")


def test_the_low_level_network_has_no_batchnorm():
    with pytest.raises(ValueError, match="normalization 'batch' of the lowlevel network"):
        networks.make_network("lowlevel", "batch")


def test_a_config_whose_strikes_do_not_split_into_minibatches_is_refused():
    with pytest.raises(ValueError, match="do not split into 3 equal PQN minibatches"):
        flags.replaced(TINY, {"pqn.minibatches": 3}).validate()


@pytest.fixture(scope="module")
def trainer():
    return make_train(TINY)


@pytest.fixture(scope="module")
def trained(trainer):
    return run_all_chunks(trainer)


def test_pqn_chunks_learn_from_their_own_strikes_without_a_buffer(trained):
    states, metrics = trained
    stored = [jax.tree_util.keystr(path) for path, _ in jax.tree_util.tree_leaves_with_path(checkpoint_tree(states[0]))]
    assert states[0].buffer is None and not any(name.startswith("['buffer']") for name in stored)
    assert not hasattr(states[0].learner, "target_params")
    per_chunk = TINY.iterations_per_chunk * TINY.pqn.epochs * TINY.pqn.minibatches
    assert [int(m["gradient_steps"]) for m in metrics] == [per_chunk * (i + 1) for i in range(TINY.num_chunks)]
    assert [int(m["strikes"]) for m in metrics] == [TINY.strikes_per_chunk * (i + 1) for i in range(TINY.num_chunks)]
    for m in metrics:
        assert np.isfinite(m["loss"]) and m["learning_iterations"] == TINY.iterations_per_chunk
    first, last = (jax.tree.leaves(s.learner.params) for s in (states[0], states[-1]))
    assert any(not np.allclose(a, b) for a, b in zip(first, last, strict=True))
    assert any("norm" in jax.tree_util.keystr(path) for path, _ in jax.tree_util.tree_leaves_with_path(
        states[-1].learner.params))


def test_pqn_training_repeats_with_its_seed(trainer, trained):
    again, metrics = run_all_chunks(trainer)
    for a, b in zip(jax.tree.leaves(again[-1].learner), jax.tree.leaves(trained[0][-1].learner), strict=True):
        np.testing.assert_array_equal(a, b)
    assert metrics == trained[1]


def test_train_py_trains_by_pqn_resumes_and_ships_a_layernorm_policy(tmp_path, trainer, trained, capsys):
    out = tmp_path / "run"
    half = TINY.strikes_per_chunk * (TINY.num_chunks // 2)
    flags_half = [*TINY_FLAGS]
    flags_half[flags_half.index("--total-strikes") + 1] = str(half)
    assert train_cli.main([*flags_half, "--out", str(out)]) == 0
    assert train_cli.main(["--out", str(out), "--resume", "--algorithm", "dqn"]) == 2
    assert "was trained by pqn, not --algorithm dqn" in capsys.readouterr().err
    assert train_cli.main(["--out", str(out), "--resume", "--total-strikes", str(TINY.total_strikes),
                           "--no-progress"]) == 0
    config = json.loads((out / "config.json").read_text())["config"]
    assert config["algorithm"] == PQN and config["pqn"]["epochs"] == 2
    resumed = checkpoint.restore_checkpoint(checkpoint.read_checkpoint(out / "checkpoint"),
                                            checkpoint_tree(trainer.state_shapes))
    for a, b in zip(jax.tree.leaves(resumed["learner"]), jax.tree.leaves(trained[0][-1].learner), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)

    policy = load_policy(out / "policy.msgpack", "lowlevel")
    assert networks.normalization_of(policy.variables) == "layer"
    obs = np.float32([0.05, -0.02, 0.3, 0.1, 0.1, 0.0])
    network = networks.make_network("lowlevel", "layer")
    q = np.asarray(networks.apply_q(network, policy.variables, obs[None])[0][0])
    assert policy.ranked_actions(obs) == [int(a) for a in np.argsort(-q, kind="stable")]
