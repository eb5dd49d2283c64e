"""The training functions, the training driver and ``train.py`` on a tiny low-level configuration.

Everything here shares one compiled chunk (``make_train`` is cached per config, and ``train.py``
runs in-process): compiling MJX on a 2-core CPU costs tens of seconds per program.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import TRAIN_SCRIPT, cli_matmul_precision, run_all_chunks
from flax import serialization

from mjx_strike import files, flags
from mjx_strike import train as train_cli
from mjx_strike.agent import checkpoint as ckpt
from mjx_strike.agent import driver, replay, training_log
from mjx_strike.agent.config import TrainConfig
from mjx_strike.agent.dqn import DQNConfig, create_train_state
from mjx_strike.agent.networks import init_network
from mjx_strike.agent.train import (
    ONE_SHOT_COMPILER_OPTIONS,
    _collision_free,
    _empty_tracker,
    _track_first_episode,
    checkpoint_tree,
    make_train,
)
from mjx_strike.core import heightmap
from mjx_strike.envs.config import EnvConfig
from mjx_strike.envs.strike_env import StrikeEnv

TINY = TrainConfig(
    num_envs=4,
    total_strikes=24,  # 2 chunks of 3 iterations x 4 environments
    strikes_per_iteration=1,
    gradient_steps=2,
    iterations_per_chunk=3,
    buffer_size=64,
    learning_starts=8,
    eval_episodes=4,
    env=EnvConfig(max_strikes=3, render_heightmap=False),
    dqn=DQNConfig(batch_size=8, epsilon_decay_steps=16),
)
TINY_FLAGS = [
    "--agent", "lowlevel", "--num-envs", "4", "--total-strikes", "24", "--gradient-steps", "2",
    "--strikes-per-iteration", "1", "--chunk-iterations", "3", "--buffer-size", "64",
    "--learning-starts", "8", "--eval-episodes", "4", "--max-strikes", "3", "--batch-size", "8",
    "--epsilon-decay-strikes", "16", "--no-progress",
]  # fmt: skip


def test_evaluation_tracks_each_environment_s_first_episode():
    """Four evaluation environments over three strikes: 0 succeeds at strike 1 and then leaves the
    table in its next episode, 1 leaves the table at strike 2, 2 never finishes, 3 succeeds at
    strike 2 after moving one obstacle 6 mm in each strike. Only the first episode counts; its
    obstacle displacement adds up until it ends, and each obstacle's travel decides whether the
    success was collision-free (0: no obstacle beyond 1 cm although 1.2 cm in all; 3: one 1.2 cm)."""

    def stepped(done, success, out_of_bounds, strikes, distance, moved):
        moved = jnp.array(moved, jnp.float32)
        return SimpleNamespace(
            done=jnp.array(done),
            metrics={"success": jnp.array(success), "out_of_bounds": jnp.array(out_of_bounds),
                     "goal_distance": jnp.array(distance, jnp.float32),
                     "obstacle_displacement": jnp.sum(moved, axis=-1),
                     "obstacle_moved": moved},
            info={"episode_strikes": jnp.array(strikes, jnp.int32)},
        )

    steps = [
        stepped([True, False, False, False], [True, False, False, False], [False] * 4, [1, 0, 0, 0],
                [0.01, 0.2, 0.3, 0.2], [[0.006, 0.006], [0.1, 0.1], [0.0, 0.0], [0.006, 0.0]]),
        stepped([True, True, False, True], [False, False, False, True], [True, True, False, False], [1, 2, 0, 2],
                [0.3, 0.25, 0.3, 0.02], [[0.25, 0.25], [0.3, 0.0], [0.0, 0.0], [0.006, 0.0]]),
        stepped([False] * 4, [False] * 4, [False] * 4, [0, 0, 0, 0], [0.3, 0.3, 0.3, 0.3], [[0.5, 0.5]] * 4),
    ]
    tracker = _empty_tracker(4, 2)
    for step in steps:
        tracker = _track_first_episode(tracker, step)
    free = jax.device_get(_collision_free(tracker))
    tracker = jax.device_get(tracker)
    np.testing.assert_array_equal(tracker["finished"], [True, True, False, True])
    np.testing.assert_array_equal(tracker["success"], [True, False, False, True])
    np.testing.assert_array_equal(tracker["out_of_bounds"], [False, True, False, False])
    np.testing.assert_array_equal(tracker["strikes"], [1, 2, 0, 2])
    np.testing.assert_allclose(tracker["goal_distance"], [0.01, 0.25, 0.0, 0.02], rtol=1e-6)
    np.testing.assert_allclose(tracker["obstacle_displacement"], [0.012, 0.5, 1.0, 0.012], rtol=1e-6)
    np.testing.assert_array_equal(free, [True, False, False, False])


def scripted_evaluation_start(state, env_config, edge_envs):
    """``state`` whose greedy policy always strikes +x (action 0) and whose evaluation episodes
    start with the target at the centre, or 1.5 cm inside the +x edge for the environments in
    ``edge_envs``, goals far behind: an edge environment leaves the table at its first strike, a
    centre one is truncated at the strike limit."""
    env = StrikeEnv(env_config)
    params = jax.device_get(state.learner.params)
    head = params["q_values"]
    params = {**params, "q_values": {"kernel": np.zeros_like(head["kernel"]),
                                     "bias": np.eye(head["bias"].shape[0], dtype=head["bias"].dtype)[0]}}
    start = jax.device_get(state.eval_start)
    n = start.goal.shape[0]
    target = np.zeros((n, 3), np.float32)
    target[list(edge_envs), 0] = 0.235
    goal = np.tile(np.array([-0.2, -0.2, 0.0], np.float32), (n, 1))
    data = jax.jit(jax.vmap(env.place))(start.params, jnp.asarray(target), jnp.zeros((n, 0, 3)))
    obs = np.concatenate([target, goal], 1)
    eval_start = start.replace(data=jax.device_get(data), goal=goal, obs=obs, final_obs=obs)
    return state.replace(learner=state.learner.replace(params=params, target_params=params), eval_start=eval_start)


@pytest.fixture(scope="module", autouse=True)
def train_py_precision():
    with cli_matmul_precision():
        yield


@pytest.fixture(scope="module")
def trainer():
    return make_train(TINY)


@pytest.fixture(scope="module")
def trained(trainer):
    """Two chunks from seed 0: (states after each chunk, metrics of each chunk)."""
    return run_all_chunks(trainer)


@pytest.fixture(scope="module")
def cli():
    return train_cli


def params_of(state):
    return jax.device_get(state.learner.params)


def assert_trees_equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"num_envs": 0}, "TrainConfig.num_envs must be a positive integer"),
        ({"env.task": "upper"}, "TrainConfig.env.task must be one of lowlevel, global"),
        ({"buffer_size": 3}, "smaller than the 4 transitions"),
        ({"learning_starts": 100}, "learning would never start"),
        ({"iterations_per_chunk": 2}, "shorter than max_strikes 3"),
        ({"dqn.discount": 1.5}, "TrainConfig.dqn.discount must be in [0, 1]"),
        ({"dqn.tau": 0.0}, "TrainConfig.dqn.tau must be in (0, 1]"),
        ({"env.collision_penalty_scale": -1.0}, "collision_penalty_scale must be a finite number >= 0"),
        ({"env.obstacle_moved_penalty": float("nan")}, "obstacle_moved_penalty must be a finite number >= 0"),
        ({"env.obstacle_moved_threshold": 0.0}, "obstacle_moved_threshold must be a finite number > 0"),
        ({"env.out_of_bounds_penalty": -5.0}, "out_of_bounds_penalty must be a finite number >= 0"),
        ({"select_metric": "eval_return"}, "select_metric must be one of"),
        ({"dqn.learning_rate": float("inf")}, "learning_rate must be a finite number > 0"),
        ({"env.start_margin": -0.01}, "start_margin must be in [0, 0.165)"),
        ({"env.render_heightmap": True}, "render_heightmap must be False"),
    ],
)
def test_impossible_configs_are_refused(change, message):
    with pytest.raises(ValueError) as error:
        flags.replaced(TINY, change).validate()
    assert message in str(error.value)


def test_config_round_trips_through_a_dict_and_the_flat_form_of_earlier_versions_loads():
    assert TrainConfig.from_dict(TINY.to_dict()) == TINY
    # Before 0.2.0 the environment's settings stood beside the run's, under their flags' names.
    flat = {name: value for name, value in TINY.to_dict().items() if name != "env"}
    flat.update(agent="global", max_strikes=3, collision_penalty=1000.0, out_of_bounds_penalty=300.0,
                start_margin=0.0, impl="jax", integrator="euler")
    restored = TrainConfig.from_dict(flat)
    assert restored.agent == "global" and restored.env.max_strikes == 3
    assert restored.env.collision_penalty_scale == 1000.0 and restored.env.out_of_bounds_penalty == 300.0
    assert restored.env.start_margin == 0.0 and restored.env.integrator == "euler"
    assert restored.env.render_heightmap is False and restored.dqn == TINY.dqn
    with pytest.raises(ValueError, match="surprise"):
        TrainConfig.from_dict({**TINY.to_dict(), "surprise": 1})


def test_chunks_count_strikes_updates_and_evaluation(trained):
    states, metrics = trained
    assert [int(m["strikes"]) for m in metrics] == [12, 24]
    assert [int(s.buffer.size) for s in states] == [0, 12, 24]
    # Learning starts once 8 strikes are in the buffer: iteration 2 of chunk 1, then every one.
    assert [int(m["learning_iterations"]) for m in metrics] == [2, 3]
    assert int(states[-1].learner.step) == 5 * TINY.gradient_steps
    for m in metrics:
        assert m["eval_finished"] == 1.0  # every evaluation episode ended inside its chunk
        assert 1 <= m["eval_strikes"] <= TINY.env.max_strikes
        assert np.isfinite(m["loss"]) and m["loss"] > 0
    # Epsilon decays over 16 strikes: at the last iteration of chunk 1, 8 strikes had been taken.
    np.testing.assert_allclose(metrics[0]["epsilon"], 1.0 + (8 / 16) * (0.05 - 1.0), rtol=1e-6)
    np.testing.assert_allclose(metrics[1]["epsilon"], 0.05, rtol=1e-6)
    # The target network follows the online one softly.
    learner = states[-1].learner
    assert not np.allclose(learner.params["q_values"]["kernel"], learner.target_params["q_values"]["kernel"])


def test_chunk_evaluation_reports_the_first_episodes(trainer, trained):
    """Evaluation episodes with known ends (see ``scripted_evaluation_start``): environments 1-3
    leave the table at their first strike, environment 0 runs its 3 strikes."""
    state = scripted_evaluation_start(trained[0][0], TINY.env, edge_envs=(1, 2, 3))
    _, m = trainer.run_chunk(state)
    m = jax.device_get(m)
    assert m["eval_finished"] == 1.0 and m["eval_success"] == 0.0
    assert m["eval_out_of_bounds"] == 0.75
    assert m["eval_strikes"] == pytest.approx((3 + 1 + 1 + 1) / 4)


def test_replay_keeps_the_true_next_observation(trained):
    """Slot t * N + e holds environment e's strike t: a strike that ended its episode bootstraps
    from where the target really went, not from the next episode's start."""
    buffer = trained[0][-1].buffer
    data = jax.tree.map(lambda x: x[: int(buffer.size)], jax.device_get(buffer.data))
    n = TINY.num_envs
    obs, next_obs = data["obs"].reshape(-1, n, 6), data["next_obs"].reshape(-1, n, 6)
    ended = (data["terminal"] | data["truncated"] | ~data["valid"]).reshape(-1, n)
    assert ended.any() and (~ended[:-1]).any()
    assert not (data["terminal"] & data["truncated"]).any()
    for t in range(obs.shape[0] - 1):
        for e in range(n):
            if ended[t, e]:
                # Same episode: its goal, not the fresh episode's.
                np.testing.assert_array_equal(next_obs[t, e, 3:], obs[t, e, 3:])
                assert not np.array_equal(next_obs[t, e], obs[t + 1, e])
            else:
                np.testing.assert_array_equal(next_obs[t, e], obs[t + 1, e])
    # Only the strike limit truncates: 3 strikes without reaching the goal or leaving the table.
    assert data["truncated"].any()


