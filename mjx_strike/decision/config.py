"""The settings of the decision makers: the A* planner, the MJX lookahead, the shield and the
A* striker's edge guard.

Each field with a flag carries its help text and rule (``mjx_strike.flags``), so that the command
lines generate their flags from here. This module imports neither MuJoCo nor JAX.
"""

from __future__ import annotations

import dataclasses

from mjx_strike import flags
from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.core.strike import NUM_ACTIONS

# How far inside the table's edge a strike must be predicted to leave the target's centre, for the
# shield and the edge guard: the prediction errs by about a centimetre, and a target predicted to
# stop at the rim falls off it often enough.
EDGE_MARGIN = 0.03

def strike_count(value) -> str | None:
    """The rule of a number of the 16 strikes to simulate."""
    return None if 1 <= value <= NUM_ACTIONS else f"must be in [1, {NUM_ACTIONS}]"


# Who picks the lookahead's first strikes when it simulates fewer than all: a rule on their push
# direction, or the learned low-level striker.
LOOKAHEAD_PROPOSERS = ("direction", "striker")


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """How A* plans the target's path (``decision.astar``). Lengths in metres.

    Nodes are ``step`` apart and stay ``margin`` inside the table edge, so that waypoints keep the
    target's centre off the rim. The cost departs from the paper's in two settings, chosen with
    the shipped low-level striker: ``clearance`` is added to every collision radius, room for the
    striker's tracking error (a waypoint counts as reached within 5 cm of it, so executed paths
    stray closer to the obstacles than planned ones); ``collision_weight`` weighs the collision
    cost against path length, and at 10 the planner leaves the collision radii wherever a detour
    exists instead of trading a centimetre of penetration for a centimetre of path. The paper's
    planner is ``clearance=0, collision_weight=1``.
    """

    step: float = 0.05
    margin: float = flags.option(0.04, "how far inside the table edge the planned path stays", metavar="METRES",
                                 check=flags.below(TABLE_HALF_EXTENT))
    collision_weight: float = flags.option(10.0, "planner's collision cost against path length (paper 1)",
                                           flag="collision-weight", check=flags.non_negative)
    clearance: float = flags.option(0.015, "added to every collision radius of the planner (the paper's is 0)",
                                    metavar="METRES", check=flags.non_negative)


def _depth(value) -> str | None:
    return None if value in (1, 2) else "must be 1 or 2"


@dataclasses.dataclass(frozen=True)
class LookaheadConfig:
    """How the MJX lookahead searches (``decision.lookahead``). ``depth`` strikes per candidate
    sequence (16 ** depth sequences), each under ``physics_samples`` draws of friction and
    masses; ``seed`` makes the draws (and so every decision) repeat. ``proposer`` picks the
    ``candidates`` first strikes. The penalties score a simulated strike as the environment's
    rule does (per metre of summed obstacle displacement, and per obstacle moved beyond the
    threshold)."""

    depth: int = flags.option(1, "strikes per candidate sequence: 16 or 256 sequences", choices=(1, 2))
    physics_samples: int = flags.option(1, "physics draws (friction, masses) each sequence runs under",
                                        flag="lookahead-samples", metavar="K", check=flags.positive_integer)
    candidates: int = flags.option(
        NUM_ACTIONS, f"first strikes simulated: all {NUM_ACTIONS}, or C proposed by --lookahead-proposer", metavar="C",
        check=strike_count,
    )
    proposer: str = flags.option(
        "direction", "who proposes fewer than 16 first strikes: 'direction', those pushing closest along the A* path; "
        "'striker', the low-level striker's (--lowlevel-checkpoint) top-ranked towards the path ahead",
        choices=LOOKAHEAD_PROPOSERS,
    )
    collision_penalty: float = 1000.0
    obstacle_moved_penalty: float = 50.0
    obstacle_moved_threshold: float = 0.005
    stalled_disturbance_weight: float = flags.option(
        1.0, "where no sequence scores above zero, charge obstacle disturbance at W of its cost (1: never relax; "
        "0: follow the A* path through the obstacle)", flag="lookahead-stalled-weight", metavar="W",
        check=flags.unit_interval,
    )
    detour_when_stalled: bool = flags.option(
        False, "at an episode's first stalled decision, follow for the rest of it an A* path from the poses of "
        "that moment under the default planner cost, which keeps clear of the obstacles", flag="lookahead-detour",
        switch=True,
    )
    seed: int = flags.option(0, "seed of the physics draws")

    def validate(self) -> None:
        flags.check(self)
        if self.proposer == "striker" and self.candidates == NUM_ACTIONS:
            raise ValueError(
                f"lookahead proposer 'striker' chooses fewer than all {NUM_ACTIONS} first strikes: "
                f"set the candidates (--lookahead-candidates) below {NUM_ACTIONS}"
            )

    @property
    def sequences(self) -> int:
        return self.candidates * NUM_ACTIONS ** (self.depth - 1)


