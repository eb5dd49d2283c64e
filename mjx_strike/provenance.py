"""Where a result came from: the command, the project's commit, the machine, the package versions
and every input file by its SHA-256.

Every file the command lines write (evaluation results, training runs, snapshot selections,
benchmarks) carries a :class:`Provenance`, so that the file alone tells a reader exactly what ran
and lets anyone holding it run it again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import os
import platform
import subprocess
from datetime import UTC, datetime
from pathlib import Path

# The packages that decide the physics, the learning and the arithmetic of a result, beside this one.
PACKAGES = (
    "mujoco", "mujoco-mjx", "warp-lang", "jax", "jaxlib", "flax", "optax", "orbax-checkpoint",
    "numpy", "scipy",
)
PACKAGE_ROOT = Path(__file__).resolve().parent


@dataclasses.dataclass(frozen=True)
class Machine:
    """What a result was measured on: the CPU (model name and cores), the platform, Python, JAX's
    backend and devices (a GPU by its name), and the package versions (None: not installed)."""

    cpu: str
    cpu_count: int
    platform: str
    python: str
    jax_backend: str
    devices: tuple[str, ...]
    versions: dict[str, str | None]


@dataclasses.dataclass(frozen=True)
class InputFile:
    """A file a result was made from: its role (a framework's checkpoint, the scenes), its path as
    given (package data relative to the package's parent), its size and SHA-256, and for a policy
    file the training metadata stored in it."""

    role: str
    path: str
    bytes: int
    sha256: str
    training: dict | None = None


@dataclasses.dataclass(frozen=True)
class Provenance:
    command: str
    commit: str | None  # the project's git commit, None outside a checkout
    dirty: bool | None  # whether the checkout had changes beside that commit
    machine: Machine
    inputs: tuple[InputFile, ...] = ()
    created_at: str = ""


def package_versions() -> dict[str, str | None]:
    """This project's version (its source's, whatever was installed) and those of ``PACKAGES``."""
    from mjx_strike import __version__

    versions: dict[str, str | None] = {"mjx_strike": __version__}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def usable_cpus() -> int:
    """The CPUs this process may run on (all of them where the platform cannot say, as on macOS)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def cpu_name() -> str:
    """The CPU's model name where the platform tells it (Linux), else what Python knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> Machine:
    import jax

    return Machine(
        cpu=cpu_name(),
        cpu_count=os.cpu_count() or 1,
        platform=platform.platform(),
        python=platform.python_version(),
        jax_backend=jax.default_backend(),
        devices=tuple(device.device_kind for device in jax.local_devices()),
        versions=package_versions(),
    )


# For a copy of a checkout (a machine that receives the files alone, or with a .git of its own that
# is not the source's): the commit the copy was made from, and "clean" or "dirty". Set, they win.
SOURCE_COMMIT_VARIABLE = "MJX_STRIKE_SOURCE_COMMIT"
SOURCE_STATE_VARIABLE = "MJX_STRIKE_SOURCE_STATE"


def git_state(directory: Path = PACKAGE_ROOT) -> tuple[str | None, bool | None]:
    """(commit, dirty): those that ``MJX_STRIKE_SOURCE_COMMIT`` and ``MJX_STRIKE_SOURCE_STATE``
    give where the first is set, else the git checkout's holding ``directory``, else (None, None)."""
    commit = os.environ.get(SOURCE_COMMIT_VARIABLE) or None
    if commit is not None:
        state = os.environ.get(SOURCE_STATE_VARIABLE)
        return commit, None if state not in ("clean", "dirty") else state == "dirty"
    if not (directory / ".git").exists() and not any((parent / ".git").exists() for parent in directory.parents):
        return None, None
    try:
        commit = subprocess.run(["git", "-C", str(directory), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(directory), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit or None, bool(status.strip())


def shown_path(path) -> str:
    """A path as a results file records it: package data relative to the package's parent
    (``mjx_strike/checkpoints/...``), a path under the working directory relative to it, any
    other path as given."""
    path = Path(path)
    resolved = path.resolve()
    if resolved.is_relative_to(PACKAGE_ROOT):
        return str(resolved.relative_to(PACKAGE_ROOT.parent))
    if resolved.is_relative_to(Path.cwd().resolve()):
        return str(resolved.relative_to(Path.cwd().resolve()))
    return str(path)


def sha256_of(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def input_file(role: str, path, training: dict | None = None) -> InputFile:
    path = Path(path)
    return InputFile(role=role, path=shown_path(path), bytes=path.stat().st_size, sha256=sha256_of(path),
                     training=training)


def policy_input(role: str, path) -> InputFile:
    """A policy file as an input, with the training metadata it stores."""
    from mjx_strike.agent import checkpoint

    metadata = checkpoint.read_policy(path).get("metadata") or {}
    return input_file(role, path, training=dict(metadata))


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def stamp(command: str, inputs=(), source: tuple[str | None, bool | None] | None = None) -> Provenance:
    """The provenance of a result made now by ``command`` from ``inputs`` (InputFiles). ``source``
    is the ``git_state()`` taken when the work began (the checkout may change while it runs);
    None takes it now."""
    commit, dirty = git_state() if source is None else source
    return Provenance(command=command, commit=commit, dirty=dirty, machine=machine(), inputs=tuple(inputs),
                      created_at=now())
