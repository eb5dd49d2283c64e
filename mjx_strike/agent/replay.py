"""A device-resident ring buffer of transitions, usable inside jax.jit and lax.scan.

Items are any pytree of arrays (for DQN, the batch dict of ``mjx_strike.agent.dqn``).
The buffer stores them with a leading capacity axis; once full, each insert
overwrites the oldest items.
"""

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class ReplayBuffer:
    data: Any  # pytree of arrays [capacity, ...]
    insert_index: jax.Array  # int32: where the next item goes
    size: jax.Array  # int32: number of filled slots, <= capacity

    @property
    def capacity(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[0]


def replay_init(example_item, capacity: int) -> ReplayBuffer:
    """An empty buffer for items shaped like ``example_item`` (one item, no batch
    axis; arrays or anything with .shape and .dtype such as jax.ShapeDtypeStruct)."""
    if capacity < 1:
        raise ValueError(f"replay capacity must be >= 1, got {capacity}")

    def allocate(leaf):
        if not (hasattr(leaf, "shape") and hasattr(leaf, "dtype")):
            leaf = jnp.asarray(leaf)
        return jnp.zeros((capacity, *leaf.shape), leaf.dtype)

    return ReplayBuffer(
        data=jax.tree_util.tree_map(allocate, example_item),
        insert_index=jnp.zeros((), jnp.int32),
        size=jnp.zeros((), jnp.int32),
    )


def replay_add_batch(buffer: ReplayBuffer, items) -> ReplayBuffer:
    """Insert ``items`` (same pytree as the buffer's items, leading batch axis B),
    wrapping around the end; requires B <= capacity (checked at trace time)."""
    capacity = buffer.capacity
    leaves = jax.tree_util.tree_leaves(items)
    batch_size = leaves[0].shape[0]
    if any(leaf.shape[0] != batch_size for leaf in leaves):
        raise ValueError(f"replay items disagree on the batch size: {[leaf.shape for leaf in leaves]}")
    if batch_size > capacity:
        raise ValueError(
            f"replay capacity {capacity} is smaller than the insert batch size {batch_size}: "
            "a batch would overwrite itself"
        )

    def check_item_shape(stored, item):
        if stored.shape[1:] != item.shape[1:]:
            raise ValueError(f"replay item shape {item.shape[1:]} does not match the stored {stored.shape[1:]}")

    jax.tree_util.tree_map(check_item_shape, buffer.data, items)

    slots = (buffer.insert_index + jnp.arange(batch_size, dtype=jnp.int32)) % capacity
    data = jax.tree_util.tree_map(
        lambda stored, item: stored.at[slots].set(item.astype(stored.dtype), unique_indices=True),
        buffer.data,
        items,
    )
    return ReplayBuffer(
        data=data,
        insert_index=(buffer.insert_index + batch_size) % capacity,
        size=jnp.minimum(buffer.size + batch_size, capacity).astype(jnp.int32),
    )


def replay_sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int):
    """``batch_size`` items drawn uniformly, with replacement, from the filled slots.

    An empty buffer yields its zero-initialised first slot: fill it first.
    """
    indices = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree_util.tree_map(lambda stored: stored[indices], buffer.data)
