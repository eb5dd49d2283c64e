import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization

from mjx_strike import checkpoint as ckpt
from mjx_strike.networks import init_network


def example_tree():
    return {
        "learner": {"w": jnp.arange(6, dtype=jnp.float32).reshape(2, 3), "step": jnp.asarray(7, jnp.int32)},
        "flags": jnp.array([True, False, True]),
        "key": jax.random.PRNGKey(3),
        "nested": [jnp.ones((0, 3)), jnp.full((4,), -1.5, jnp.float32)],
    }


def test_checkpoint_round_trip(tmp_path):
    path = tmp_path / "checkpoint.msgpack"
    tree = example_tree()
    ckpt.save_checkpoint(path, "lowlevel", {"num_envs": 4, "sizes": [1, 2]}, tree, {"wall_s": 1.5})
    loaded = ckpt.load_checkpoint(path)
    assert loaded.agent == "lowlevel" and loaded.config == {"num_envs": 4, "sizes": [1, 2]}
    assert loaded.metadata == {"wall_s": 1.5}
    restored = ckpt.unflatten_like(loaded.arrays, tree, path)
    for have, want in zip(jax.tree.leaves(restored), jax.tree.leaves(tree)):
        assert have.dtype == want.dtype and have.shape == want.shape
        np.testing.assert_array_equal(have, want)
    assert os.listdir(tmp_path) == ["checkpoint.msgpack"]  # no temporary file left behind


def test_checkpoint_of_another_shape_names_the_leaf(tmp_path):
    path = tmp_path / "checkpoint.msgpack"
    ckpt.save_checkpoint(path, "lowlevel", {}, example_tree())
    other = example_tree()
    other["learner"]["w"] = jnp.zeros((2, 4))
    del other["flags"]
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.unflatten_like(ckpt.load_checkpoint(path).arrays, other, path)
    message = str(error.value)
    assert str(path) in message
    assert "['learner']['w'] has shape (2, 3), expected (2, 4)" in message
    assert "['flags'] is not expected" in message


@pytest.mark.parametrize("content", [None, b"not msgpack at all \x00\xff", "wrong_version", "policy"])
def test_unreadable_checkpoints_are_refused_by_name(tmp_path, content):
    path = tmp_path / "checkpoint.msgpack"
    if content == "wrong_version":
        path.write_bytes(serialization.msgpack_serialize({"kind": ckpt.CHECKPOINT_KIND, "format_version": 999}))
        expected = "format version 999"
    elif content == "policy":
        ckpt.save_policy(path, "lowlevel", init_network("lowlevel", jax.random.PRNGKey(0)), {})
        expected = "not a mjx_strike.checkpoint file"
    elif content is None:
        expected = "no such file"
    else:
        path.write_bytes(content)
        expected = "not a"
    with pytest.raises(ckpt.CheckpointError) as error:
        ckpt.load_checkpoint(path)
    assert str(path) in str(error.value) and expected in str(error.value)


def test_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "checkpoint.msgpack"
    ckpt.save_checkpoint(path, "lowlevel", {}, example_tree())
    before = path.read_bytes()
    with pytest.raises(Exception):
        ckpt.save_checkpoint(path, "lowlevel", {"unserialisable": object()}, example_tree())
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["checkpoint.msgpack"]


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