def test_a_restored_state_has_the_types_of_a_fresh_one(trained, tmp_path):
    # Equal shapes, dtypes and weak types: otherwise the first chunk after a restore (the
    # sharded test's, a notebook's) compiles the whole training step again.
    path = tmp_path / "checkpoint"
    ckpt.save_checkpoint(path, 1, "lowlevel", TINY.to_dict(), checkpoint_tree(trained[0][1]), {"seed": 0})
    restored = driver.restore_state(trained[0][0], ckpt.read_checkpoint(path))
    fresh = jax.tree_util.tree_leaves_with_path(trained[0][0])
    differ = [(jax.tree_util.keystr(key), jax.typeof(a), jax.typeof(b))
              for (key, a), b in zip(fresh, jax.tree.leaves(restored), strict=True)
              if jax.typeof(a) != jax.typeof(b)]
    assert differ == []


def test_same_seed_gives_the_same_training(trainer, trained):
    state = trainer.init(jax.random.PRNGKey(0))
    for _ in range(TINY.num_chunks):
        state, _ = trainer.run_chunk(state)
    assert_trees_equal(params_of(state), params_of(trained[0][-1]))
    assert_trees_equal(jax.device_get(state.buffer), jax.device_get(trained[0][-1].buffer))


def test_training_is_vmappable_over_seeds(trainer, trained):
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    compiled = jax.jit(jax.vmap(trainer.train)).lower(keys).compile(ONE_SHOT_COMPILER_OPTIONS)
    states, metrics = compiled(keys)
    assert metrics["strikes"].tolist() == [[12, 24], [12, 24]]
    assert metrics["eval_finished"].tolist() == [[1.0, 1.0], [1.0, 1.0]]
    # Seed 0 under vmap starts as the seed-0 run: the same episodes and exploratory strikes (later
    # strikes may part by rounding, since another program simulates them).
    n = TINY.num_envs
    reference = jax.device_get(trained[0][-1].buffer.data)
    for name in ("obs", "action"):
        np.testing.assert_array_equal(states.buffer.data[name][0, :n], reference[name][:n])
    np.testing.assert_allclose(states.buffer.data["reward"][0, :n], reference["reward"][:n], rtol=1e-3, atol=1e-3)
    seed0, seed1 = (jax.tree.map(lambda p, i=i: p[i], states.learner.params) for i in (0, 1))
    assert not np.allclose(seed0["hidden_0"]["kernel"], seed1["hidden_0"]["kernel"])


