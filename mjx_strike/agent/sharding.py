"""Data-parallel plumbing of the trainer: the one-axis device mesh, how state lies on it, and the
collectives a chunk uses inside ``shard_map``.

Every helper takes the mesh axis name, or None on one device, where it does nothing: the same
chunk code runs on one device and, inside :func:`data_parallel`, on each of N devices.
"""

from __future__ import annotations

import jax
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

# The mesh axis that environments, replay shards and batches are split over.
DEVICE_AXIS = "devices"


def make_mesh(devices: int) -> Mesh:
    """A one-axis mesh of the first ``devices`` devices; ValueError when there are fewer."""
    available = jax.device_count()
    if devices > available:
        raise ValueError(f"devices {devices} exceeds the {available} devices available")
    return Mesh(jax.devices()[:devices], (DEVICE_AXIS,))


def split(tree, axes=None):
    """Specs splitting every leaf of ``tree`` along its leading axis over the devices; with
    ``axes`` (``tree``'s structure, a batch axis per leaf), leaves whose axis is None are
    replicated."""
    if axes is None:
        return jax.tree.map(lambda _: P(DEVICE_AXIS), tree)
    treedef = jax.tree.structure(tree)
    axes = jax.tree.leaves(axes, is_leaf=lambda x: x is None)
    return jax.tree.unflatten(treedef, [P() if axis is None else P(DEVICE_AXIS) for axis in axes])


def replicated(tree):
    """Specs replicating every leaf of ``tree`` on every device."""
    return jax.tree.map(lambda _: P(), tree)


def named_shardings(mesh: Mesh, specs):
    """The shardings of ``specs`` (a pytree of PartitionSpecs) on ``mesh``."""
    return jax.tree.map(lambda spec: NamedSharding(mesh, spec), specs, is_leaf=lambda x: isinstance(x, P))


def data_parallel(fn, mesh: Mesh, in_specs, out_specs):
    """``fn`` run on every device of ``mesh`` on its share of the inputs (``shard_map``). Without
    the replication check, gradients stay per device for ``dqn.dqn_update`` to average; the
    replicated outputs (parameters, key, counters, metrics) are equal on every device."""
    return jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)


def device_key(key, axis_name):
    """A key of this device's own (``key`` itself on one device)."""
    if axis_name is None:
        return key
    return jax.random.fold_in(key, jax.lax.axis_index(axis_name))


def total(tree, axis_name):
    """Sums over this device's environments added up over all devices."""
    return tree if axis_name is None else jax.lax.psum(tree, axis_name)


def gathered(tree, axis_name):
    """Per-environment arrays of this device's environments, joined over all devices."""
    return tree if axis_name is None else jax.lax.all_gather(tree, axis_name, tiled=True)
