"""Checkpoint and policy files (msgpack).

Two kinds of file, both carrying a format version and the agent:

- a resume checkpoint (:func:`save_checkpoint`, :func:`load_checkpoint`): the whole training
  state (network and target parameters, BatchNorm statistics, optimiser state, replay buffer,
  environments, counters) with the training config, so that a run continues where it stopped;
- a policy file (:func:`save_policy`, :func:`load_policy_variables`): only the online network's
  variables, small enough to ship with the code and load for evaluation.

Arrays are stored flat, keyed by their path in the pytree (``jax.tree_util.keystr``), so that a
mismatch can be reported by name. Files are written to a temporary file beside the target and
moved into place with ``os.replace``: a reader never sees half a file.

Both kinds carry a SHA-256 checksum of their content, verified on load, and neither is written or
read with a NaN or an infinity in its floating-point arrays: a damaged or diverged network is
refused by name instead of being trained on or evaluated. Files written before the checksum
existed have none and load unverified.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from mjx_strike.agent import networks
from mjx_strike.files import atomic_path

FORMAT_VERSION = 1
CHECKPOINT_KIND = "mjx_strike.agent.checkpoint"
POLICY_KIND = "mjx_strike.policy"
# How many mismatches an error message lists before it summarises the rest.
MAX_LISTED_DIFFERENCES = 5
# What each kind of file must hold besides its kind and format version, and where its arrays are.
REQUIRED_FIELDS = {CHECKPOINT_KIND: ("agent", "config", "arrays"), POLICY_KIND: ("agent", "variables")}
ARRAYS_FIELD = {CHECKPOINT_KIND: "arrays", POLICY_KIND: "variables"}


class CheckpointError(Exception):
    """A checkpoint or policy file is missing, unreadable, or does not fit what reads it."""


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    path: Path
    agent: str
    config: dict
    metadata: dict
    arrays: dict[str, np.ndarray]  # flattened training state, by pytree path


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


def named_arrays(content: dict) -> dict[str, np.ndarray]:
    """The arrays of a file's content by pytree path: a checkpoint stores them flat so, a policy
    file nests its variables."""
    if content["kind"] == CHECKPOINT_KIND:
        return content["arrays"]
    return flatten_arrays(content["variables"])


def content_checksum(content: dict) -> str:
    """SHA-256 (hex) of a file's content but its checksum: the other fields as canonical JSON,
    then the path, dtype, shape and bytes of every array. It depends on the values alone, not on
    how msgpack laid them out."""
    arrays_field = ARRAYS_FIELD[content["kind"]]
    digest = hashlib.sha256()
    fields = {name: value for name, value in content.items() if name not in (arrays_field, "checksum")}
    digest.update(json.dumps(fields, sort_keys=True).encode())
    for name, array in sorted(named_arrays(content).items()):
        array = np.ascontiguousarray(array)
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.reshape(-1).view(np.uint8))
    return digest.hexdigest()


def _write(path: Path, content: dict) -> None:
    """Write ``content`` with its checksum atomically; ValueError naming ``path`` when its arrays
    are not all finite."""
    nonfinite = nonfinite_arrays(named_arrays(content))
    if nonfinite:
        raise ValueError(f"refusing to write {path}: {describe_nonfinite(nonfinite)}")
    content = {**content, "checksum": content_checksum(content)}
    with atomic_path(path) as temporary:
        temporary.write_bytes(serialization.msgpack_serialize(content))


def _read(path: Path, kind: str) -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file")
    try:
        content = serialization.msgpack_restore(path.read_bytes())
    except Exception as error:
        raise CheckpointError(f"{path}: not a readable msgpack file ({type(error).__name__}: {error})") from None
    if not isinstance(content, dict) or content.get("kind") != kind:
        found = content.get("kind") if isinstance(content, dict) else type(content).__name__
        raise CheckpointError(f"{path}: not a {kind} file (found {found!r})")
    if content.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {content.get('format_version')!r}, this code reads version {FORMAT_VERSION}"
        )
    missing = [name for name in REQUIRED_FIELDS[kind] if name not in content]
    if missing:
        raise CheckpointError(f"{path}: incomplete {kind} file, without {', '.join(missing)}")
    if not isinstance(content[ARRAYS_FIELD[kind]], dict):
        raise CheckpointError(f"{path}: its {ARRAYS_FIELD[kind]} are not a mapping of arrays")
    if "checksum" in content:
        try:
            intact = content["checksum"] == content_checksum(content)
        except (TypeError, ValueError):  # damage that left values JSON or numpy cannot take
            intact = False
        if not intact:
            raise CheckpointError(f"{path}: checksum mismatch: the file is damaged or was altered")
    nonfinite = nonfinite_arrays(named_arrays(content))
    if nonfinite:
        raise CheckpointError(f"{path}: {describe_nonfinite(nonfinite)}")
    return content


def save_checkpoint(path, agent: str, config: dict, state_tree, metadata: dict | None = None) -> None:
    """Write a resume checkpoint of ``state_tree`` (any pytree of arrays) atomically; ValueError
    when an array holds a NaN or an infinity."""
    content = {
        "kind": CHECKPOINT_KIND,
        "format_version": FORMAT_VERSION,
        "agent": agent,
        "config": config,
        "metadata": metadata or {},
        "arrays": flatten_arrays(state_tree),
    }
    _write(Path(path), content)


def load_checkpoint(path) -> Checkpoint:
    """Read a resume checkpoint; CheckpointError naming the file when it is missing, corrupt,
    incomplete, of another format version, or holds a NaN or an infinity. Fit it to a state with
    :func:`unflatten_like`."""
    path = Path(path)
    content = _read(path, CHECKPOINT_KIND)
    return Checkpoint(
        path=path,
        agent=content["agent"],
        config=content["config"],
        metadata=content.get("metadata", {}),
        arrays=content["arrays"],
    )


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
    _write(Path(path), content)


def read_policy(path) -> dict:
    """The whole content of a policy file (agent, network, config, metadata, variables), unchecked
    against the networks; CheckpointError when missing, corrupt, incomplete, of another format
    version, or holding a NaN or an infinity."""
    return _read(Path(path), POLICY_KIND)


def load_policy_variables(path, expected_agent: str) -> dict:
    """The network variables stored in the policy file ``path``, checked to be ``expected_agent``'s
    and to have exactly the shapes of ``networks.init_network(expected_agent, ...)``.

    Raises CheckpointError naming the file and what differs.
    """
    if expected_agent not in networks.AGENTS:
        raise ValueError(f"unknown agent {expected_agent!r}; expected one of {networks.AGENTS}")
    content = read_policy(path)
    if content["agent"] != expected_agent:
        raise CheckpointError(f"{path}: holds a {content['agent']!r} policy, expected {expected_agent!r}")
    template = jax.eval_shape(lambda key: networks.init_network(expected_agent, key), jax.random.PRNGKey(0))
    variables = content["variables"]
    return unflatten_like(flatten_arrays(variables), template, path)