def test_global_agent_learns_from_rendered_maps():
    """The global agent's buffer holds geometry; its batches are rendered into height maps."""
    config = flags.replaced(TINY, {"env.task": "global", "gradient_steps": 3})
    trainer = make_train(config)
    n = 8
    rng = np.random.default_rng(0)
    poses = rng.uniform(-0.15, 0.15, (n, 3, 3)).astype(np.float32)
    sizes = np.tile(np.float32([[0.1, 0.09, 0.03], [0.05, 0.05, 0.04], [0.025, 0.025, 0.06]]), (n, 1, 1))
    kinds = np.tile(np.int32([heightmap.SHAPE_BOX, heightmap.SHAPE_BOX, heightmap.SHAPE_CYLINDER]), (n, 1))
    obs = {
        "vector": np.concatenate([poses[:, 0], rng.uniform(-0.2, 0.2, (n, 3))], -1).astype(np.float32),
        "object_kinds": kinds,
        "object_poses": poses,
        "object_sizes": sizes,
    }
    network_obs = trainer.network_obs(obs)
    expected = heightmap.render_heightmap(kinds[2], poses[2], sizes[2], np.ones(3, bool))
    np.testing.assert_array_equal(network_obs["heightmap"][2, ..., 0], expected)
    assert network_obs["heightmap"].shape == (n, 224, 224, 1) and float(expected.max()) == pytest.approx(0.06)

    items = {
        "obs": obs,
        "action": rng.integers(0, 16, n).astype(np.int32),
        "reward": rng.normal(size=n).astype(np.float32),
        "next_obs": obs,
        "terminal": np.arange(n) % 2 == 0,
        "truncated": np.zeros(n, bool),
        "valid": np.ones(n, bool),
    }
    buffer = replay.replay_init(jax.tree.map(lambda x: x[0], items), 16)
    buffer = replay.replay_add_batch(buffer, items)
    learner = create_train_state(init_network("global", jax.random.PRNGKey(0)), config.dqn)
    new_learner, metrics = jax.jit(trainer.learn)(learner, buffer, jax.random.PRNGKey(1))
    assert int(new_learner.step) == 3 and np.isfinite(float(metrics["loss"]))
    before = learner.batch_stats["cnn1"]["batch_norm_0"]["mean"]
    assert not np.allclose(new_learner.batch_stats["cnn1"]["batch_norm_0"]["mean"], before)


