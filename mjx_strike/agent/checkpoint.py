"""Resume checkpoints (orbax) and policy files (msgpack).

A resume checkpoint (:func:`save_checkpoint`, :func:`read_checkpoint`, :func:`restore_checkpoint`)
holds the whole training state (network and target parameters, BatchNorm statistics, optimiser
state, replay buffer, environments, counters) with the training config, so that a run continues
where it stopped. It is an orbax checkpoint directory of one step (the chunks done): every process
writes its own shards of sharded arrays, nothing is gathered on one host, and a restored array
lies on the mesh the template asks for. Orbax writes a step into a temporary directory and renames
it when it is complete; only complete steps are ever read, so a run killed mid-write leaves the
previous step in force. Leaves are stored flat by position, and the metadata item names each by its
pytree path (``jax.tree_util.keystr``) with its shape, dtype and a 64-bit fingerprint of its bits
computed on the devices. Orbax keeps no checksum of the array data, so the fingerprints, verified
on restore, are the integrity check; they detect damage, not deliberate tampering. Arrays of zero
size (MJX's empty fields) cannot be stored by orbax and are taken from the template.

A policy file (:func:`save_policy`, :func:`load_policy_variables`) holds only the online network's
variables, small enough to ship with the code and load for evaluation: msgpack, with a SHA-256
checksum of its content verified on load (files written before the checksum existed have none and
load unverified), written to a temporary file and moved into place.

Neither kind is written or read with a NaN or an infinity in its floating-point arrays: a damaged
or diverged network is refused by name instead of being trained on or evaluated.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from flax import serialization

from mjx_strike.agent import networks
from mjx_strike.files import atomic_path

FORMAT_VERSION = 1
CHECKPOINT_KIND = "mjx_strike.agent.checkpoint"
POLICY_KIND = "mjx_strike.policy"
# The single-file resume checkpoint of earlier versions, refused by name beside a checkpoint directory.
LEGACY_CHECKPOINT_SUFFIX = ".msgpack"
# How many mismatches an error message lists before it summarises the rest.
MAX_LISTED_DIFFERENCES = 5
# What a policy file must hold besides its kind and format version.
POLICY_FIELDS = ("agent", "variables")
# The orbax items of a checkpoint step.
STATE_ITEM, META_ITEM = "state", "meta"


class CheckpointError(Exception):
    """A checkpoint or policy file is missing, unreadable, or does not fit what reads it."""


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """What :func:`read_checkpoint` finds in a checkpoint directory, before any array is read."""

    path: Path  # the checkpoint directory
    step: int
    agent: str
    config: dict
    metadata: dict
    leaves: list  # [pytree path, shape, dtype, fingerprint] of every leaf, in pytree order

    @property
    def shapes(self) -> dict[str, jax.ShapeDtypeStruct]:
        return {name: jax.ShapeDtypeStruct(tuple(shape), np.dtype(dtype)) for name, shape, dtype, _ in self.leaves}


def _check_header(where, content, kind: str, noun: str) -> None:
    """CheckpointError naming ``where`` unless ``content`` is a dict of this ``kind`` and format."""
    if not isinstance(content, dict) or content.get("kind") != kind:
        found = content.get("kind") if isinstance(content, dict) else type(content).__name__
        raise CheckpointError(f"{where}: not a {kind} {noun} (found {found!r})")
    if content.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{where}: format version {content.get('format_version')!r}, this code reads version {FORMAT_VERSION}"
        )


def flatten_arrays(tree) -> dict[str, np.ndarray]:
    """{pytree path: numpy array} of every leaf of ``tree``."""
    leaves, _ = jax.tree_util.tree_flatten_with_path(jax.device_get(tree))
    return {jax.tree_util.keystr(path): np.asarray(leaf) for path, leaf in leaves}


def shape_differences(arrays: dict[str, Any], template) -> list[str]:
    """Where ``arrays`` (flattened) and the leaves of ``template`` (arrays or ShapeDtypeStructs)
    disagree in names, shapes or dtypes; empty when they fit."""
    leaves, _ = jax.tree_util.tree_flatten_with_path(template)
    expected = {jax.tree_util.keystr(path): leaf for path, leaf in leaves}
    differences = []
    for name in expected.keys() - arrays.keys():
        differences.append(f"{name} is missing")
    for name in arrays.keys() - expected.keys():
        differences.append(f"{name} is not expected")
    for name in expected.keys() & arrays.keys():
        want, have = expected[name], arrays[name]
        if tuple(want.shape) != tuple(have.shape):
            differences.append(f"{name} has shape {tuple(have.shape)}, expected {tuple(want.shape)}")
        elif np.dtype(want.dtype) != np.dtype(have.dtype):
            differences.append(f"{name} has dtype {np.dtype(have.dtype)}, expected {np.dtype(want.dtype)}")
    return sorted(differences)


def describe_differences(differences: list[str]) -> str:
    listed = "; ".join(differences[:MAX_LISTED_DIFFERENCES])
    hidden = len(differences) - MAX_LISTED_DIFFERENCES
    return listed + (f"; and {hidden} more" if hidden > 0 else "")


def unflatten_like(arrays: dict[str, np.ndarray], template, path) -> Any:
    """``template``'s pytree with its leaves taken from ``arrays``; CheckpointError naming ``path``
    and the differences when they do not fit."""
    differences = shape_differences(arrays, template)
    if differences:
        raise CheckpointError(f"{path}: does not fit this configuration: {describe_differences(differences)}")
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    return jax.tree_util.tree_unflatten(treedef, [arrays[jax.tree_util.keystr(p)] for p, _ in leaves])


def nonfinite_arrays(arrays: dict[str, np.ndarray]) -> list[str]:
    """The names of the floating-point arrays of ``arrays`` (flattened) holding a NaN or an
    infinity."""
    return sorted(
        name
        for name, array in arrays.items()
        if np.issubdtype(np.asarray(array).dtype, np.inexact) and not np.all(np.isfinite(array))
    )


def describe_nonfinite(names: list[str]) -> str:
    listed = ", ".join(names[:MAX_LISTED_DIFFERENCES])
    hidden = len(names) - MAX_LISTED_DIFFERENCES
    return f"non-finite values (NaN or infinity) in {listed}" + (f" and {hidden} more arrays" if hidden > 0 else "")


def _words(x) -> jax.Array:
    """The bits of ``x`` as a flat uint32 vector."""
    if x.dtype == jnp.bool_:
        return x.astype(jnp.uint32).reshape(-1)
    unsigned = {1: jnp.uint8, 2: jnp.uint16, 4: jnp.uint32}.get(x.dtype.itemsize, jnp.uint32)
    return jax.lax.bitcast_convert_type(x, unsigned).astype(jnp.uint32).reshape(-1)


@jax.jit
def _fingerprints(leaves) -> jax.Array:
    """[len(leaves), 2] uint32: two position-weighted sums (mod 2^32) of each leaf's bits; a flipped
    bit changes both."""
    rows = []
    for leaf in leaves:
        words = _words(leaf)
        index = jnp.arange(words.shape[0], dtype=jnp.uint32)
        first = jnp.sum((words ^ (index * jnp.uint32(0x9E3779B1))) * jnp.uint32(0x85EBCA77), dtype=jnp.uint32)
        second = jnp.sum((words + index) * (index * jnp.uint32(2) + jnp.uint32(0xC2B2AE3D)), dtype=jnp.uint32)
        rows.append(jnp.stack([first, second]))
    return jnp.stack(rows) if rows else jnp.zeros((0, 2), jnp.uint32)


@jax.jit
def _finite(leaves) -> list:
    return [jnp.all(jnp.isfinite(leaf)) for leaf in leaves]


def _nonfinite_names(names, leaves) -> list[str]:
    inexact = [(name, leaf) for name, leaf in zip(names, leaves) if jnp.issubdtype(leaf.dtype, jnp.inexact)]
    finite = jax.device_get(_finite([leaf for _, leaf in inexact]))
    return sorted(name for (name, _), ok in zip(inexact, finite) if not ok)


def _manager(directory: Path) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=1, enable_async_checkpointing=False)
    return ocp.CheckpointManager(directory.absolute(), options=options)


def save_checkpoint(directory, step: int, agent: str, config: dict, state_tree, metadata: dict | None = None) -> None:
    """Write ``state_tree`` (any pytree of arrays, sharded or not) as step ``step`` of the
    checkpoint directory ``directory``, replacing the step there once it is complete; ValueError
    when an array holds a NaN or an infinity. A step already there holds this state: it is kept."""
    directory = Path(directory)
    paths, leaves = zip(*jax.tree_util.tree_flatten_with_path(state_tree)[0])
    names = [jax.tree_util.keystr(path) for path in paths]
    leaves = [jnp.asarray(leaf) for leaf in leaves]
    nonfinite = _nonfinite_names(names, leaves)
    if nonfinite:
        raise ValueError(f"refusing to write {directory}: {describe_nonfinite(nonfinite)}")
    fingerprints = jax.device_get(_fingerprints(leaves)).tolist()
    meta = {
        "kind": CHECKPOINT_KIND,
        "format_version": FORMAT_VERSION,
        "agent": agent,
        "config": config,
        "metadata": metadata or {},
        "leaves": [
            [name, list(leaf.shape), np.dtype(leaf.dtype).str, fingerprint]
            for name, leaf, fingerprint in zip(names, leaves, fingerprints)
        ],
    }
    stored = {f"{i:05d}": leaf for i, leaf in enumerate(leaves) if leaf.size}
    json.dumps(meta)  # a config JSON cannot hold fails here, before anything is written
    with _manager(directory) as manager:
        if manager.latest_step() == step:
            return
        items = {STATE_ITEM: ocp.args.StandardSave(stored), META_ITEM: ocp.args.JsonSave(meta)}
        manager.save(step, args=ocp.args.Composite(**items))
        manager.wait_until_finished()


def legacy_checkpoint(directory) -> Path:
    """Where an earlier version kept the resume checkpoint that ``directory`` replaces."""
    directory = Path(directory)
    return directory.with_suffix(LEGACY_CHECKPOINT_SUFFIX)


def read_checkpoint(directory) -> Checkpoint:
    """The newest complete step of the checkpoint directory ``directory``, its arrays unread;
    CheckpointError naming it when it is missing, holds no complete step, is of an older format or
    another kind, or its metadata is damaged."""
    directory = Path(directory)
    if not directory.is_dir():
        legacy = legacy_checkpoint(directory)
        if legacy.is_file():
            raise CheckpointError(
                f"{legacy} is a resume checkpoint of the older msgpack format, which this version cannot "
                "resume: resume it with the version that wrote it, or start a new run"
            )
        raise CheckpointError(f"{directory}: no such checkpoint directory")
    try:
        with _manager(directory) as manager:
            step = manager.latest_step()
            if step is None:
                raise CheckpointError(f"{directory}: holds no complete checkpoint")
            meta = manager.restore(step, args=ocp.args.Composite(**{META_ITEM: ocp.args.JsonRestore()}))[META_ITEM]
    except CheckpointError:
        raise
    except Exception as error:
        raise CheckpointError(f"{directory}: unreadable checkpoint ({type(error).__name__}: {error})") from None
    _check_header(directory, meta, CHECKPOINT_KIND, "checkpoint")
    missing = [name for name in ("agent", "config", "leaves") if name not in meta]
    if missing:
        raise CheckpointError(f"{directory}: incomplete checkpoint, without {', '.join(missing)}")
    return Checkpoint(
        path=directory,
        step=step,
        agent=meta["agent"],
        config=meta["config"],
        metadata=meta.get("metadata", {}),
        leaves=meta["leaves"],
    )


def restore_checkpoint(checkpoint: Checkpoint, template):
    """``template``'s pytree (arrays or ShapeDtypeStructs, with the shardings to restore onto) with
    its leaves read from ``checkpoint``; CheckpointError naming the directory when the shapes
    differ, the arrays cannot be read, a fingerprint does not match or a value is not finite."""
    directory = checkpoint.path
    differences = shape_differences(checkpoint.shapes, template)
    if differences:
        raise CheckpointError(f"{directory}: does not fit this configuration: {describe_differences(differences)}")
    leaves, treedef = jax.tree_util.tree_flatten(template)
    default = jax.sharding.SingleDeviceSharding(jax.devices()[0])

    def uncommitted(leaf):
        # Placed by jit without a sharding asked for: restored the same way, since a jitted
        # function compiles anew for an array committed to its device.
        return isinstance(leaf, jax.Array) and not leaf.committed

    def target(leaf):
        if uncommitted(leaf):
            return np.empty(leaf.shape, leaf.dtype)  # orbax reads into NumPy
        return jax.ShapeDtypeStruct(leaf.shape, leaf.dtype, sharding=getattr(leaf, "sharding", None) or default)

    wanted = {f"{i:05d}": target(leaf) for i, leaf in enumerate(leaves) if np.prod(leaf.shape)}
    try:
        with _manager(directory) as manager:
            args = ocp.args.Composite(**{STATE_ITEM: ocp.args.StandardRestore(wanted)})
            stored = manager.restore(checkpoint.step, args=args)[STATE_ITEM]
    except Exception as error:
        first_line = str(error).splitlines()[0] if str(error) else ""
        raise CheckpointError(
            f"{directory}: damaged: its arrays cannot be read ({type(error).__name__}: {first_line})"
        ) from None
    restored = []
    for i, leaf in enumerate(leaves):
        name = f"{i:05d}"
        if uncommitted(leaf):
            restored.append(jnp.asarray(stored[name]) if name in stored else jnp.zeros(leaf.shape, leaf.dtype))
        elif name in stored:
            restored.append(stored[name])
        else:
            restored.append(jax.device_put(jnp.zeros(leaf.shape, leaf.dtype), target(leaf).sharding))
    names = [name for name, _, _, _ in checkpoint.leaves]
    fingerprints = jax.device_get(_fingerprints(restored)).tolist()
    damaged = [name for name, (*_, saved), now in zip(names, checkpoint.leaves, fingerprints) if saved != now]
    if damaged:
        raise CheckpointError(
            f"{directory}: checksum mismatch in {describe_differences(damaged)}: the checkpoint is damaged or "
            "was altered"
        )
    nonfinite = _nonfinite_names(names, restored)
    if nonfinite:
        raise CheckpointError(f"{directory}: {describe_nonfinite(nonfinite)}")
    return jax.tree_util.tree_unflatten(treedef, restored)


def _policy_checksum(content: dict) -> str:
    """SHA-256 (hex) of a policy file's content but its checksum: the other fields as canonical
    JSON, then the path, dtype, shape and bytes of every array. It depends on the values alone, not
    on how msgpack laid them out."""
    digest = hashlib.sha256()
    fields = {name: value for name, value in content.items() if name not in ("variables", "checksum")}
    digest.update(json.dumps(fields, sort_keys=True).encode())
    for name, array in sorted(flatten_arrays(content["variables"]).items()):
        array = np.ascontiguousarray(array)
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.reshape(-1).view(np.uint8))
    return digest.hexdigest()


def save_policy(path, agent: str, variables: dict, config: dict, metadata: dict | None = None) -> None:
    """Write the network variables (``params`` and, for the global agent, ``batch_stats``) of
    ``agent`` with the training config, atomically; ValueError when a variable holds a NaN or an
    infinity."""
    if agent not in networks.AGENTS:
        raise ValueError(f"unknown agent {agent!r}; expected one of {networks.AGENTS}")
    content = {
        "kind": POLICY_KIND,
        "format_version": FORMAT_VERSION,
        "agent": agent,
        "network": type(networks.make_network(agent)).__name__,
        "config": config,
        "metadata": metadata or {},
        "variables": {name: jax.tree.map(np.asarray, jax.device_get(value)) for name, value in variables.items()},
    }
    nonfinite = nonfinite_arrays(flatten_arrays(content["variables"]))
    if nonfinite:
        raise ValueError(f"refusing to write {path}: {describe_nonfinite(nonfinite)}")
    content = {**content, "checksum": _policy_checksum(content)}
    with atomic_path(path) as temporary:
        temporary.write_bytes(serialization.msgpack_serialize(content))


def read_policy(path) -> dict:
    """The whole content of a policy file (agent, network, config, metadata, variables), unchecked
    against the networks; CheckpointError when missing, corrupt, incomplete, of another format
    version, or holding a NaN or an infinity."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"{path}: no such file")
    if path.is_dir():
        raise CheckpointError(f"{path}: a directory, not a policy file")
    if not path.is_file():
        raise CheckpointError(f"{path}: not a regular file (a device, a FIFO or a socket), not a policy file")
    try:
        content = serialization.msgpack_restore(path.read_bytes())
    except Exception as error:
        raise CheckpointError(f"{path}: not a readable msgpack file ({type(error).__name__}: {error})") from None
    _check_header(path, content, POLICY_KIND, "file")
    missing = [name for name in POLICY_FIELDS if name not in content]
    if missing:
        raise CheckpointError(f"{path}: incomplete {POLICY_KIND} file, without {', '.join(missing)}")
    if not isinstance(content["variables"], dict):
        raise CheckpointError(f"{path}: its variables are not a mapping of arrays")
    if "checksum" in content:
        try:
            intact = content["checksum"] == _policy_checksum(content)
        except (TypeError, ValueError):  # damage that left values JSON or numpy cannot take
            intact = False
        if not intact:
            raise CheckpointError(f"{path}: checksum mismatch: the file is damaged or was altered")
    nonfinite = nonfinite_arrays(flatten_arrays(content["variables"]))
    if nonfinite:
        raise CheckpointError(f"{path}: {describe_nonfinite(nonfinite)}")
    return content


def load_policy_variables(path, expected_agent: str) -> dict:
    """The network variables stored in the policy file ``path``, checked to be ``expected_agent``'s
    and to have exactly the shapes of ``networks.init_network(expected_agent, ...)`` with the
    normalisation they hold (``networks.normalization_of``).

    Raises CheckpointError naming the file and what differs.
    """
    if expected_agent not in networks.AGENTS:
        raise ValueError(f"unknown agent {expected_agent!r}; expected one of {networks.AGENTS}")
    content = read_policy(path)
    if content["agent"] != expected_agent:
        raise CheckpointError(f"{path}: holds a {content['agent']!r} policy, expected {expected_agent!r}")
    variables = content["variables"]
    normalization = networks.normalization_of(variables)
    if normalization not in networks.allowed_normalizations(expected_agent):
        normalization = None  # the default network's template names what does not fit
    template = jax.eval_shape(
        lambda key: networks.init_network(expected_agent, key, normalization), jax.random.PRNGKey(0)
    )
    return unflatten_like(flatten_arrays(variables), template, path)
