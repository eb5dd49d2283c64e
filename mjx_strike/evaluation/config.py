"""How an evaluation's episodes are run: :class:`EvaluationConfig`, and what a frame hook is.

This module imports neither MuJoCo nor MJX: the command lines build their flags from it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from mjx_strike import flags
from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.decision.config import EdgeGuardConfig, LookaheadConfig, PlannerConfig, ShieldConfig
from mjx_strike.envs.config import CYLINDER_GEOMS, EnvConfig
from mjx_strike.scene.replicas import Perturbation
from mjx_strike.scene.schema import ObjectDefaults

# Called with (model, data) as an episode's physics runs (videos, the viewer's replays).
FrameHook = Callable[[Any, Any], None]


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """How episodes are run. Lengths in metres.

    ``strikes_per_waypoint`` is the authors' limit; ``global_max_strikes`` gives the agents that
    strike straight for the goal about 2.5 times the strikes of a straight push along the table's
    diagonal. ``waypoint_threshold``: how close the target must come to an intermediate waypoint
    before the striker aims at the next one (None: ``goal_threshold``, as the authors did).
    ``executable_fallback``: a policy that ranks its strikes plays its best executable one
    (``episodes.Episode.choose``). ``disturbance_threshold``: an episode in which an obstacle
    moved further than this is disturbed, and its success not collision-free. ``perturbation``:
    how far replicas of a scene depart from it (``mjx_strike.scene.replicas``). ``cylinders``: how
    the twin models cylindrical obstacles (``envs.mujoco_twin``). ``planner``,
    ``lookahead``, ``shield`` and ``edge_guard`` are the decision makers' settings
    (``decision.config``).
    """

    goal_threshold: float = EnvConfig.goal_threshold
    waypoint_threshold: float | None = flags.option(
        None, "how close the target must come to an intermediate waypoint before the striker aims at the next "
        "(None: the goal threshold, as the authors did)", metavar="METRES", check=flags.optional(flags.positive),
    )
    strikes_per_waypoint: int = 20
    global_max_strikes: int = 40
    planner: PlannerConfig = flags.nested(PlannerConfig(), prefix="planner-")
    path_samples_per_strike: int = 8
    executable_fallback: bool = True
    disturbance_threshold: float = flags.option(
        COLLISION_FREE_THRESHOLD, "an obstacle moved further than this makes a success not collision-free",
        metavar="METRES", check=flags.positive,
    )
    defaults: ObjectDefaults = ObjectDefaults()
    cylinders: str = flags.option(
        "primitive", "how the twin models cylindrical obstacles: MuJoCo's cylinder geom, or the 16-sided prism "
        "MJX-JAX trains on", choices=CYLINDER_GEOMS,
    )
    perturbation: Perturbation = Perturbation()
    lookahead: LookaheadConfig = flags.nested(LookaheadConfig(), prefix="lookahead-")
    shield: ShieldConfig = flags.nested(ShieldConfig(), prefix="shield-")
    edge_guard: EdgeGuardConfig = flags.nested(EdgeGuardConfig(), prefix="edge-guard-")

    def validate(self) -> None:
        """ValueError naming the first impossible setting."""
        flags.check(self)
        self.lookahead.validate()
        self.shield.validate()
        self.edge_guard.validate()

    def reach_threshold(self, final: bool) -> float:
        """How close to a waypoint (the goal where ``final``) the target must come."""
        if final or self.waypoint_threshold is None:
            return self.goal_threshold
        return self.waypoint_threshold

    @property
    def striker_aim(self) -> float:
        """How far ahead along a path the striker aims at most: an intermediate waypoint's reach
        plus one planner step."""
        return self.reach_threshold(final=False) + self.planner.step

    def env_config(self, task: str) -> EnvConfig:
        """The plain-MuJoCo twin's settings for ``task``'s observation and reward."""
        return EnvConfig(task=task, goal_threshold=self.goal_threshold)
