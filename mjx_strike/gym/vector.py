"""The batched MJX environment behind Gymnasium's vector API, its arrays kept on the device.

``gymnasium.make_vec("mjx_strike/StrikeLowLevel-v0", num_envs=N)`` (or ``StrikeGlobal-v0``)
builds :class:`StrikeVectorEnv`; every other keyword is a field of
:class:`~mjx_strike.envs.config.EnvConfig` (``impl="warp"``, ``max_strikes=...``, ``robot``...).

Autoreset is Gymnasium's same-step mode (``metadata["autoreset_mode"]``): an environment whose
episode ended in a step is replaced by a fresh one within that step, so the observation it returns
is the fresh episode's first, and ``info["final_obs"]`` (the whole batch; meaningful where
``info["_final_obs"]``) is what the strike reached. The rest of ``info`` describes the strike just
made in every environment, so for one that ended it is its final info: ``success``,
``out_of_bounds``, ``goal_distance`` (m), ``obstacle_displacement`` ([N, K], m, each obstacle's move
in the strike), ``executed`` (the strike's waypoints were reachable and its path clear) and
``diverged``. ``terminated`` marks the goal reached, the target off the table or (under
``end_on_collision``) an obstacle disturbed; ``truncated`` the strike limit, and a strike whose
physics diverged (no true next state exists; ``info["diverged"]``).

Observations are JAX arrays on the device (``array="jax"``; ``torch.from_dlpack(obs)`` hands one
to PyTorch without a copy, as ``numpy.from_dlpack`` does on the CPU) or NumPy arrays
(``array="numpy"``, copied to the host). Actions may be JAX arrays, NumPy arrays or anything that
speaks DLPack (a PyTorch tensor).

``reset(seed=s)`` starts environment ``i`` from ``jax.random.split(jax.random.PRNGKey(s), N)[i]``,
the key that :class:`~mjx_strike.envs.strike_env.StrikeEnv` would be given, so the same seed
repeats every episode of every environment; later episodes are drawn from each environment's own
key, as training draws them.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mjx_strike.core import strike as strike_lib
from mjx_strike.core.tasks import LOWLEVEL
from mjx_strike.envs.config import EnvConfig
from mjx_strike.envs.strike_env import State, StrikeEnv
from mjx_strike.gym.twin import observation_space

ARRAYS = ("jax", "numpy")


@jax.jit
def _step_outputs(state: State):
    """What ``step`` returns for a batch's state after its strike, in one device call:
    (observations, rewards, terminated, truncated, info)."""
    metrics = state.metrics
    info = {
        "success": metrics["success"],
        "out_of_bounds": metrics["out_of_bounds"],
        "goal_distance": metrics["goal_distance"],
        "obstacle_displacement": metrics["obstacle_moved"],
        "executed": ~(metrics["unreachable"] | metrics["blocked"]),
        "diverged": metrics["diverged"],
        "final_obs": state.final_obs,
        "_final_obs": state.done,
    }
    truncated = state.truncated | ~state.valid
    return state.obs, state.reward, state.terminal, truncated, info


@jax.jit
def _out_of_range(actions):
    return jnp.any((actions < 0) | (actions >= strike_lib.NUM_ACTIONS))


class StrikeVectorEnv(VectorEnv):
    """``num_envs`` MJX environments of ``task`` stepped together (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, task: str = LOWLEVEL, array: str = "jax", **config):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if array not in ARRAYS:
            raise ValueError(f"array must be one of {ARRAYS}, got {array!r}")
        fields = {field.name for field in dataclasses.fields(EnvConfig)}
        unknown = sorted(set(config) - fields)
        if unknown:
            raise TypeError(f"unknown EnvConfig field(s) {unknown}; the fields are {sorted(fields)}")
        self.config = EnvConfig(task=task, **config)
        self.env = StrikeEnv(self.config)
        self.num_envs = int(num_envs)
        self.array = array
        self.single_observation_space = observation_space(task, self.config.render_heightmap)
        self.single_action_space = spaces.Discrete(strike_lib.NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self.state: State | None = None
        self._reset = jax.jit(self.env.reset)
        # Each step's state replaces the last: on an accelerator the old one's buffers are donated
        # (one batch in memory, not two); on the CPU the step stays the plain program that the
        # environment's own jitted step compiles to.
        self._step = jax.jit(self.env.step, donate_argnums=0 if jax.default_backend() != "cpu" else ())

    def _keys(self, seed) -> jax.Array:
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return jax.random.split(jax.random.PRNGKey(int(seed)), self.num_envs)
        seeds = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else []
        if len(seeds) != self.num_envs or not all(isinstance(s, (int, np.integer)) for s in seeds):
            raise ValueError(f"seed must be an integer or {self.num_envs} integers, one per environment, got {seed!r}")
        return jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])

    def _out(self, tree):
        return jax.device_get(tree) if self.array == "numpy" else tree

    def reset(self, *, seed=None, options=None):
        """Fresh episodes in every environment: (observations, info with ``goal_distance``)."""
        if options:
            raise ValueError(f"reset takes no options, got {options!r}")
        self.state = self._reset(self._keys(seed))
        return self._out(self.state.obs), self._out({"goal_distance": self.state.metrics["goal_distance"]})

    def _actions(self, actions) -> jax.Array:
        if not isinstance(actions, (jax.Array, np.ndarray)) and hasattr(actions, "__dlpack__"):
            actions = jnp.from_dlpack(actions)
        actions = jnp.asarray(actions)
        if actions.shape != (self.num_envs,) or not jnp.issubdtype(actions.dtype, jnp.integer):
            raise ValueError(f"actions must be {self.num_envs} integers, one per environment, "
                             f"got shape {actions.shape} of {actions.dtype}")
        if bool(_out_of_range(actions)):
            raise ValueError(f"actions must lie in [0, {strike_lib.NUM_ACTIONS}), got {actions}")
        return actions.astype(jnp.int32)

    def step(self, actions):
        """One strike in every environment: (observations, rewards, terminated, truncated, info)."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        self.state = self._step(self.state, self._actions(actions))
        return self._out(_step_outputs(self.state))

    def close_extras(self, **kwargs):
        """Drops the batch's state (its device buffers)."""
        self.state = None