@dataclasses.dataclass(frozen=True)
class ShieldConfig:
    """How the shield checks the agent's strikes (``decision.shield``): its ``candidates`` best
    each under ``physics_samples`` draws (``seed`` makes them repeat); a strike predicted, under
    any draw, to leave an obstacle further than ``threshold`` from its pose at the episode's start
    or the target's centre within ``edge_margin`` of the table's edge is vetoed. The default
    threshold is half the distance that makes a success not collision-free, room for the
    prediction's error; the default margin keeps every goal of the shipped and generated scenes
    (at most 0.17 m from the table's centre) reachable."""

    candidates: int = flags.option(
        4, "the agent's best strikes simulated before each strike", metavar="C",
        check=strike_count,
    )
    physics_samples: int = flags.option(1, "physics draws (friction, masses) each strike is simulated under; the "
                                        "worst counts", flag="shield-samples", metavar="K",
                                        check=flags.positive_integer)
    threshold: float = flags.option(
        COLLISION_FREE_THRESHOLD / 2, "a strike predicted to leave an obstacle further than this from where it "
        "stood at the episode's start is vetoed", metavar="METRES", check=flags.positive,
    )
    edge_margin: float = flags.option(
        EDGE_MARGIN, "a strike predicted to leave the target's centre closer than this to the table's edge is vetoed",
        metavar="METRES", check=flags.below(TABLE_HALF_EXTENT),
    )
    seed: int = flags.option(0, "seed of the physics draws")

    def validate(self) -> None:
        flags.check(self)


@dataclasses.dataclass(frozen=True)
class EdgeGuardConfig:
    """How the A* framework checks its striker near the table's edge (``decision.shield.EdgeGuard``),
    when ``enabled``: while the target's centre is within ``distance`` of the edge, the striker's
    ``candidates`` best strikes are simulated under ``physics_samples`` draws (``seed`` makes them
    repeat), and its best one predicted under every draw to keep the target's centre
    ``edge_margin`` inside the edge and every obstacle within ``threshold`` of its pose at the
    episode's start (the shield's budget) is played."""

    enabled: bool = flags.option(False, "check the striker's strikes near the table's edge in MJX", flag="edge-guard",
                                 switch=True)
    distance: float = flags.option(
        0.10, "the guard checks strikes while the target's centre is closer than this to the table's edge",
        metavar="METRES", check=flags.below(TABLE_HALF_EXTENT),
    )
    candidates: int = flags.option(
        4, "the striker's best strikes simulated before a strike near the edge", metavar="C",
        check=strike_count,
    )
    physics_samples: int = flags.option(1, "physics draws (friction, masses) each strike is simulated under; the "
                                        "worst counts", flag="edge-guard-samples", metavar="K",
                                        check=flags.positive_integer)
    edge_margin: float = flags.option(
        EDGE_MARGIN, "a strike predicted to leave the target's centre closer than this to the table's edge is "
        "replaced by the striker's next best", metavar="METRES", check=flags.below(TABLE_HALF_EXTENT),
    )
    threshold: float = flags.option(
        ShieldConfig.threshold, "among the strikes that keep the target inside, those predicted to leave an "
        "obstacle further than this from where it stood at the episode's start go after the others",
        flag="edge-guard-threshold", metavar="METRES", check=flags.positive,
    )
    seed: int = flags.option(0, "seed of the physics draws")

    def validate(self) -> None:
        flags.check(self)
