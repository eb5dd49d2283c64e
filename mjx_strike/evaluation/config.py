"""How an evaluation's episodes are run (``EvaluationConfig``), and what a policy and a frame hook
are."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.envs.strike_env import EnvConfig
from mjx_strike.scene.replicas import Perturbation
from mjx_strike.scene.schema import ObjectDefaults

# The command-line flags of the settings that have one under another name.
_FLAGS = {"planner_collision_weight": "collision_weight"}

Policy = Callable[[Any], int]
FrameHook = Callable[[Any, Any], None]


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """How episodes are run. Lengths in metres.

    ``strikes_per_waypoint`` is the authors' limit; ``global_max_strikes`` gives the global agent
    about 2.5 times the strikes of a straight push along the table's diagonal. The planner's nodes
    stay ``planner_margin`` inside the table edge so that waypoints keep the target's centre off
    the rim.

    The planner's cost departs from the paper's in two settings, chosen with the shipped low-level
    striker (README, results): ``planner_clearance`` is added to every collision radius, room for
    the striker's tracking error (a waypoint counts as reached within 5 cm of it, so executed
    paths stray closer to the obstacles than planned ones); ``planner_collision_weight`` weighs
    the collision cost against path length, and at 10 the planner leaves the collision radii
    wherever a detour exists instead of trading a centimetre of penetration for a centimetre of
    path. The paper's planner is ``planner_clearance=0``,
    ``planner_collision_weight=1`` (``evaluate.py --planner-clearance 0 --collision-weight 1``).
    ``executable_fallback``: a policy that ranks its strikes plays its best executable one
    (see ``_Episode.choose``). ``disturbance_threshold``: an episode in which an obstacle moved
    further than this is disturbed, and its success not collision-free. ``perturbation``: how
    far replicas of a scene depart from it (``mjx_strike.scene.replicas``).
    """

    goal_threshold: float = 0.05
    # How close the target must come to an intermediate waypoint before the striker aims at the
    # next one (the goal itself takes goal_threshold); None: goal_threshold, as the authors did.
    waypoint_threshold: float | None = None
    strikes_per_waypoint: int = 20
    global_max_strikes: int = 40
    planner_step: float = 0.05
    planner_margin: float = 0.04
    planner_collision_weight: float = 10.0
    planner_clearance: float = 0.015
    path_samples_per_strike: int = 8
    executable_fallback: bool = True
    disturbance_threshold: float = COLLISION_FREE_THRESHOLD
    defaults: ObjectDefaults = ObjectDefaults()
    perturbation: Perturbation = Perturbation()

    def with_flags(self, **values) -> EvaluationConfig:
        """This config with each value given (not None) set; ValueError, naming the command-line
        flag, for a collision weight, clearance or planner margin that is not a finite number >= 0
        (the margin also below the table's half-width) or a disturbance or waypoint threshold that
        is not one > 0."""
        for field, value in values.items():
            if value is None:
                continue
            flag = _FLAGS.get(field, field).replace("_", "-")
            positive = field in ("disturbance_threshold", "waypoint_threshold")
            if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
                raise ValueError(f"--{flag} must be a finite number {'> 0' if positive else '>= 0'}, got {value}")
            if field == "planner_margin" and value >= TABLE_HALF_EXTENT:
                raise ValueError(
                    f"--{flag} must be less than the table's half-width {TABLE_HALF_EXTENT} m, got {value}"
                )
        return dataclasses.replace(self, **{field: v for field, v in values.items() if v is not None})

    def reach_threshold(self, final: bool) -> float:
        """How close to a waypoint (the goal where ``final``) the target must come."""
        if final or self.waypoint_threshold is None:
            return self.goal_threshold
        return self.waypoint_threshold

    def env_config(self, task: str) -> EnvConfig:
        return EnvConfig(task=task, goal_threshold=self.goal_threshold)
