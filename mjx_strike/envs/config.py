"""The settings of the MJX environment and of its plain-MuJoCo twin: :class:`EnvConfig`.

This module imports neither MuJoCo nor MJX, so that command lines can build their flags from it
(``mjx_strike.flags``) before MuJoCo is imported.
"""

from __future__ import annotations

import dataclasses

from mjx_strike import flags
from mjx_strike.core import strike as strike_lib
from mjx_strike.core.shapes import TABLE_HALF_EXTENT, ShapeKind, bounding_radius
from mjx_strike.core.tasks import LOWLEVEL, TASKS
from mjx_strike.scene.schema import TARGET_SIZE_RANGES
from mjx_strike.sim.options import DEFAULT_WARP_GRAPH_MODE, IMPLS, INTEGRATORS, WARP_GRAPH_MODES

# What strikes in the MJX environment (``envs.drives``): "tip", the reduced model's light sphere
# on slide servos; "arm", the whole UR5 on its joint servos, as the plain-MuJoCo twin simulates it.
ROBOTS = ("tip", "arm")

# How plain MuJoCo models a cylindrical obstacle: its cylinder geom, or the 16-sided prism that
# MJX-JAX must use (it cannot collide boxes with cylinders).
CYLINDER_GEOMS = ("primitive", "prism")


def _ordered_range(value) -> str | None:
    low, high = value
    return None if 0 < low <= high else "must satisfy 0 < low <= high"


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Settings of the environment. Lengths in metres; rewards per unit given below.

    GDR is the decrease of the target's distance to the goal, scaled by ``distance_reward_scale``
    (100: rewards in centimetres, so that a 4 cm strike is worth about as much as 4 % of the goal
    reward). The collision penalty is the summed obstacle displacement over the strike times
    ``collision_penalty_scale`` (a penalty: subtracted), plus ``obstacle_moved_penalty`` for each
    obstacle the strike moved further than ``obstacle_moved_threshold`` (0: off). Friction and
    masses are drawn per environment at reset from their ranges; the policy never observes them.
    """

    task: str = flags.option(LOWLEVEL, "the task", choices=TASKS, cli=False)
    goal_threshold: float = flags.option(0.05, "goal reached within this distance (m)", check=flags.positive,
                                         cli=False)
    max_strikes: int = flags.option(15, "strike limit of an episode", check=flags.positive_integer)
    distance_reward_scale: float = 100.0
    goal_reward: float = 100.0
    out_of_bounds_penalty: float = flags.option(
        100.0, "reward lost by a strike that puts the target off the table (the paper's 100)", check=flags.non_negative
    )
    collision_penalty_scale: float = flags.option(
        100.0, "global agent: reward lost per metre the obstacles move in a strike", flag="collision-penalty",
        check=flags.non_negative,
    )
    obstacle_moved_penalty: float = flags.option(
        0.0, "global agent: reward lost for each obstacle a strike moves further than --obstacle-moved-threshold",
        check=flags.non_negative,
    )
    obstacle_moved_threshold: float = flags.option(
        0.005, "metres; see --obstacle-moved-penalty", check=flags.positive
    )
    end_on_collision: bool = flags.option(
        False, "global agent: an episode ends, as a failure, once an obstacle stands more than the collision-free "
        "threshold from where it started (the shield's rule); that strike pays --collision-end-penalty", switch=True,
    )
    collision_end_penalty: float = flags.option(
        100.0, "reward lost by the strike that ends an episode under --end-on-collision", check=flags.non_negative
    )
    lowlevel_goal_range: float = 0.15
    friction_range: tuple[float, float] = flags.option((0.5, 1.1), "friction drawn at reset", check=_ordered_range,
                                                       cli=False)
    target_mass_range: tuple[float, float] = flags.option((0.1, 0.4), "target mass drawn at reset (kg)",
                                                          check=_ordered_range, cli=False)
    obstacle_mass_range: tuple[float, float] = flags.option((0.05, 0.2), "obstacle masses drawn at reset (kg)",
                                                            check=_ordered_range, cli=False)
    # Targets start with their bounding circle this far inside the table edge so that a first
    # strike cannot push them off. Planned paths run nearer the edge; 0 trains the striker there.
    start_margin: float = flags.option(
        0.05, "metres inside the table edge within which no episode's target starts (its bounding circle)"
    )
    # Global task: layouts whose first obstacle blocks the straight path to a goal 0.25-0.4 m away
    # are placed as the evaluation's generated scenes place theirs (core.layouts); the other
    # layouts draw goal and obstacles uniformly over the table.
    blocked_fraction: float = flags.option(
        0.0, "global agent: fraction of training layouts whose first obstacle blocks the straight path to the goal",
        check=flags.unit_interval,
    )
    render_heightmap: bool = True
    impl: str = flags.option(
        "jax", "MJX physics implementation: 'jax' (any device) or 'warp' (MuJoCo Warp, an optional install)",
        choices=IMPLS,
    )
    warp_graph_mode: str = flags.option(
        DEFAULT_WARP_GRAPH_MODE, "with --impl warp on a GPU, how its step runs as a CUDA graph (sim.options)",
        choices=WARP_GRAPH_MODES,
    )
    robot: str = flags.option(
        "tip", "what strikes: 'tip' (a light sphere on slide servos) or 'arm' (the whole UR5, as evaluation "
        "simulates it)", choices=ROBOTS,
    )
    integrator: str = flags.option(
        "implicitfast", "physics integrator: 'implicitfast' (the twin's) or 'euler' (MJX-JAX and MuJoCo Warp step "
        "alike; keeps Warp's landings finite)", choices=INTEGRATORS,
    )
    strike: strike_lib.StrikeConfig = strike_lib.StrikeConfig()

    def validate(self) -> None:
        """ValueError naming the first impossible setting."""
        flags.check(self)
        longest = TARGET_SIZE_RANGES["length"][1]
        room = TABLE_HALF_EXTENT - float(bounding_radius(ShapeKind.BOX, [longest, longest, 0.0]))
        if not 0.0 <= self.start_margin < room:
            raise ValueError(
                f"EnvConfig.start_margin must be in [0, {room:.3f}) m so that the largest target fits "
                f"inside it, got {self.start_margin}"
            )
        if self.task == LOWLEVEL and self.end_on_collision:
            raise ValueError("EnvConfig.end_on_collision is for the global task; the low-level one has no obstacles")
        if self.task == LOWLEVEL and self.blocked_fraction > 0:
            raise ValueError("EnvConfig.blocked_fraction is for the global task; the low-level one has no obstacles")
        self.strike.validate()
