"""Fixtures shared by several test modules, and the tests' compilation cache."""

import contextlib
import os
import shutil
import signal
import tempfile
from pathlib import Path

import jax
import numpy as np
import pytest

from mjx_strike.agent import checkpoint, networks
from mjx_strike.evaluation.records import EpisodeRecord, Physics
from mjx_strike.scene.schema import Obstacle, Scene

# The training command, for the tests that run it in a process of its own.
TRAIN_SCRIPT = str(Path(__file__).resolve().parents[1] / "train.py")
# Programs that take at least this long to compile are kept in the tests' cache.
CACHE_MIN_COMPILE_S = 0.2
# A kept cache grown past this size is emptied when a run starts.
CACHE_MAX_BYTES = 2 * 2**30
# Set to 1 for a run that compiles everything anew (a cache of its own, removed at its end).
FRESH_CACHE_VARIABLE = "MJX_STRIKE_TESTS_FRESH_CACHE"
_fresh_cache_directory = None


def tests_cache_directory() -> Path:
    """Where the tests keep compiled programs between runs: beside the user's other caches."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mjx_strike" / "xla-tests"


def kept_cache_directory() -> Path:
    """The kept cache, made where missing and emptied where grown past ``CACHE_MAX_BYTES``;
    OSError where it cannot be made or written."""
    directory = tests_cache_directory()
    directory.mkdir(parents=True, exist_ok=True)
    if not os.access(directory, os.W_OK | os.X_OK):
        raise PermissionError(f"{directory}: not writable")
    if sum(entry.stat().st_size for entry in directory.iterdir() if entry.is_file()) > CACHE_MAX_BYTES:
        shutil.rmtree(directory)
        directory.mkdir(parents=True)
    return directory


def pytest_configure(config):
    """One XLA compilation cache for the tests, kept between runs under the user's cache
    directory: a program compiled before (by an earlier run, another jitted function of the same
    computation, a command a test starts such as evaluate.py and its worker processes, or a
    pytest-xdist worker, all of which inherit the directory through the environment) is read back
    instead. Its key covers the program, the compiler options, XLA_FLAGS and the versions, so only
    an identical compilation is ever reused. With ``MJX_STRIKE_TESTS_FRESH_CACHE=1``, or where the
    kept one cannot be used, the run starts from an empty cache of its own, removed at its end; a
    cache directory already set in the environment is left as it is."""
    global _fresh_cache_directory
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    directory = None
    if os.environ.get(FRESH_CACHE_VARIABLE) != "1":
        try:
            directory = kept_cache_directory()
        except OSError as error:
            config.issue_config_time_warning(
                pytest.PytestConfigWarning(f"the tests compile without a kept cache: {error}"), stacklevel=2
            )
    if directory is None:
        directory = _fresh_cache_directory = tempfile.mkdtemp(prefix="mjx-strike-tests-xla-cache-")
    settings = {"jax_compilation_cache_dir": str(directory), "jax_persistent_cache_min_compile_time_secs": CACHE_MIN_COMPILE_S}
    for name, value in settings.items():
        os.environ[name.upper()] = str(value)
        jax.config.update(name, value)


def pytest_unconfigure(config):
    if _fresh_cache_directory:
        del os.environ["JAX_COMPILATION_CACHE_DIR"], os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]
        shutil.rmtree(_fresh_cache_directory, ignore_errors=True)


@contextlib.contextmanager
def cli_matmul_precision():
    """The matrix-product precision ``train.py`` sets for its whole process, set meanwhile: it is
    part of what a compiled program is cached under, so that a module's training fixtures and the
    in-process command's chunks are one program, compiled once, whichever runs first."""
    from mjx_strike.train import MATMUL_PRECISION

    previous = jax.config.jax_default_matmul_precision
    jax.config.update("jax_default_matmul_precision", MATMUL_PRECISION)
    try:
        yield
    finally:
        jax.config.update("jax_default_matmul_precision", previous)


def run_all_chunks(trainer, seed: int = 0):
    """Every chunk of ``trainer``'s config from ``seed``: (the states, the fresh one first, and
    each chunk's metrics on the host)."""
    state = trainer.init(jax.random.PRNGKey(seed))
    states, metrics = [state], []
    for _ in range(trainer.config.num_chunks):
        state, chunk_metrics = trainer.run_chunk(state)
        states.append(state)
        metrics.append(jax.device_get(chunk_metrics))
    return states, metrics


@pytest.fixture(scope="session")
def blocked_scene():
    """A cube right behind the target's -x face: pushing +x (action 0) would bring the tip down on it."""
    return Scene(
        "blocked",
        (0.10, 0.10, 0.03),
        (0.0, 0.0, 0.0),
        (0.15, 0.0, 0.0),
        (Obstacle("cube", (0.05, 0.05, 0.04), (-0.085, 0.0, 0.0)),),
    )


def make_record(**fields) -> EpisodeRecord:
    """An episode record of a successful, undisturbed episode of scene "s" with ``fields`` changed."""
    values = dict(
        name="s", framework="global_rl", replica=0, success=True, out_of_bounds=False, reason="goal reached",
        apd=0.0, aad=0.0, final_position_error=0.02, final_yaw_error=0.1, strikes=5, unreachable_strikes=0,
        blocked_strikes=0, fallback_strikes=0, max_obstacle_displacement=0.0, path_length=0.3, wall_clock_s=1.0,
        target_start=(0.0, 0.0, 0.0), target_final=(0.2, 0.0, 0.0), goal=(0.2, 0.0, 0.0),
        obstacles_initial=((0.1, 0.1, 0.0),), obstacles_final=((0.1, 0.1, 0.0),),
        physics=Physics(1.1, 0.2, (0.1,)),
    )
    values.update(fields)
    return EpisodeRecord(**values)


def random_variables(agent, seed=1):
    """Variables of the agent's network drawn directly (running the CNN's initialiser on a CPU
    costs seconds): small normal weights, BatchNorm statistics of a unit normal."""
    rng = np.random.default_rng(seed)
    template = jax.eval_shape(lambda key: networks.init_network(agent, key), jax.random.PRNGKey(0))

    def draw(path, leaf):
        name = jax.tree_util.keystr(path)
        if "'var'" in name or "'scale'" in name:
            return np.ones(leaf.shape, leaf.dtype)
        if "'mean'" in name:
            return np.zeros(leaf.shape, leaf.dtype)
        return rng.normal(0.0, 0.05, leaf.shape).astype(leaf.dtype)

    return jax.tree_util.tree_map_with_path(draw, template)


@pytest.fixture(scope="session")
def policy_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("policies")
    paths = {}
    for agent in networks.AGENTS:
        paths[agent] = folder / f"{agent}.msgpack"
        checkpoint.save_policy(paths[agent], agent, random_variables(agent), {})
    return paths


@pytest.fixture(scope="session")
def make_policy_variables():
    """``random_variables``, for tests that compare a loaded policy with its variables."""
    return random_variables


class UnhandledSigterm(RuntimeError):
    """SIGTERM reached the test's own handler: the code under test did not take it over."""


@pytest.fixture
def sigterm_guard():
    """While the test runs, a SIGTERM that the code under test leaves unhandled raises
    ``UnhandledSigterm`` instead of ending the test session; the handler is returned."""

    def unhandled(signum, frame):
        raise UnhandledSigterm

    previous = signal.signal(signal.SIGTERM, unhandled)
    yield unhandled
    signal.signal(signal.SIGTERM, previous)