def test_cli_refuses_impossible_settings_and_writes_nothing(cli, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main([*TINY_FLAGS, "--num-envs", "0", "--out", str(out)]) == 2
    assert "--num-envs must be a positive integer, got 0" in capsys.readouterr().err
    assert cli.main(["--agent", "upper", "--out", str(out)]) == 2
    assert "invalid choice: 'upper'" in capsys.readouterr().err
    assert cli.main([*TINY_FLAGS, "--out", str(out), "--resume"]) == 2
    assert "no such checkpoint directory" in capsys.readouterr().err
    assert not out.exists()


def test_cli_trains_is_interrupted_and_resumes(cli, trainer, trained, tmp_path, monkeypatch, capsys, sigterm_guard):
    out = tmp_path / "run"

    save_checkpoint = ckpt.save_checkpoint
    signalled = []

    def interrupt_while_checkpointing_the_first_chunk(*args, **kwargs):
        save_checkpoint(*args, **kwargs)
        if not signalled:
            signalled.append(True)
            # What `kill` or a batch scheduler sends: the command stops as on Ctrl-C, here before
            # the chunk's curve is drawn; its record must be kept all the same.
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)

    monkeypatch.setattr(ckpt, "save_checkpoint", interrupt_while_checkpointing_the_first_chunk)
    assert cli.main([*TINY_FLAGS, "--out", str(out), "--keep-snapshots"]) == 130
    monkeypatch.undo()
    assert "interrupted: checkpoint of 12 strikes" in capsys.readouterr().err
    records = training_log.read_records(out / "metrics.jsonl")
    assert [r["strikes"] for r in records] == [12]
    assert records[0]["eval_policy_strikes"] == 0 and records[0]["compile_s"] >= 0

    # Without --resume an existing run is not overwritten.
    before = snapshot(out)
    assert cli.main([*TINY_FLAGS, "--out", str(out)]) == 2
    assert "pass --resume" in capsys.readouterr().err
    # A checkpoint of the other agent or of other shapes is refused, and nothing is written.
    assert cli.main(["--agent", "global", "--out", str(out), "--resume"]) == 2
    assert "checkpoint of the 'lowlevel' agent, not of 'global'" in capsys.readouterr().err
    assert cli.main(["--num-envs", "8", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "does not fit these settings" in err and "['env_state']" in err and str(out / "checkpoint") in err
    assert cli.main(["--seed", "5", "--out", str(out), "--resume"]) == 2
    assert "trained with seed 0, not --seed 5" in capsys.readouterr().err
    assert snapshot(out) == before

    # A record torn by a kill mid-write (earlier versions appended) is dropped, and so is a record
    # written but interrupted before its chunk's checkpoint: that chunk runs again.
    with open(out / "metrics.jsonl", "a") as metrics_file:
        metrics_file.write('{"chunk": 2, "strikes": 24, "wall_s": -1.0}\n{"chunk": 3, "str')

    # Resuming takes the settings from the checkpoint and ends where an uninterrupted run ends.
    assert cli.main(["--out", str(out), "--resume", "--no-progress", "--keep-snapshots"]) == 0
    records = training_log.read_records(out / "metrics.jsonl")
    assert [r["strikes"] for r in records] == [12, 24]
    assert records[1]["eval_policy_strikes"] == 12 and records[1]["wall_s"] > records[0]["wall_s"]
    resumed = ckpt.read_checkpoint(out / "checkpoint")
    final = driver.restore_state(trained[0][-1], resumed)
    assert_trees_equal(params_of(final), params_of(trained[0][-1]))
    assert_trees_equal(jax.device_get(final.env_state.obs), jax.device_get(trained[0][-1].env_state.obs))
    assert int(final.strikes) == 24 and resumed.agent == "lowlevel"

    # The shipped policy is the best evaluated one, loadable for evaluation.
    variables = ckpt.load_policy_variables(out / "policy.msgpack", "lowlevel")
    assert set(variables) == {"params"}
    best = max(r["eval_success"] for r in records)
    assert ckpt.read_policy(out / "policy.msgpack")["metadata"]["eval_success"] == best
    with pytest.raises(ckpt.CheckpointError, match="policy.msgpack"):
        ckpt.load_policy_variables(out / "policy.msgpack", "global")
    png = (out / "learning_curve.png").read_bytes()
    assert png.startswith(b"\x89PNG")
    assert sorted(os.listdir(out)) == sorted(
        ["checkpoint", "config.json", "learning_curve.png", "metrics.jsonl", "policy.msgpack", "snapshots"]
    )
    # --keep-snapshots keeps every evaluated network, named by the strikes it had trained.
    snapshots = sorted(os.listdir(out / "snapshots"))
    assert snapshots == ["strikes_000000000.msgpack", "strikes_000000012.msgpack"]
    for name, record in zip(snapshots, records, strict=True):
        metadata = ckpt.read_policy(out / "snapshots" / name)["metadata"]
        assert metadata["strikes"] == record["eval_policy_strikes"]
        assert metadata["eval_success"] == record["eval_success"]
    best_record = max(records, key=lambda r: (r["eval_success"], -r["strikes"]))
    best_snapshot = out / "snapshots" / f"strikes_{best_record['eval_policy_strikes']:09d}.msgpack"
    assert (out / "policy.msgpack").read_bytes() == best_snapshot.read_bytes()
    # Every policy file names the run that made it.
    provenance = ckpt.read_policy(out / "policy.msgpack")["metadata"]["provenance"]
    assert provenance["command"].startswith("python train.py") and provenance["commit"]
    assert json.loads((out / "config.json").read_text())["config"] == TINY.to_dict()

    # The run has trained all its strikes: a new setting on --resume would change nothing, and
    # says so instead of exiting as if it had trained.
    before = snapshot(out)
    assert cli.main(["--out", str(out), "--resume", "--learning-rate", "3e-4"]) == 2
    assert "has trained all its 24 strikes (--total-strikes 24), so --learning-rate would change nothing" in \
        capsys.readouterr().err
    assert snapshot(out) == before


def error_line(capsys) -> str:
    """The one line of a refused run's stderr that reports the error; no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("train.py: error: ")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("seed", [-1, 2**32, 2**63])
def test_cli_refuses_seeds_outside_32_bits(cli, tmp_path, capsys, seed):
    # PRNGKey folds seeds onto 32 bits: -1 would train the run of 2**32 - 1, 2**32 that of 0.
    out = tmp_path / "run"
    assert cli.main([*TINY_FLAGS, "--seed", str(seed), "--out", str(out)]) == 2
    assert f"--seed must be in [0, 4294967295], got {seed}" in error_line(capsys)
    assert not out.exists()


def test_cli_refuses_a_learning_rate_of_infinity(cli, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main([*TINY_FLAGS, "--learning-rate", "inf", "--out", str(out)]) == 2
    assert "--learning-rate must be a finite number > 0, got inf" in error_line(capsys)
    assert not out.exists()


def test_cli_refuses_an_output_another_run_holds(cli, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    lock = out / driver.LOCK_NAME
    command = [sys.executable, "-c", HOLD_LOCK, files.__file__, str(lock)]
    holder = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert cli.main([*TINY_FLAGS, "--out", str(out)]) == 2
        assert f"--out {out} is in use by another training run (process {holder.pid})" in error_line(capsys)
        assert os.listdir(out) == [driver.LOCK_NAME]
    finally:
        holder.kill()  # dies without letting go itself: the kernel drops its lock
        holder.wait()
    with files.exclusive_lock(lock):
        assert lock.read_text() == f"{os.getpid()}\n"
    assert os.listdir(out) == []


# Another run holding a lock (mjx_strike/files.py alone, which starts faster than the package).
HOLD_LOCK = """
import importlib.util, sys, time
spec = importlib.util.spec_from_file_location("files", sys.argv[1])
files = importlib.util.module_from_spec(spec)
spec.loader.exec_module(files)
with files.exclusive_lock(sys.argv[2]):
    print("locked", flush=True)
    time.sleep(120)
"""


@pytest.mark.parametrize("where", ["under a file", "in a read-only directory"])
def test_cli_refuses_an_output_it_cannot_write(cli, tmp_path, capsys, where):
    if where == "under a file":
        (tmp_path / "file").write_text("")
        out, reason = tmp_path / "file" / "run", "Not a directory"
    else:
        if os.geteuid() == 0:
            pytest.skip("root writes into read-only directories")
        (tmp_path / "readonly").mkdir(mode=0o555)
        out, reason = tmp_path / "readonly" / "run", "Permission denied"
    assert cli.main([*TINY_FLAGS, "--out", str(out)]) == 2
    assert f"--out {out} cannot be written: {reason}" in error_line(capsys)
    assert not out.exists()


def snapshot(directory) -> dict:
    """{relative path: bytes} of every file under ``directory``."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("damage", ["older msgpack format", "flipped bytes", "missing step"])
def test_cli_refuses_a_damaged_or_older_checkpoint(cli, trained, tmp_path, capsys, damage):
    out = tmp_path / "run"
    out.mkdir()
    path = out / "checkpoint"
    if damage == "older msgpack format":
        content = {"kind": ckpt.CHECKPOINT_KIND, "format_version": ckpt.FORMAT_VERSION, "agent": "lowlevel"}
        (out / "checkpoint.msgpack").write_bytes(serialization.msgpack_serialize(content))
        expected = f"{out / 'checkpoint.msgpack'} is a resume checkpoint of the older msgpack format"
    else:
        ckpt.save_checkpoint(path, 1, "lowlevel", TINY.to_dict(), checkpoint_tree(trained[0][1]), {"seed": 0})
        if damage == "flipped bytes":
            # Every data file of the arrays, so that the damage lands in a chunk the restore reads.
            data_files = [p for p in path.rglob("*") if p.is_file() and p.parent.name == "d"]
            assert data_files
            for data_file in data_files:
                data = bytearray(data_file.read_bytes())
                middle = len(data) // 2
                data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
                data_file.write_bytes(bytes(data))
            expected = "damaged"
        else:
            for step in path.iterdir():
                if step.is_dir():
                    step.rename(path / f"{step.name}.orbax-checkpoint-tmp-0")  # as a write killed midway leaves it
            expected = "holds no complete checkpoint"
    before = snapshot(out)
    if damage == "flipped bytes":
        # A fresh process reads the damaged files from disk: within this one, the checkpoint
        # library's cache may still hold what was just written.
        finished = subprocess.run([sys.executable, TRAIN_SCRIPT, "--out", str(out), "--resume", "--no-progress"],
                                  capture_output=True, text=True, timeout=600)
        assert finished.returncode == 2, finished.stderr[-3000:]
        errors = [line for line in finished.stderr.splitlines() if line.startswith("train.py: error: ")]
        assert len(errors) == 1, finished.stderr[-3000:]
        line = errors[0]
    else:
        assert cli.main(["--out", str(out), "--resume", "--no-progress"]) == 2
        line = error_line(capsys)
    assert "cannot resume: " in line and expected in line
    assert snapshot(out) == before


def test_cli_reports_running_out_of_memory_at_the_start_and_leaves_nothing(cli, tmp_path, capsys, monkeypatch):
    def exhausted(key):
        raise jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: Out of memory while trying to allocate 9000000000 bytes.")

    monkeypatch.setattr(driver, "make_train", lambda config: make_train(config)._replace(init=exhausted))
    out = tmp_path / "deeper" / "run"
    assert cli.main([*TINY_FLAGS, "--out", str(out)]) == 2
    assert "out of memory: RESOURCE_EXHAUSTED: Out of memory while trying to allocate" in error_line(capsys)
    assert os.listdir(tmp_path) == []


def test_cli_refuses_a_state_that_cannot_fit_in_memory(cli, trainer, trained, tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    compiled_chunk = trainer.run_chunk.lower(trained[0][-1]).compile()
    assert driver.check_chunk_fits_memory(TINY, compiled_chunk) is None  # the tiny chunk fits this host
    monkeypatch.setattr(driver, "available_memory", lambda devices: (100_000, "the host"))
    assert cli.main([*TINY_FLAGS, "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "--num-envs 4 with --buffer-size 64 needs at least" in line and "the host has 0.00 GB available" in line
    assert not out.exists()
    # The compiled chunk's own estimate, checked before it first runs.
    with pytest.raises(driver.UsageError, match="a training chunk of --num-envs 4 needs .* beyond its input state"):
        driver.check_chunk_fits_memory(TINY, compiled_chunk)


def test_a_strike_total_rounded_up_more_than_twofold_is_noted():
    assert driver.strike_budget_note(TINY) is None  # 24 strikes: two whole chunks of 12
    note = driver.strike_budget_note(dataclasses.replace(TINY, total_strikes=5))
    assert note == (
        "note: --total-strikes 5 rounds up to 1 chunk(s) of 12 strikes (4 environments x 1 x 3 iterations): 12 strikes"
    )


def test_warp_under_implicitfast_is_pointed_to_euler():
    assert driver.integrator_note(TINY) is None  # MJX-JAX
    assert driver.integrator_note(flags.replaced(TINY, {"env.impl": "warp", "env.integrator": "euler"})) is None
    note = driver.integrator_note(flags.replaced(TINY, {"env.impl": "warp", "env.integrator": "implicitfast"}))
    assert note is not None and "--integrator euler" in note and "blow up" in note


def test_a_cpu_run_of_hours_is_announced_with_its_estimate():
    from mjx_strike.agent.config import PAPER_BUDGET_STRIKES, default_config

    assert jax.devices()[0].platform == "cpu"
    paper_budget = dataclasses.replace(default_config("global"), total_strikes=PAPER_BUDGET_STRIKES["global"])
    note = driver.cpu_time_note(paper_budget)
    # 90 iterations of 2,304 environments and 16 gradient steps at the 2-core CPU's rates.
    assert note is not None and "about 8 h 32 min on 2 cores" in note
    quick_start = dataclasses.replace(default_config("lowlevel"), num_envs=32, total_strikes=5350, gradient_steps=16)
    assert driver.cpu_time_note(quick_start) is None
    assert driver.cpu_seconds_estimate(quick_start) == pytest.approx(244.2, abs=0.1)
    # A resumed run counts only the chunks left: 3 of the 6.
    assert driver.cpu_seconds_estimate(paper_budget, 3 * paper_budget.strikes_per_chunk) == pytest.approx(
        driver.cpu_seconds_estimate(paper_budget) / 2
    )


def test_cli_stops_a_diverging_run_and_keeps_the_last_finite_checkpoint(cli, trainer, trained, tmp_path, capsys):
    """Parameters huge but finite load; the next chunk's updates overflow them into NaN."""
    out = tmp_path / "run"
    out.mkdir()
    state = trained[0][1]
    huge = state.replace(learner=state.learner.replace(params=jax.tree.map(lambda p: p * 1e30, state.learner.params)))
    path = out / "checkpoint"
    ckpt.save_checkpoint(path, 1, "lowlevel", TINY.to_dict(), checkpoint_tree(huge), {"seed": 0})
    training_log.write_records(out / "metrics.jsonl", [{"chunk": 1, "strikes": 12}])
    before = snapshot(out)
    assert cli.main(["--out", str(out), "--resume", "--no-progress"]) == 2
    line = error_line(capsys)
    assert "training diverged in chunk 2: the loss or the network went non-finite" in line
    assert f"{path} holds the last finite state (12 strikes)" in line
    # No policy of NaN parameters, no record of the diverged chunk, nothing new at all.
    assert sorted(os.listdir(out)) == ["checkpoint", "metrics.jsonl"]
    assert snapshot(out) == before


def read_tensorboard_scalars(directory):
    """{tag: [(step, value)]} from the TensorBoard event files in ``directory`` (TFRecord framing:
    length, its CRC, the event, its CRC)."""
    import struct as binary

    from tensorboardX.proto import event_pb2

    scalars = {}
    for path in sorted(directory.glob("events.out.tfevents.*")):
        data = path.read_bytes()
        offset = 0
        while offset < len(data):
            (length,) = binary.unpack("<Q", data[offset : offset + 8])
            event = event_pb2.Event.FromString(data[offset + 12 : offset + 12 + length])
            offset += 12 + length + 4
            for value in event.summary.value:
                scalars.setdefault(value.tag, []).append((event.step, value.simple_value))
    return scalars


def test_tensorboard_gets_every_chunks_metrics_against_strikes(tmp_path):
    pytest.importorskip("tensorboardX", reason='tensorboardX is not installed (pip install -e ".[tensorboard]")')
    import types

    writer = train_cli.tensorboard_writer(str(tmp_path / "tb"))
    report, close = train_cli.progress_reporter(types.SimpleNamespace(config=TINY), True, writer)
    for chunk, (success, loss) in enumerate([(0.25, None), (0.5, 0.125)], start=1):
        record = {"chunk": chunk, "strikes": 12 * chunk, "wall_s": 1.5 * chunk, "eval_success": success,
                  "eval_collision_free_success": success / 2, "eval_obstacle_displacement": 0.01,
                  "loss": loss, "epsilon": 1.0 / chunk, "strikes_per_s": 8.0}
        report(12 * chunk, record)
    close()
    scalars = read_tensorboard_scalars(tmp_path / "tb")
    assert scalars["eval/success"] == [(12, 0.25), (24, 0.5)]
    assert scalars["eval/collision_free_success"] == [(12, 0.125), (24, 0.25)]
    assert scalars["train/loss"] == [(24, 0.125)]  # no loss before learning starts
    assert scalars["train/epsilon"] == [(12, 1.0), (24, 0.5)]
    assert [step for step, _ in scalars["speed/strikes_per_s"]] == [12, 24]


def test_tensorboard_without_tensorboardx_exits_2_with_the_install_command(cli, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    out = tmp_path / "run"
    assert cli.main([*TINY_FLAGS, "--out", str(out), "--tensorboard", str(tmp_path / "tb")]) == 2
    assert 'pip install -e ".[tensorboard]"' in capsys.readouterr().err
    assert not out.exists()
