"""Training over several processes (one per host): which group this process belongs to, and
JAX's distributed runtime started for it.

A group is given by ``train.py --coordinator HOST:PORT --num-processes P --process-id I``, or by
the variables a cluster scheduler sets: JAX's own (``JAX_COORDINATOR_ADDRESS``,
``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``) and SLURM's (``SLURM_NTASKS``, ``SLURM_PROCID``; the
coordinator is then the job step's first node, as JAX's SLURM detection picks it). Flags win over
variables. :func:`initialize` must run before any other JAX work: the device mesh of the run then
spans every process's devices, each process steps its own share of the environments and the
collectives of a chunk (the gradient mean, the metric sums) cross processes.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping

import jax

# The variables read for each part of a group, in order of precedence after the flags.
COORDINATOR_VARIABLES = ("JAX_COORDINATOR_ADDRESS",)
NUM_PROCESSES_VARIABLES = ("JAX_NUM_PROCESSES", "SLURM_NTASKS")
PROCESS_ID_VARIABLES = ("JAX_PROCESS_ID", "SLURM_PROCID")
# Set by SLURM inside a job step, where JAX finds the coordinator itself.
SLURM_STEP_VARIABLE = "SLURM_STEP_NODELIST"


class GroupError(ValueError):
    """An impossible process group (a missing or malformed part)."""


@dataclasses.dataclass(frozen=True)
class ProcessGroup:
    """The processes that train one run together. ``coordinator`` None: JAX's cluster detection
    finds it (inside a SLURM job step)."""

    num_processes: int
    process_id: int
    coordinator: str | None
    timeout_s: int | None = None  # see :func:`initialize`; None: JAX's defaults


def _first_variable(environ: Mapping[str, str], names) -> tuple[str, str] | None:
    for name in names:
        if environ.get(name):
            return name, environ[name]
    return None


def _count(value, source: str, minimum: int) -> int:
    try:
        number = int(value)
    except (TypeError, ValueError):
        raise GroupError(f"{source} must be an integer, got {value!r}") from None
    if number < minimum:
        raise GroupError(f"{source} must be at least {minimum}, got {number}")
    return number


def check_coordinator(address: str, source: str) -> str:
    """``address`` when it reads HOST:PORT with a port in [1, 65535]; GroupError naming ``source``."""
    host, colon, port = address.rpartition(":")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise GroupError(f"{source} must be HOST:PORT (a port in 1-65535), got {address!r}")
    return address


def resolve_group(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None,
                  timeout_s: int | None = None, environ: Mapping[str, str] = os.environ) -> ProcessGroup | None:
    """The group from the flags' values (None: not given) and, for what they leave out, the
    scheduler's variables; None for a run of one process. GroupError naming what is missing or
    wrong."""
    group = _resolved(coordinator, num_processes, process_id, environ)
    if group is None:
        if timeout_s is not None:
            raise GroupError("--process-timeout applies to a run of several processes (--num-processes)")
        return None
    return dataclasses.replace(group, timeout_s=timeout_s)


def _resolved(coordinator, num_processes, process_id, environ) -> ProcessGroup | None:
    count_source, id_source, address_source = "--num-processes", "--process-id", "--coordinator"
    if num_processes is None and (found := _first_variable(environ, NUM_PROCESSES_VARIABLES)):
        count_source, num_processes = found
    if num_processes is None:
        if process_id is not None or coordinator is not None:
            given = "--process-id" if process_id is not None else "--coordinator"
            raise GroupError(f"{given} needs --num-processes (or {' or '.join(NUM_PROCESSES_VARIABLES)})")
        return None
    num_processes = _count(num_processes, count_source, 1)
    if num_processes == 1 and coordinator is None and process_id is None:
        return None
    if process_id is None and (found := _first_variable(environ, PROCESS_ID_VARIABLES)):
        id_source, process_id = found
    if process_id is None:
        raise GroupError(
            f"{count_source} {num_processes} needs --process-id (or {' or '.join(PROCESS_ID_VARIABLES)})"
        )
    process_id = _count(process_id, id_source, 0)
    if process_id >= num_processes:
        raise GroupError(f"{id_source} {process_id} must be below the {num_processes} processes ({count_source})")
    if coordinator is None and (found := _first_variable(environ, COORDINATOR_VARIABLES)):
        address_source, coordinator = found
    if coordinator is None and not environ.get(SLURM_STEP_VARIABLE):
        raise GroupError(
            f"{num_processes} processes need --coordinator HOST:PORT (or {COORDINATOR_VARIABLES[0]}), the address "
            "where process 0 serves the others"
        )
    if coordinator is not None:
        coordinator = check_coordinator(coordinator, address_source)
    return ProcessGroup(num_processes=num_processes, process_id=process_id, coordinator=coordinator)


def initialize(group: ProcessGroup) -> None:
    """Join ``group`` through ``jax.distributed.initialize``: process 0 serves the coordinator,
    the others connect to it. Its ``timeout_s`` (None: JAX's defaults) bounds the wait for every
    process to join, how long a process may stop answering before the others end, and the wait for
    all at the end, so that one dead process ends the run instead of leaving the others waiting in
    a collective."""
    names = ("initialization_timeout", "heartbeat_timeout_seconds", "shutdown_timeout_seconds")
    timeouts = {} if group.timeout_s is None else dict.fromkeys(names, group.timeout_s)
    jax.distributed.initialize(
        coordinator_address=group.coordinator,
        num_processes=group.num_processes,
        process_id=group.process_id,
        **timeouts,
    )


def is_main_process() -> bool:
    """Whether this process writes the run's logs, curves and policies (process 0; a run of one
    process is its own main process)."""
    return jax.process_index() == 0
