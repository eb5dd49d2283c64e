import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest
from flax import serialization

from mjx_strike.agent import checkpoint as ckpt
from mjx_strike.agent.networks import init_network


def example_tree():
    return {
        "learner": {"w": jnp.arange(6, dtype=jnp.float32).reshape(2, 3), "step": jnp.asarray(7, jnp.int32)},
        "flags": jnp.array([True, False, True]),
        "key": jax.random.PRNGKey(3),
        "nested": [jnp.ones((0, 3)), jnp.full((4,), -1.5, jnp.float32)],
    }


def test_checkpoint_round_trip(tmp_path):
    path = tmp_path / "checkpoint"
    tree = example_tree()
    ckpt.save_checkpoint(path, 3, "lowlevel", {"num_envs": 4, "sizes": [1, 2]}, tree, {"wall_s": 1.5})
    loaded = ckpt.read_checkpoint(path)
    assert loaded.agent == "lowlevel" and loaded.config == {"num_envs": 4, "sizes": [1, 2]}
    assert loaded.metadata == {"wall_s": 1.5} and loaded.step == 3
    restored = ckpt.restore_checkpoint(loaded, tree)
    for have, want in zip(jax.tree.leaves(restored), jax.tree.leaves(tree)):
        assert have.dtype == want.dtype and have.shape == want.shape
        np.testing.assert_array_equal(have, want)
    # A later step replaces the earlier one once it is complete.
    ckpt.save_checkpoint(path, 4, "lowlevel", {}, tree)
    assert ckpt.read_checkpoint(path).step == 4 and sorted(os.listdir(path)) == ["4"]


def test_restored_arrays_are_placed_as_the_template_is_so_nothing_compiles_again(tmp_path):
    path = tmp_path / "checkpoint"
    tree = example_tree()
    committed = jax.device_put(jnp.arange(3.0), jax.devices()[0])
    tree["committed"] = committed
    ckpt.save_checkpoint(path, 1, "lowlevel", {}, tree)
    restored = ckpt.restore_checkpoint(ckpt.read_checkpoint(path), tree)
    assert [leaf.committed for leaf in jax.tree.leaves(restored)] == [leaf.committed for leaf in jax.tree.leaves(tree)]
    assert restored["committed"].committed and not restored["learner"]["w"].committed
    double = jax.jit(lambda t: jax.tree.map(lambda x: x * 2, t))
    double(tree)
    double(restored)
    assert double._cache_size() == 1


def test_checkpoint_of_another_shape_names_the_leaf(tmp_path):
    path = tmp_path / "checkpoint"
    ckpt.save_checkpoint(path, 1, "lowlevel", {}, example_tree())
    other = example_tree()
    other["learner"]["w"] = jnp.zeros((2, 4))
    del other["flags"]
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.restore_checkpoint(ckpt.read_checkpoint(path), other)
    message = str(error.value)
    assert str(path) in message
    assert "['learner']['w'] has shape (2, 3), expected (2, 4)" in message
    assert "['flags'] is not expected" in message


@pytest.mark.parametrize("content", [None, "older msgpack", "a file", "unfinished"])
def test_unreadable_checkpoints_are_refused_by_name(tmp_path, content):
    path = tmp_path / "checkpoint"
    if content == "older msgpack":
        legacy = tmp_path / "checkpoint.msgpack"
        legacy.write_bytes(serialization.msgpack_serialize({"kind": ckpt.CHECKPOINT_KIND, "format_version": 1}))
        expected, named = "older msgpack format", legacy
    elif content == "a file":
        path.write_bytes(b"not a checkpoint")
        expected, named = "no such checkpoint directory", path
    elif content == "unfinished":
        (path / "7.orbax-checkpoint-tmp-123").mkdir(parents=True)  # a write killed midway
        expected, named = "holds no complete checkpoint", path
    else:
        expected, named = "no such checkpoint directory", path
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.read_checkpoint(path)
    assert str(named) in str(error.value) and expected in str(error.value)


def test_failed_write_keeps_the_old_checkpoint(tmp_path):
    path = tmp_path / "checkpoint"
    ckpt.save_checkpoint(path, 1, "lowlevel", {}, example_tree())
    with pytest.raises(TypeError, match="object"):
        ckpt.save_checkpoint(path, 2, "lowlevel", {"unserialisable": object()}, example_tree())
    assert ckpt.read_checkpoint(path).step == 1 and os.listdir(path) == ["1"]


