"""Wrappers over a single environment with ``reset(key)`` and ``step(state, action)``.

A wrapper has the same two functions and hands every other attribute to the environment it
wraps, so ``Batched(AutoReset(task)).config`` is the task's config.

A task whose batched states hold buffers shared by the whole batch (MJX-Warp's contacts) says so
with ``batch_axes(state)``: those leaves carry no batch axis, are created once for ``num_worlds``
environments by ``reset(key, num_worlds)`` (``num_worlds(state)`` tells how many), and are never
split or merged per environment.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


class Wrapper:
    def __init__(self, env):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, key, **kwargs):
        return self.env.reset(key, **kwargs)

    def step(self, state, action):
        return self.env.step(state, action)


class AutoReset(Wrapper):
    """Replaces a finished environment by a fresh one within the step that finished it.

    The step's outputs (reward, done, ``final_obs``, metrics and the episode counters) are kept;
    the physics, the object parameters, the goal, ``obs`` and the entries of ``info`` that the
    environment names in its ``episode_info`` (its running counters, say) become the fresh
    episode's. The fresh episode is drawn from the state's own key, so a batch of
    environments needs no key from outside.
    """

    def step(self, state, action):
        state = self.env.step(state, action)
        key, reset_key = jax.random.split(state.info["key"])
        num_worlds = getattr(self.env, "num_worlds", None)
        fresh = self.env.reset(reset_key, num_worlds=num_worlds(state)) if num_worlds else self.env.reset(reset_key)

        def pick(new, old):
            return jnp.where(state.done, new, old)

        data_axes = jax.tree.leaves(state_axes(self.env, state).data, is_leaf=lambda x: x is None)
        data = [
            old if axis is None else pick(new, old)
            for new, old, axis in zip(jax.tree.leaves(fresh.data), jax.tree.leaves(state.data), data_axes)
        ]
        return state.replace(
            # The batch's shared buffers stay; every other field is picked.
            data=jax.tree.unflatten(jax.tree.structure(state.data), data),
            params=jax.tree.map(pick, fresh.params, state.params),
            goal=pick(fresh.goal, state.goal),
            obs=jax.tree.map(pick, fresh.obs, state.obs),
            info={
                **state.info,
                "key": key,
                **{name: pick(fresh.info[name], state.info[name]) for name in self.env.episode_info},
            },
        )


def _flat_axes(axes):
    """A tree of axes as a flat list; one axis (an int or None) stands for every leaf."""
    if axes is None or isinstance(axes, int):
        return axes
    return jax.tree.leaves(axes, is_leaf=lambda x: x is None)


def vmap_with_axes(fn, in_axes, out_axes):
    """``jax.vmap(fn, in_axes, out_axes)`` for axes trees (one per argument; one for the result)
    that hold None leaves inside MJX's Data. vmap cannot match such a prefix against a custom
    pytree, so the arguments and the result cross it as flat lists of leaves."""

    def batched(*args):
        treedefs = [jax.tree.structure(arg) for arg in args]
        result_treedef = []

        def flat_fn(*flat_args):
            result = fn(*(jax.tree.unflatten(d, leaves) for d, leaves in zip(treedefs, flat_args)))
            result_treedef.append(jax.tree.structure(result))
            return jax.tree.leaves(result)

        leaves = jax.vmap(flat_fn, in_axes=[_flat_axes(axes) for axes in in_axes], out_axes=_flat_axes(out_axes))(
            *(jax.tree.leaves(arg) for arg in args)
        )
        return jax.tree.unflatten(result_treedef[0], leaves)

    return batched


class Batched(Wrapper):
    """A batch of environments: ``reset(keys [N, 2])`` and ``step(states, actions [N])``."""

    def reset(self, keys):
        keys = jnp.asarray(keys) if not isinstance(keys, jax.Array) else keys
        typed = jnp.issubdtype(keys.dtype, jax.dtypes.prng_key)
        if keys.ndim != (1 if typed else 2) or (not typed and keys.shape[-1] != 2) or keys.shape[0] < 1:
            raise ValueError(
                f"reset needs one PRNG key per environment (shape [N, 2], or N typed keys), got shape {keys.shape}: "
                "split one key with jax.random.split(key, N)"
            )
        reset = self.env.reset
        if hasattr(self.env, "num_worlds"):
            reset = functools.partial(reset, num_worlds=keys.shape[0])
        axes = self.state_axes(jax.eval_shape(reset, keys[0]))
        return vmap_with_axes(reset, (0,), axes)(keys)

    def step(self, state, actions):
        axes = self.state_axes(state)
        return vmap_with_axes(self.env.step, (axes, 0), axes)(state, actions)

    def concat(self, a, b):
        """One batch of the environments of batches ``a`` then ``b``. The buffers a batch shares
        are scratch space, rewritten by every physics step: ``a``'s are kept."""
        treedef, axes = jax.tree.structure(a), _flat_axes(self.state_axes(a))
        leaves = [
            x if axis is None else jnp.concatenate([x, y])
            for x, y, axis in zip(jax.tree.leaves(a), jax.tree.leaves(b), axes)
        ]
        return jax.tree.unflatten(treedef, leaves)

    def split(self, state, n):
        """The first ``n`` environments of a batch and the rest, each keeping the shared buffers
        whole (so that the two can be concatenated again)."""
        treedef, axes = jax.tree.structure(state), _flat_axes(self.state_axes(state))
        leaves = jax.tree.leaves(state)
        first = [x if axis is None else x[:n] for x, axis in zip(leaves, axes)]
        rest = [x if axis is None else x[n:] for x, axis in zip(leaves, axes)]
        return jax.tree.unflatten(treedef, first), jax.tree.unflatten(treedef, rest)

    def state_axes(self, state):
        """``state``'s pytree with the batch axis of each leaf: 0, or None for a shared buffer."""
        return state_axes(self.env, state)


def state_axes(env, state):
    """The batch axes of ``env``'s states: from ``env.batch_axes`` where it has one, else all 0."""
    batch_axes = getattr(env, "batch_axes", None)
    return batch_axes(state) if batch_axes else jax.tree.map(lambda _: 0, state)
