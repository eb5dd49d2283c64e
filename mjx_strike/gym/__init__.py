"""Gymnasium environments: the plain-MuJoCo twin one scene at a time, and the MJX batch as one
vector environment.

``import mjx_strike.gym`` registers

* ``mjx_strike/StrikeLowLevel-v0``: push the box to a goal up to 15 cm away on an empty table;
  observations are the agents' 6-vector (x, y, yaw of the target, then of the goal);
* ``mjx_strike/StrikeGlobal-v0``: reach a goal across the table past two obstacles; observations
  are the global agent's dict (the vector, the objects' kinds, poses and sizes, the height map).

``gymnasium.make(ID)`` gives :class:`~mjx_strike.gym.twin.StrikeGymEnv`: the whole UR5 arm in plain
MuJoCo, one strike a step, on the CPU. Actions are the 16 strikes (``Discrete(16)``).
``reset(seed=...)`` draws a scene from the distribution the MJX environment trains on (sizes,
masses, friction, layout; the same sampling code), or takes one from ``scene=`` (a
:class:`~mjx_strike.scene.schema.Scene`, a list of them, or a scene file; one is drawn per reset,
or named with ``options={"scene": name}``). ``terminated`` marks the goal reached or the target off
the table, ``truncated`` the strike limit, as in the MJX environment; ``info`` holds ``success``,
``out_of_bounds``, ``goal_distance``, the per-obstacle ``obstacle_displacement`` (m),
``executed`` and ``status`` (why a strike was not executed). ``render_mode="rgb_array"`` renders
the side camera offscreen (an OpenGL backend is needed: set ``MUJOCO_GL`` to ``egl`` or ``osmesa``
before MuJoCo is imported on a machine without a display).

``gymnasium.make_vec(ID, num_envs=N)`` gives :class:`~mjx_strike.gym.vector.StrikeVectorEnv`: N
MJX environments stepped together on whatever device JAX has (the tip model, as training runs),
observations kept on the device. ``vectorization_mode="sync"`` or ``"async"`` gives Gymnasium's
own vectors over the twin instead.

Needs the gym extra: ``pip install -e ".[gym]"``.
"""

try:
    import gymnasium
except ImportError as error:  # pragma: no cover - exercised only without the extra
    raise ImportError('mjx_strike.gym needs Gymnasium: pip install -e ".[gym]"') from error

from mjx_strike.core.tasks import GLOBAL, LOWLEVEL
from mjx_strike.gym.twin import StrikeGymEnv, observation_space
from mjx_strike.gym.vector import StrikeVectorEnv

ENV_IDS = {LOWLEVEL: "mjx_strike/StrikeLowLevel-v0", GLOBAL: "mjx_strike/StrikeGlobal-v0"}

__all__ = ["ENV_IDS", "StrikeGymEnv", "StrikeVectorEnv", "observation_space"]

for _task, _env_id in ENV_IDS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(
            id=_env_id,
            entry_point="mjx_strike.gym.twin:StrikeGymEnv",
            vector_entry_point="mjx_strike.gym.vector:StrikeVectorEnv",
            kwargs={"task": _task},
        )
