import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike.agent.replay import replay_add_batch, replay_init, replay_sample

CAPACITY = 7
INSERT_BATCH = 3


def make_items(start, count):
    """Items numbered start .. start+count-1, a nested pytree as a transition would be."""
    ids = start + jnp.arange(count, dtype=jnp.int32)
    return {"id": ids, "obs": {"vector": jnp.stack([ids.astype(jnp.float32)] * 6, axis=-1)}}


@pytest.fixture(scope="module")
def jitted():
    return jax.jit(replay_add_batch), jax.jit(replay_sample, static_argnums=2)


@pytest.fixture(scope="module")
def example_item():
    return jax.tree_util.tree_map(lambda x: x[0], make_items(0, 1))


def test_init(example_item):
    buffer = replay_init(example_item, CAPACITY)
    assert buffer.capacity == CAPACITY
    assert buffer.data["obs"]["vector"].shape == (CAPACITY, 6)
    assert buffer.data["id"].dtype == jnp.int32
    assert int(buffer.size) == 0 and int(buffer.insert_index) == 0
    from_shapes = replay_init(jax.eval_shape(lambda: example_item), CAPACITY)
    assert jax.tree_util.tree_map(jnp.shape, from_shapes.data) == jax.tree_util.tree_map(jnp.shape, buffer.data)


def test_wrap_around(jitted, example_item):
    add, _ = jitted
    buffer = replay_init(example_item, CAPACITY)
    # Items 0-2 go to slots 0-2, 3-5 to slots 3-5; 6-8 fill slot 6 and wrap to 0-1.
    buffer = add(buffer, make_items(0, INSERT_BATCH))
    assert (int(buffer.size), int(buffer.insert_index)) == (3, 3)
    buffer = add(buffer, make_items(3, INSERT_BATCH))
    assert (int(buffer.size), int(buffer.insert_index)) == (6, 6)
    buffer = add(buffer, make_items(6, INSERT_BATCH))
    assert (int(buffer.size), int(buffer.insert_index)) == (7, 2)
    np.testing.assert_array_equal(buffer.data["id"], [7, 8, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(buffer.data["obs"]["vector"][:, 5], [7, 8, 2, 3, 4, 5, 6])


def test_add_inside_scan(example_item):
    def body(buffer, start):
        return replay_add_batch(buffer, make_items(start, INSERT_BATCH)), None

    starts = jnp.arange(4, dtype=jnp.int32) * INSERT_BATCH
    buffer, _ = jax.lax.scan(body, replay_init(example_item, CAPACITY), starts)
    # Items 0-11; the last 7 written are 5-11, and the next write goes to slot 12 % 7 = 5.
    assert (int(buffer.size), int(buffer.insert_index)) == (7, 5)
    np.testing.assert_array_equal(buffer.data["id"], [7, 8, 9, 10, 11, 5, 6])


def test_sample_only_filled(jitted, example_item):
    add, sample = jitted
    buffer = replay_init(example_item, CAPACITY)
    buffer = add(buffer, make_items(100, INSERT_BATCH))
    batch = sample(buffer, jax.random.key(0), 500)
    assert batch["id"].shape == (500,) and batch["obs"]["vector"].shape == (500, 6)
    ids = np.asarray(batch["id"])
    # Only items 100-102 are stored; empty slots hold id 0. With replacement, all three show up.
    assert set(ids.tolist()) == {100, 101, 102}
    np.testing.assert_array_equal(np.asarray(batch["obs"]["vector"])[:, 0], ids)


def test_sample_is_uniform_over_full_buffer(jitted, example_item):
    add, sample = jitted
    buffer = replay_init(example_item, CAPACITY)
    for start in range(0, 9, INSERT_BATCH):
        buffer = add(buffer, make_items(start, INSERT_BATCH))
    ids = np.asarray(sample(buffer, jax.random.key(1), 500)["id"])
    counts = np.array([np.sum(ids == i) for i in [2, 3, 4, 5, 6, 7, 8]])
    assert counts.sum() == 500
    assert counts.min() > 40 and counts.max() < 105  # expected 71 each


def test_capacity_smaller_than_batch_is_refused(example_item):
    buffer = replay_init(example_item, 2)
    with pytest.raises(ValueError, match="capacity 2 is smaller than the insert batch size 3"):
        jax.jit(replay_add_batch)(buffer, make_items(0, 3))


def test_mismatched_item_shape_is_refused(example_item):
    buffer = replay_init(example_item, CAPACITY)
    items = make_items(0, 2)
    items["obs"]["vector"] = items["obs"]["vector"][:, :4]
    with pytest.raises(ValueError, match="does not match"):
        replay_add_batch(buffer, items)
