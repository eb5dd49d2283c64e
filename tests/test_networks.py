import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike.agent.networks import (
    GlobalQNetwork,
    LowLevelQNetwork,
    apply_q,
    encode_pose_goal,
    example_observation,
    init_network,
    make_network,
)


@pytest.fixture(scope="module")
def lowlevel():
    network = make_network("lowlevel")
    variables = jax.jit(lambda key: init_network("lowlevel", key))(jax.random.key(0))
    return network, variables, jax.jit(lambda v, o: apply_q(network, v, o))


@pytest.fixture(scope="module")
def global_net():
    network = make_network("global")
    variables = jax.jit(lambda key: init_network("global", key))(jax.random.key(1))
    keys = jax.random.split(jax.random.key(2), 2)
    obs = {
        "heightmap": jax.random.uniform(keys[0], (2, 224, 224, 1), maxval=0.08),
        "vector": jax.random.uniform(keys[1], (2, 6), minval=-0.25, maxval=0.25),
    }
    apply_train = jax.jit(lambda v, o, mask=None: apply_q(network, v, o, train=True, mask=mask))
    apply_eval = jax.jit(lambda v, o: apply_q(network, v, o, train=False))
    return network, variables, obs, apply_train, apply_eval


def test_make_network_types_and_unknown_agent():
    assert isinstance(make_network("lowlevel"), LowLevelQNetwork)
    assert isinstance(make_network("global"), GlobalQNetwork)
    with pytest.raises(ValueError, match="unknown agent"):
        make_network("planner")


def test_lowlevel_shapes(lowlevel):
    _, variables, apply = lowlevel
    assert "batch_stats" not in variables
    shapes = jax.tree_util.tree_map(jnp.shape, variables["params"])
    # 6-d input seen as 8 features after the (cos, sin) yaw encoding.
    assert shapes["hidden_0"]["kernel"] == (8, 128)
    assert shapes["hidden_1"]["kernel"] == (128, 128)
    assert shapes["q_values"]["kernel"] == (128, 16)
    q, new_stats = apply(variables, jnp.zeros((5, 6)))
    assert q.shape == (5, 16) and new_stats is None


def test_yaw_encoding_is_periodic(lowlevel):
    _, variables, apply = lowlevel
    obs = jnp.array([[0.1, -0.05, 0.3, 0.0, 0.1, -2.0]])
    wrapped = obs.at[0, 2].add(2 * np.pi).at[0, 5].add(-2 * np.pi)
    np.testing.assert_allclose(encode_pose_goal(obs), encode_pose_goal(wrapped), atol=1e-6)
    q, _ = apply(variables, obs)
    q_wrapped, _ = apply(variables, wrapped)
    np.testing.assert_allclose(q, q_wrapped, atol=1e-5)


def test_global_shapes(global_net):
    network, variables, obs, _, _ = global_net
    q, state = jax.jit(lambda v, o: network.apply(v, o, capture_intermediates=True))(variables, obs)
    assert q.shape == (2, 16)
    assert state["intermediates"]["cnn1"]["__call__"][0].shape == (2, 13, 13, 64)
    shapes = jax.tree_util.tree_map(jnp.shape, variables["params"])
    assert shapes["mlp1_1"]["kernel"][1] == 16
    # MLP2's first layer reads the concat: 13*13*64 + 16 = 10832 features.
    assert shapes["mlp2_0"]["kernel"][0] == 13 * 13 * 64 + 16 == 10832
    assert shapes["mlp2_q_values"]["kernel"][1] == 16
    assert len([name for name in shapes if name.startswith("mlp1")]) == 2
    assert len([name for name in shapes if name.startswith("mlp2")]) == 3
    assert len(shapes["cnn1"]) == 6  # 3 conv + 3 BatchNorm
    assert set(variables["batch_stats"]["cnn1"]) == {"batch_norm_0", "batch_norm_1", "batch_norm_2"}
    zero_obs = example_observation("global", 3)
    assert zero_obs["heightmap"].shape == (3, 224, 224, 1) and zero_obs["vector"].shape == (3, 6)


def test_global_batch_norm_modes(global_net):
    _, variables, obs, apply_train, apply_eval = global_net
    q_train, new_stats = apply_train(variables, obs)
    q_eval, _ = apply_eval(variables, obs)
    # Acting uses the running averages: an item's Q-values do not depend on the rest of the batch.
    q_alone, _ = apply_eval(variables, jax.tree_util.tree_map(lambda x: x[:1], obs))
    np.testing.assert_allclose(np.asarray(q_alone[0]), np.asarray(q_eval[0]), rtol=1e-5, atol=1e-6)

    old_leaves = jax.tree_util.tree_leaves(variables["batch_stats"])
    new_leaves = jax.tree_util.tree_leaves(new_stats)
    assert all(not np.allclose(old, new) for old, new in zip(old_leaves, new_leaves))
    # Fresh running averages (mean 0, var 1) differ from the batch statistics.
    assert not np.allclose(q_train, q_eval)

    updated = {"params": variables["params"], "batch_stats": new_stats}
    q_train_updated, _ = apply_train(updated, obs)
    q_eval_updated, _ = apply_eval(updated, obs)
    # Training mode ignores the running averages; evaluation mode reads them.
    np.testing.assert_allclose(q_train_updated, q_train, rtol=1e-5, atol=1e-5)
    assert not np.allclose(q_eval_updated, q_eval)
    assert not np.allclose(q_eval_updated, q_train)


def test_global_batch_norm_mask(global_net):
    """Items masked out (invalid transitions) leave no trace in the batch statistics."""
    _, variables, obs, apply_train, _ = global_net
    garbage = {"heightmap": obs["heightmap"].at[1].multiply(50.0), "vector": obs["vector"]}
    q_masked, stats_masked = apply_train(variables, garbage, jnp.array([True, False]))
    first_only = jax.tree_util.tree_map(lambda x: x[:1], obs)
    q_first, stats_first = apply_train(variables, first_only, jnp.array([True]))
    np.testing.assert_allclose(q_masked[:1], q_first, rtol=1e-4, atol=1e-5)
    jax.tree_util.tree_map(
        lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6), stats_masked, stats_first
    )