def test_sharded_checkpoint_restores_onto_the_template_sharding(tmp_path):
    sharding = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    tree = {"w": jax.device_put(jnp.arange(8.0), sharding)}
    ckpt.save_checkpoint(tmp_path / "c", 1, "lowlevel", {}, tree)
    template = {"w": jax.ShapeDtypeStruct((8,), jnp.float32, sharding=sharding)}
    restored = ckpt.restore_checkpoint(ckpt.read_checkpoint(tmp_path / "c"), template)
    assert restored["w"].sharding == sharding
    np.testing.assert_array_equal(restored["w"], np.arange(8.0))


@pytest.mark.parametrize("agent", ["lowlevel", "global"])
def test_policy_round_trip(tmp_path, agent):
    path = tmp_path / "policy.msgpack"
    # Random values in the network's shapes: running the global network's init costs seconds.
    shapes = jax.eval_shape(lambda key: init_network(agent, key), jax.random.PRNGKey(0))
    leaves, treedef = jax.tree.flatten(shapes)
    rng = np.random.default_rng(1)
    variables = jax.tree.unflatten(treedef, [rng.normal(size=s.shape).astype(s.dtype) for s in leaves])
    ckpt.save_policy(path, agent, variables, {"agent": agent}, {"eval_success": 0.5})
    loaded = ckpt.load_policy_variables(path, agent)
    assert set(loaded) == set(variables) == ({"params"} if agent == "lowlevel" else {"params", "batch_stats"})
    for have, want in zip(jax.tree.leaves(loaded), jax.tree.leaves(variables)):
        np.testing.assert_array_equal(have, want)
    content = ckpt.read_policy(path)
    assert content["agent"] == agent and content["metadata"] == {"eval_success": 0.5}
    assert path.stat().st_size < (200_000 if agent == "lowlevel" else 20_000_000)
    assert path.stat().st_mode & 0o777 == 0o644  # a file to ship: readable by everyone


def test_policy_of_the_other_agent_is_refused(tmp_path):
    path = tmp_path / "policy.msgpack"
    ckpt.save_policy(path, "lowlevel", init_network("lowlevel", jax.random.PRNGKey(0)), {})
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.load_policy_variables(path, "global")
    assert str(path) in str(error.value) and "'lowlevel' policy, expected 'global'" in str(error.value)


def test_policy_of_another_shape_is_refused(tmp_path):
    path = tmp_path / "policy.msgpack"
    variables = init_network("lowlevel", jax.random.PRNGKey(0))
    variables["params"]["hidden_1"]["kernel"] = jnp.zeros((128, 64))
    ckpt.save_policy(path, "lowlevel", variables, {})
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.load_policy_variables(path, "lowlevel")
    message = str(error.value)
    assert str(path) in message
    assert "['params']['hidden_1']['kernel'] has shape (128, 64), expected (128, 128)" in message


def large_tree():
    """A tree whose file is mostly array bytes, so that damage in its middle hits an array."""
    return {"learner": {"w": jnp.linspace(-1.0, 1.0, 20_000, dtype=jnp.float32)}, "step": jnp.asarray(3, jnp.int32)}


def flip_middle_bytes(path, count=2000):
    data = bytearray(path.read_bytes())
    middle = len(data) // 2 - count // 2
    data[middle : middle + count] = bytes(b ^ 0xFF for b in data[middle : middle + count])
    path.write_bytes(bytes(data))


def test_damaged_files_fail_their_checksum(tmp_path):
    policy_path = tmp_path / "policy.msgpack"
    ckpt.save_policy(policy_path, "lowlevel", init_network("lowlevel", jax.random.PRNGKey(0)), {})
    ckpt.read_policy(policy_path)  # intact, with a checksum
    flip_middle_bytes(policy_path)
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.read_policy(policy_path)
    assert str(policy_path) in str(error.value) and "checksum mismatch" in str(error.value)


