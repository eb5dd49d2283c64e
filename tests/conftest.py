"""Fixtures shared by several test modules, and the session's compilation cache."""

import contextlib
import os
import shutil
import signal
import tempfile

import jax
import numpy as np
import pytest

from mjx_strike.agent import checkpoint, networks
from mjx_strike.evaluation.records import EpisodeRecord, Physics
from mjx_strike.scene.schema import Obstacle, Scene

# Programs that take at least this long to compile are kept in the session's cache.
CACHE_MIN_COMPILE_S = 0.2
_cache_directory = None


def pytest_configure(config):
    """One XLA compilation cache for the session, empty at its start and removed at its end: a
    program compiled again (by another jitted function of the same computation, or by a process
    a test starts, such as evaluate.py and its worker processes, or by a pytest-xdist worker, all
    of which inherit the directory through the environment) is read back instead. Its key covers
    the program, the compiler options, XLA_FLAGS and the versions, so only an identical
    compilation is ever reused. A cache directory already set in the environment is left as it is."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    directory = tempfile.mkdtemp(prefix="mjx-strike-tests-xla-cache-")
    global _cache_directory
    _cache_directory = directory
    os.environ["JAX_COMPILATION_CACHE_DIR"] = directory
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(CACHE_MIN_COMPILE_S)
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)


def pytest_unconfigure(config):
    if _cache_directory:
        del os.environ["JAX_COMPILATION_CACHE_DIR"], os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]
        shutil.rmtree(_cache_directory, ignore_errors=True)


@contextlib.contextmanager
def cli_matmul_precision():
    """The matrix-product precision ``train.py`` sets for its whole process, set meanwhile: it is
    part of what a compiled program is cached under, so that a module's training fixtures and the
    in-process command's chunks are one program, compiled once, whichever runs first."""
    previous = jax.config.jax_default_matmul_precision
    jax.config.update("jax_default_matmul_precision", "highest")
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
