"""Wrappers over a single environment with ``reset(key)`` and ``step(state, action)``.

A wrapper has the same two functions and hands every other attribute to the environment it
wraps, so ``Batched(AutoReset(task)).config`` is the task's config.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


class Wrapper:
    def __init__(self, env):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, key):
        return self.env.reset(key)

    def step(self, state, action):
        return self.env.step(state, action)


class AutoReset(Wrapper):
    """Replaces a finished environment by a fresh one within the step that finished it.

    The step's outputs (reward, done, ``final_obs``, metrics and the episode counters) are kept;
    the physics, the object parameters, the goal, ``obs`` and the running counters become the
    fresh episode's. The fresh episode is drawn from the state's own key, so a batch of
    environments needs no key from outside.
    """

    def step(self, state, action):
        state = self.env.step(state, action)
        key, reset_key = jax.random.split(state.info["key"])
        fresh = self.env.reset(reset_key)

        def pick(new, old):
            return jnp.where(state.done, new, old)

        return state.replace(
            data=jax.tree.map(pick, fresh.data, state.data),
            params=jax.tree.map(pick, fresh.params, state.params),
            goal=pick(fresh.goal, state.goal),
            obs=jax.tree.map(pick, fresh.obs, state.obs),
            info={
                **state.info,
                "key": key,
                "strikes": pick(fresh.info["strikes"], state.info["strikes"]),
                "episode_return": pick(fresh.info["episode_return"], state.info["episode_return"]),
            },
        )


class Batched(Wrapper):
    """A batch of environments: ``reset(keys [N, 2])`` and ``step(states, actions [N])``."""

    def reset(self, keys):
        return jax.vmap(self.env.reset)(keys)

    def step(self, state, actions):
        return jax.vmap(self.env.step)(state, actions)