def test_damaged_checkpoint_arrays_are_refused(tmp_path):
    path = tmp_path / "checkpoint"
    tree = large_tree()
    ckpt.save_checkpoint(path, 1, "lowlevel", {"num_envs": 4}, tree, {"seed": 0})
    ckpt.restore_checkpoint(ckpt.read_checkpoint(path), tree)  # intact
    data_file = max((p for p in path.rglob("*") if p.is_file()), key=lambda p: p.stat().st_size)
    flip_middle_bytes(data_file, count=64)
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.restore_checkpoint(ckpt.read_checkpoint(path), tree)
    assert str(path) in str(error.value) and "damaged" in str(error.value)


def test_files_without_a_checksum_still_load(tmp_path):
    """Files written before the checksum existed (the shipped ones among them) carry none."""
    path = tmp_path / "policy.msgpack"
    variables = init_network("lowlevel", jax.random.PRNGKey(0))
    ckpt.save_policy(path, "lowlevel", variables, {})
    content = serialization.msgpack_restore(path.read_bytes())
    del content["checksum"]
    path.write_bytes(serialization.msgpack_serialize(content))
    loaded = ckpt.load_policy_variables(path, "lowlevel")
    np.testing.assert_array_equal(loaded["params"]["q_values"]["kernel"], variables["params"]["q_values"]["kernel"])


def test_nonfinite_networks_are_neither_written_nor_read(tmp_path):
    variables = init_network("lowlevel", jax.random.PRNGKey(0))
    variables["params"]["hidden_0"]["kernel"] = variables["params"]["hidden_0"]["kernel"].at[0, 0].set(jnp.nan)
    path = tmp_path / "policy.msgpack"
    expected = r"non-finite values \(NaN or infinity\) in \['params'\]\['hidden_0'\]\['kernel'\]"
    with pytest.raises(ValueError, match=expected):
        ckpt.save_policy(path, "lowlevel", variables, {})
    tree = large_tree()
    tree["learner"]["w"] = tree["learner"]["w"].at[5].set(jnp.inf)
    with pytest.raises(ValueError, match="non-finite"):
        ckpt.save_checkpoint(tmp_path / "checkpoint", 1, "lowlevel", {}, tree)
    assert os.listdir(tmp_path) == []

    # Files of NaN parameters written without the check (no checksum) are refused on reading.
    policy = {"kind": ckpt.POLICY_KIND, "format_version": ckpt.FORMAT_VERSION, "agent": "lowlevel",
              "config": {}, "metadata": {}, "variables": jax.device_get(variables)}  # fmt: skip
    path.write_bytes(serialization.msgpack_serialize(policy))
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.load_policy_variables(path, "lowlevel")
    assert str(path) in str(error.value) and "['params']['hidden_0']['kernel']" in str(error.value)
    # A checkpoint whose arrays went non-finite on disk (written as it was, bit by bit) is refused on restoring.
    finite = large_tree()
    ckpt.save_checkpoint(tmp_path / "checkpoint", 1, "lowlevel", {}, finite)
    checkpoint = ckpt.read_checkpoint(tmp_path / "checkpoint")
    fingerprints = jax.device_get(ckpt._fingerprints(jax.tree.leaves(tree))).tolist()
    leaves = [[*leaf[:3], fingerprint] for leaf, fingerprint in zip(checkpoint.leaves, fingerprints)]
    nonfinite = dataclasses.replace(checkpoint, leaves=leaves)
    with ocp.CheckpointManager((tmp_path / "checkpoint").absolute()) as manager:
        stored = {f"{i:05d}": leaf for i, leaf in enumerate(jax.tree.leaves(tree))}
        manager.save(2, args=ocp.args.Composite(state=ocp.args.StandardSave(stored)))
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.restore_checkpoint(dataclasses.replace(nonfinite, step=2), tree)
    assert "non-finite values (NaN or infinity) in ['learner']['w']" in str(error.value)


def test_incomplete_policy_files_are_refused_by_name(tmp_path):
    path = tmp_path / "policy.msgpack"
    path.write_bytes(serialization.msgpack_serialize({"kind": ckpt.POLICY_KIND, "format_version": 1, "agent": "x"}))
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.read_policy(path)
    assert str(path) in str(error.value) and "incomplete mjx_strike.policy file, without variables" in str(error.value)
