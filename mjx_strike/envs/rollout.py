"""``rollout``: run a policy for a fixed number of strikes over a batch, inside the caller's jit."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from mjx_strike.envs.strike_env import State, StrikeEnv

# The fields of a Transition that a replay buffer stores and double DQN learns from.
REPLAY_FIELDS = ("obs", "action", "reward", "next_obs", "terminal", "truncated", "valid")


@struct.dataclass
class Transition:
    """Strikes of a batch of environments, with leading axes ([T, N] from :func:`rollout`).

    ``next_obs`` is the true observation the strike reached (before any auto-reset);
    ``terminal`` (goal or out of bounds) stops bootstrapping, ``truncated`` (strike limit) does
    not; ``valid`` is False for strikes whose physics went non-finite. The replay items of the
    trainer are the :data:`REPLAY_FIELDS` of a transition, as a dict (:meth:`replay_item`).
    """

    obs: Any
    action: jax.Array
    reward: jax.Array
    done: jax.Array
    next_obs: Any
    terminal: jax.Array
    truncated: jax.Array
    valid: jax.Array
    metrics: dict

    @classmethod
    def of_strike(cls, state: State, actions: jax.Array, next_state: State) -> Transition:
        """The transition of striking ``actions`` in ``state`` (batched), reaching ``next_state``."""
        return cls(
            obs=state.obs,
            action=actions,
            reward=next_state.reward,
            done=next_state.done,
            next_obs=next_state.final_obs,
            terminal=next_state.terminal,
            truncated=next_state.truncated,
            valid=next_state.valid,
            metrics=next_state.metrics,
        )

    def replay_item(self) -> dict:
        """The replay fields of this transition, as the replay buffer and ``dqn`` take them."""
        return {name: getattr(self, name) for name in REPLAY_FIELDS}

    @staticmethod
    def example_replay_item(obs) -> dict:
        """One replay item of zeros (no batch axis) for the observation ``obs`` of one environment,
        in the dtypes the replay buffer stores."""
        return {
            "obs": obs,
            "action": jnp.zeros((), jnp.int32),
            "reward": jnp.zeros((), jnp.float32),
            "next_obs": obs,
            "terminal": jnp.zeros((), bool),
            "truncated": jnp.zeros((), bool),
            "valid": jnp.zeros((), bool),
        }


PolicyFn = Callable[[Any, Any, jax.Array], jax.Array]


def rollout(
    env: StrikeEnv, policy_fn: PolicyFn, params: Any, state: State, key: jax.Array, num_steps: int
) -> tuple[State, Transition]:
    """Run ``policy_fn(params, obs, key) -> actions [N]`` for ``num_steps`` strikes.

    Pure and traceable: call it inside ``jax.jit`` (``env`` and ``policy_fn`` static, e.g. closed
    over). Returns the final state and a :class:`Transition` with leading axes [num_steps, N].
    """

    def one_strike(state, step_key):
        actions = policy_fn(params, state.obs, step_key)
        next_state = env.step(state, actions)
        return next_state, Transition.of_strike(state, actions, next_state)

    keys = jax.random.split(key, num_steps)
    return jax.lax.scan(one_strike, state, keys)


def random_policy(num_actions: int) -> PolicyFn:
    """A uniform random policy over the strikes, with the ``policy_fn`` signature."""

    def policy(params, obs, key):
        del params
        batch = jax.tree.leaves(obs)[0].shape[0]
        return jax.random.randint(key, (batch,), 0, num_actions)

    return policy
