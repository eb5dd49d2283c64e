"""Policies for evaluation: callables from one environment's observation to one strike (0..15).

* :func:`load_policy` reads a trained policy file (``checkpoint.save_policy``) and acts greedily
  on its Q-network (``mjx_strike.agent.networks``).
* :func:`scripted_lowlevel_policy` strikes straight at the goal; it is a baseline for tests and
  for running the A* framework without a trained striker, never a stand-in for one.

Observations are those of the environments: the low-level striker reads the 6-d vector
(x, y, yaw of the target, then of the goal); the global agent reads a dict with "heightmap"
[224, 224, 1] and "vector" [6].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_strike.agent import checkpoint, networks
from mjx_strike.core.strike import nearest_action
from mjx_strike.core.tasks import LOWLEVEL

# A decision maker of an episode: from one environment's observation to one strike (0..15).
# Those that rank every strike (``ranked_actions``) let an episode fall back on their next best.
Policy = Callable[[Any], int]


def scripted_lowlevel_policy(obs) -> int:
    """The strike whose direction is closest to the straight line from the target to the goal."""
    vector = np.asarray(obs["vector"] if isinstance(obs, dict) else obs, float)
    return nearest_action(math.atan2(vector[4] - vector[1], vector[3] - vector[0]))


class QPolicy:
    """Greedy policy of a Q-network: the strike with the highest Q-value.

    ``variables`` are the network's {"params"} or {"params", "batch_stats"}; ``source`` says where
    they came from.
    """

    def __init__(self, agent: str, variables: dict, source: str = ""):
        self.agent = agent
        self.variables = variables
        self.source = source
        network = networks.make_network(agent, networks.normalization_of(variables))

        def q_values(variables, obs):
            return networks.apply_q(network, variables, obs)[0][0]

        self._q_values = jax.jit(q_values)

    def __getstate__(self) -> dict:
        # For worker processes: the variables as NumPy arrays; the jitted function is rebuilt.
        variables = jax.tree_util.tree_map(np.asarray, self.variables)
        return {"agent": self.agent, "variables": variables, "source": self.source}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["agent"], state["variables"], state["source"])

    def _batch(self, obs):
        if self.agent == LOWLEVEL:
            vector = obs["vector"] if isinstance(obs, dict) else obs
            return jnp.asarray(vector, jnp.float32)[None]
        return {
            "heightmap": jnp.asarray(obs["heightmap"], jnp.float32)[None],
            "vector": jnp.asarray(obs["vector"], jnp.float32)[None],
        }

    def ranked_actions(self, obs) -> list[int]:
        """Every strike, best first (descending Q-value; ties to the lower index)."""
        q = np.asarray(self._q_values(self.variables, self._batch(obs)))
        return [int(a) for a in np.argsort(-q, kind="stable")]

    def __call__(self, obs) -> int:
        return self.ranked_actions(obs)[0]


def load_policy(checkpoint_path, agent: str) -> QPolicy:
    """The greedy policy of the ``agent`` ("lowlevel" or "global") policy file at
    ``checkpoint_path`` (written by ``checkpoint.save_policy``).

    Raises ``checkpoint.CheckpointError``, naming the file, when it is missing or unreadable,
    holds another agent's network, or holds parameters that do not fit the agent's network.
    """
    variables = checkpoint.load_policy_variables(Path(checkpoint_path), agent)
    return QPolicy(agent, variables, source=str(checkpoint_path))
