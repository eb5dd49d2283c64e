"""``envs.wrappers`` on a toy environment (no physics): what auto-reset keeps and what it renews."""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_strike.envs.wrappers import AutoReset, Batched


@struct.dataclass
class ToyState:
    data: jax.Array
    params: jax.Array
    goal: jax.Array
    obs: jax.Array
    final_obs: jax.Array
    reward: jax.Array
    done: jax.Array
    info: dict


class Counter:
    """``data`` counts up by the action; the episode ends when it reaches 3; each strike earns
    ``data``. A fresh episode starts at data 0 with ``params`` 7."""

    episode_info = ("strikes", "episode_return")

    def reset(self, key):
        zero = jnp.zeros(())
        return ToyState(
            data=zero, params=jnp.full((), 7.0), goal=jnp.full((), 3.0), obs=zero, final_obs=zero,
            reward=zero, done=jnp.zeros((), bool),
            info={"key": key, "strikes": jnp.zeros((), jnp.int32), "episode_return": zero},
        )

    def step(self, state, action):
        data = state.data + action
        reward = data
        return state.replace(
            data=data, params=state.params + 1.0, obs=data, final_obs=data, reward=reward, done=data >= 3,
            info={**state.info, "strikes": state.info["strikes"] + 1,
                  "episode_return": state.info["episode_return"] + reward},
        )


def test_auto_reset_renews_a_finished_episode_and_keeps_the_step_outputs():
    env = Batched(AutoReset(Counter()))
    state = env.reset(jax.random.split(jax.random.PRNGKey(0), 2))
    state = env.step(state, jnp.array([1.0, 2.0]))  # returns 1 and 2, neither done
    np.testing.assert_allclose(state.info["episode_return"], [1.0, 2.0])
    state = env.step(state, jnp.array([1.0, 2.0]))  # env 0 at 2 (return 3); env 1 at 4: done
    np.testing.assert_array_equal(state.done, [False, True])
    np.testing.assert_allclose(state.reward, [2.0, 4.0])  # the finishing strike's reward is kept
    np.testing.assert_allclose(state.final_obs, [2.0, 4.0])  # and where it really went
    # The finished environment starts afresh: physics, parameters, observation, counters.
    np.testing.assert_allclose(state.data, [2.0, 0.0])
    np.testing.assert_allclose(state.params, [9.0, 7.0])
    np.testing.assert_allclose(state.obs, [2.0, 0.0])
    np.testing.assert_array_equal(state.info["strikes"], [2, 0])
    np.testing.assert_allclose(state.info["episode_return"], [3.0, 0.0])
    # Its next episode's return counts from zero.
    state = env.step(state, jnp.array([0.0, 1.0]))
    np.testing.assert_allclose(state.info["episode_return"], [5.0, 1.0])
