"""Fixtures shared by several test modules."""

import signal

import jax
import numpy as np
import pytest

from mjx_strike.agent import checkpoint, networks
from mjx_strike.scene.schema import Obstacle, Scene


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
