"""Data-parallel training over several devices, on four forced CPU host devices.

The device count is fixed when JAX starts, so the sharded checks run in a subprocess started with
``--xla_force_host_platform_device_count=4``; this process keeps its single CPU device for the
command-line checks. The subprocess compiles one sharded chunk and runs it on several states, one
with known evaluation outcomes.
"""

import os
import subprocess
import sys
import textwrap

SHARDED_CHECKS = textwrap.dedent(
    """
    import dataclasses, sys
    import jax, jax.numpy as jnp, numpy as np
    from mjx_strike.train import MATMUL_PRECISION
    # train.py's precision: the chunk compiled here is then the one train.py runs on four devices
    # (test_processes.py's one-process run), read back from the tests' cache by whichever is second.
    jax.config.update("jax_default_matmul_precision", MATMUL_PRECISION)
    from jax.sharding import Mesh, PartitionSpec as P
    from mjx_strike.agent import checkpoint as ckpt
    from mjx_strike.agent import dqn
    from mjx_strike.agent import networks
    from mjx_strike.agent.config import TrainConfig
    from mjx_strike.agent.driver import restore_state
    from mjx_strike.agent.train import checkpoint_tree, make_train

    assert jax.device_count() == 4
    from mjx_strike.envs.config import EnvConfig

    config = TrainConfig(
        num_envs=4, total_strikes=24, strikes_per_iteration=1, gradient_steps=2,
        iterations_per_chunk=3, buffer_size=64, learning_starts=8, eval_episodes=4,
        env=EnvConfig(max_strikes=3, render_heightmap=False),
        devices=4, dqn=dqn.DQNConfig(batch_size=8, epsilon_decay_steps=16),
    )

    def assert_close(a, b):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-5)

    # One update on a global batch of 8 split 2 per device equals the update on the whole batch,
    # an invalid item included (the shards then hold different numbers of valid items).
    rng = np.random.default_rng(0)
    batch = {
        "obs": rng.uniform(-0.2, 0.2, (8, 6)).astype(np.float32),
        "action": rng.integers(0, 16, 8).astype(np.int32),
        "reward": rng.normal(size=8).astype(np.float32),
        "next_obs": rng.uniform(-0.2, 0.2, (8, 6)).astype(np.float32),
        "terminal": np.arange(8) % 3 == 0,
        "valid": np.arange(8) != 5,
    }
    network = networks.make_network("lowlevel")
    learner = dqn.create_train_state(networks.init_network("lowlevel", jax.random.PRNGKey(0)), config.dqn)
    one_device = jax.jit(lambda b: dqn.dqn_update(learner, b, network, config.dqn))(batch)
    mesh = Mesh(jax.devices(), ("devices",))
    sharded_update = jax.shard_map(
        lambda b: dqn.dqn_update(learner, b, network, config.dqn, axis_name="devices"),
        mesh=mesh, in_specs=(P("devices"),), out_specs=P(), check_vma=False,
    )
    sharded = jax.jit(sharded_update)(batch)
    assert_close(sharded, one_device)

    # The sharded trainer starts where the one-device trainer starts, for the same seed.
    trainer = make_train(config)
    state = trainer.init(jax.random.PRNGKey(0))
    reference = make_train(dataclasses.replace(config, devices=1)).init(jax.random.PRNGKey(0))
    assert_close(state.learner.params, reference.learner.params)
    np.testing.assert_array_equal(np.asarray(state.env_state.obs), np.asarray(reference.env_state.obs))

    # Two chunks: counts add up over the devices, parameters stay replicated and identical.
    states, metrics = [state], []
    for _ in range(2):
        state, chunk_metrics = trainer.run_chunk(state)
        states.append(state)
        metrics.append(jax.device_get(chunk_metrics))
    assert [int(m["strikes"]) for m in metrics] == [12, 24]
    assert [int(m["learning_iterations"]) for m in metrics] == [2, 3]
    assert [int(m["episodes"]) for m in metrics] == [4, 4]  # every environment ends after 3 strikes
    assert all(m["eval_finished"] == 1.0 and np.isfinite(m["loss"]) and m["loss"] > 0 for m in metrics)
    assert int(state.learner.step) == 5 * config.gradient_steps
    assert int(state.buffer.size) == 6  # per shard: 6 of each device's 16 slots
    data = np.asarray(state.buffer.data["obs"]).reshape(4, 16, 6)
    assert (data[:, :6] != 0).any(axis=-1).all() and (data[:, 6:] == 0).all()
    for leaf in jax.tree.leaves(state.learner):
        shards = [np.asarray(shard.data) for shard in leaf.addressable_shards]
        assert len(shards) == 4 and all(np.array_equal(shards[0], s) for s in shards[1:])

    # A checkpoint restores onto the mesh and continues exactly.
    path = sys.argv[1]
    ckpt.save_checkpoint(path, 1, "lowlevel", config.to_dict(), checkpoint_tree(states[1]), {"seed": 0})
    restored = restore_state(states[0], ckpt.read_checkpoint(path))
    assert all(leaf.sharding == template.sharding for leaf, template in
               zip(jax.tree.leaves(restored), jax.tree.leaves(states[0])))
    continued, _ = trainer.run_chunk(restored)
    np.testing.assert_array_equal(np.asarray(continued.learner.params["q_values"]["kernel"]),
                                  np.asarray(states[2].learner.params["q_values"]["kernel"]))
    # Evaluation results are gathered over the devices: one evaluation episode a device, the
    # target of device 0's at the centre and the others' at the table's edge (test_train's
    # scripted start), so device 0 alone would report no episode leaving the table.
    sys.path.insert(0, sys.argv[2])
    from test_train import scripted_evaluation_start
    scripted = jax.device_put(scripted_evaluation_start(states[0], config.env, (1, 2, 3)),
                              trainer.state_shardings)
    _, m = jax.device_get(trainer.run_chunk(scripted))
    assert m["eval_finished"] == 1.0 and m["eval_out_of_bounds"] == 0.75, m
    assert abs(m["eval_strikes"] - 1.5) < 1e-6, m
    print("sharded checks passed")
    """
)


def test_sharded_update_matches_one_device_and_sharded_chunks_run(tmp_path):
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu"}
    result = subprocess.run(
        [sys.executable, "-c", SHARDED_CHECKS, str(tmp_path / "checkpoint"), os.path.dirname(__file__)],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,  # compiling for four devices takes minutes on two shared cores
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "sharded checks passed" in result.stdout


def test_cli_refuses_impossible_device_counts_and_writes_nothing(tmp_path, capsys):
    from mjx_strike import train as cli

    out = tmp_path / "run"
    assert cli.main(["--devices", "0", "--out", str(out)]) == 2
    assert "devices must be a positive integer, got 0" in capsys.readouterr().err
    assert cli.main(["--devices", "2", "--out", str(out)]) == 2
    assert "--devices 2: only 1 device is available" in capsys.readouterr().err
    assert cli.main(["--devices", "2", "--num-envs", "3", "--out", str(out)]) == 2
    assert "num_envs 3 is not divisible by devices 2" in capsys.readouterr().err
    assert not out.exists()
