"""The shield: the global agent behind a shield that simulates its favourite strikes in MJX
and vetoes those predicted to disturb an obstacle or to bring the target near the table's edge.

At every strike the global agent ranks its 16 strikes by Q-value, as it does alone. Its
``candidates`` best run from the current poses of the target and the obstacles in one batched MJX
rollout of the global task's tip model, each under ``physics_samples`` draws of friction and
masses from the training ranges (sizes and poses are known, the physics is not:
``prediction.drawn_physics``). A strike is *clear* where, under every draw, it can be made (in
reach, not onto an obstacle, physics that does not blow up), leaves the target's centre at least
``edge_margin`` inside the table's edge (the prediction errs by about a centimetre, and a target
predicted to stop at the rim falls off it often enough), and leaves every obstacle within
``threshold`` of where it stood when the episode began: the budget is the episode's, since
strikes that each nudge an obstacle a few millimetres add up to a collision. The agent's best
clear strike is played; the goal-seeking stays the agent's own, the shield only says no. Where
no candidate is clear (an obstacle already moved beyond the budget, or every candidate disturbs
or nears the edge), the playable candidates that keep the target inside the margin go first,
each group least disturbing first (the largest predicted obstacle move in this strike under any
draw), and the strikes not simulated follow in the agent's order for the evaluation's
executable fallback.

Unlike the MJX lookahead the shield follows no A* path and scores no progress: it changes the
agent's choice only where a collision or the edge is predicted. Its predictions are the tip model's, so they
err by the MJX-to-arm gap and by the drawn physics (docs/experiments.md); each decision records the
played strike's predicted target position, which the episode compares with the arm's.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.decision.config import EdgeGuardConfig, ShieldConfig
from mjx_strike.decision.prediction import StrikePredictor, obstacle_slots
from mjx_strike.envs.config import EnvConfig
from mjx_strike.scene.schema import ObjectDefaults, Scene


@functools.lru_cache(maxsize=4)
def _prediction(goal_threshold: float, edge_margin: float):
    """The strike predictor and the jitted prediction of the shields of one process with these
    settings, built once: every shield of them shares one compiled program."""
    predictor = StrikePredictor(goal_threshold)

    def predicted_strikes(actions, params, target, obstacles, start_obstacles, goal):
        """For the strikes ``actions`` [C] under the draws ``params`` (leading axis [K]): whether
        each can be made under every draw [C], its largest obstacle move under any draw [C], the
        largest distance it leaves an obstacle from ``start_obstacles`` [M, 3] under any draw [C],
        whether it keeps the target's centre ``edge_margin`` inside the table's edge under every
        draw [C], and the target's position after it averaged over the draws [C, 2]."""

        def one(params, action):
            data = predictor.place(params, target, obstacles)
            _, struck = predictor.strike(params, data, action, goal)
            present = params.obstacle_present
            moved = jnp.max(jnp.where(present, struck.score.obstacle_moved, 0.0))
            from_start = jnp.linalg.norm(struck.obstacles_after[:, :2] - start_obstacles[:, :2], axis=-1)
            from_start = jnp.max(jnp.where(present, from_start, 0.0))
            inside = jnp.all(jnp.abs(struck.target_after[:2]) <= TABLE_HALF_EXTENT - edge_margin)
            inside = inside & ~struck.score.out_of_bounds
            return struck.playable, moved, from_start, inside, struck.target_after[:2]

        per_draw = jax.vmap(lambda p: jax.vmap(lambda a: one(p, a))(actions))
        playable, moved, from_start, inside, xy = per_draw(params)  # [K, C] each, xy [K, C, 2]
        return (jnp.all(playable, 0), jnp.max(moved, 0), jnp.max(from_start, 0), jnp.all(inside, 0),
                jnp.mean(xy, 0))

    return predictor, jax.jit(predicted_strikes)


class _Simulating:
    """What the shield and the edge guard share: the strike predictor and the jitted prediction of
    their settings (``_prediction``), which worker processes rebuild from the constructor's
    arguments (``_ARGUMENTS``, read when pickled), and one prediction of candidate strikes."""

    _ARGUMENTS: tuple[str, ...] = ()

    def __getstate__(self) -> dict:
        return {name: getattr(self, name) for name in self._ARGUMENTS}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state)

    def _simulate(self, candidates, scene: Scene, target, obstacles, start_obstacles, goal, strike_number: int):
        """The prediction of the strikes ``candidates`` from the current poses, under this one's
        physics draws for the strike: (playable, moved, from_start, inside, xy) as NumPy."""
        return tuple(
            np.asarray(v)
            for v in self._predict(
                jnp.asarray(candidates, jnp.int32),
                self.predictor.physics_draws(scene, self.defaults, self.config.physics_samples, self.config.seed,
                                             strike_number),
                jnp.asarray(target, jnp.float32),
                jnp.asarray(obstacle_slots(obstacles)),
                jnp.asarray(obstacle_slots(start_obstacles)),
                jnp.asarray(goal, jnp.float32),
            )
        )


@dataclasses.dataclass(frozen=True)
class ShieldDecision:
    ranked: list[int]  # every strike, the one to play first
    vetoed: bool  # the agent's favourite was not ranked first
    clear: int  # candidates predicted clear
    predicted_xy: np.ndarray  # [2] where the first-ranked strike was predicted to leave the target
    seconds: float


class Shield(_Simulating):
    """The shield of one evaluation process around ``agent`` (a global policy that ranks its
    strikes, ``policies.QPolicy``): its strike predictor and jitted prediction, built once and
    reused for every scene (sizes, poses and goals are inputs). ``goal_threshold`` and
    ``defaults`` are the evaluation's."""

    _ARGUMENTS = ("agent", "config", "goal_threshold", "defaults")

    def __init__(self, agent, config: ShieldConfig = ShieldConfig(), goal_threshold: float = EnvConfig.goal_threshold,
                 defaults: ObjectDefaults = ObjectDefaults()):
        config.validate()
        if getattr(agent, "ranked_actions", None) is None:
            raise ValueError("the shield needs a global agent that ranks its strikes")
        self.agent = agent
        self.config = config
        self.goal_threshold = goal_threshold
        self.defaults = defaults
        self.predictor, self._predict = _prediction(goal_threshold, config.edge_margin)

    def decide(self, scene: Scene, obs, target, obstacles, start_obstacles, strike_number: int) -> ShieldDecision:
        """The strikes to play, best first, from the agent's observation ``obs``, the current
        poses (target [3], the scene's obstacles [K, 3]) and the obstacles' poses when the
        episode began [K, 3]."""
        began = time.perf_counter()
        ranked = list(self.agent.ranked_actions(obs))
        candidates = ranked[: self.config.candidates]
        playable, moved, from_start, inside, xy = self._simulate(candidates, scene, target, obstacles,
                                                                 start_obstacles, scene.goal, strike_number)
        clear = playable & inside & (from_start <= self.config.threshold)
        order = [i for i in range(len(candidates)) if clear[i]]
        # The rest: playable ones first, those that keep the target inside the margin first among
        # them, each group least disturbing first, ties in the agent's order.
        rest = sorted((i for i in range(len(candidates)) if not clear[i]),
                      key=lambda i: (not playable[i], not inside[i], float(moved[i]) if playable[i] else 0.0, i))
        order += rest
        played = [candidates[i] for i in order] + ranked[len(candidates):]
        return ShieldDecision(
            ranked=played,
            vetoed=played[0] != ranked[0],
            clear=int(clear.sum()),
            predicted_xy=np.asarray(xy[order[0]], float),
            seconds=time.perf_counter() - began,
        )


def shield_note(config: ShieldConfig) -> str:
    return (
        f"global RL + shield: the agent's {config.candidates} best strikes simulated under "
        f"{config.physics_samples} physics draw{'s' * (config.physics_samples > 1)} each, vetoed where one "
        f"leaves an obstacle more than {100 * config.threshold:g} cm from its start or the target's centre "
        f"within {100 * config.edge_margin:g} cm of the table's edge"
    )


def distance_to_edge(xy) -> float:
    """How far the point ``xy`` lies inside the table's nearest edge."""
    return float(TABLE_HALF_EXTENT - np.max(np.abs(np.asarray(xy[:2], float))))


class EdgeGuard(_Simulating):
    """The A* framework's striker (a low-level policy that ranks its strikes) checked near the
    table's edge by the shield's prediction (one compiled program for both, where their margins
    agree): while the target is within ``config.distance`` of the edge, the striker's
    ``config.candidates`` best strikes are simulated, and those predicted to be playable and to
    keep the target's centre ``config.edge_margin`` inside the edge go first: in the striker's
    order those that also keep every obstacle within ``config.threshold`` of its pose at the
    episode's start (the shield's budget), then the others least disturbing first. Away from the
    edge the striker strikes alone (the A* path keeps it off the obstacles there)."""

    _ARGUMENTS = ("striker", "config", "goal_threshold", "defaults")

    def __init__(self, striker, config: EdgeGuardConfig = EdgeGuardConfig(),
                 goal_threshold: float = EnvConfig.goal_threshold, defaults: ObjectDefaults = ObjectDefaults()):
        config.validate()
        if getattr(striker, "ranked_actions", None) is None:
            raise ValueError("the edge guard needs a striker that ranks its strikes")
        self.striker = striker
        self.config = config
        self.goal_threshold = goal_threshold
        self.defaults = defaults
        self.predictor, self._predict = _prediction(goal_threshold, config.edge_margin)

    def near_edge(self, target) -> bool:
        return distance_to_edge(target) < self.config.distance

    def decide(self, scene: Scene, obs, target, obstacles, start_obstacles, goal, strike_number: int) -> ShieldDecision:
        """The striker's strikes, best first, from its observation ``obs``, the current poses
        (target [3], the scene's obstacles [K, 3]), the obstacles' poses when the episode began
        [K, 3] and the goal it aims at [3]. ``clear`` counts the candidates that keep both the
        target inside and the obstacles within the budget."""
        began = time.perf_counter()
        ranked = list(self.striker.ranked_actions(obs))
        candidates = ranked[: self.config.candidates]
        playable, moved, from_start, inside, xy = self._simulate(candidates, scene, target, obstacles,
                                                                 start_obstacles, goal, strike_number)
        kept = playable & inside
        clear = kept & (from_start <= self.config.threshold)
        order = sorted(range(len(candidates)), key=lambda i: (
            not kept[i], not clear[i], float(moved[i]) if kept[i] and not clear[i] else 0.0, i))
        played = [candidates[i] for i in order] + ranked[len(candidates):]
        return ShieldDecision(ranked=played, vetoed=played[0] != ranked[0], clear=int(clear.sum()),
                              predicted_xy=np.asarray(xy[order[0]], float), seconds=time.perf_counter() - began)


class GuardedStriker:
    """The striker of one episode behind its :class:`EdgeGuard`, as a policy: it ranks its
    strikes from the episode's current poses and goal, and counts the guard's interventions."""

    def __init__(self, guard: EdgeGuard, episode):
        self.guard, self.episode = guard, episode
        self.vetoes = 0
        self.none_clear = 0

    def ranked_actions(self, obs) -> list[int]:
        env = self.episode.env
        target, obstacles = env.object_poses()
        if not self.guard.near_edge(target):
            return list(self.guard.striker.ranked_actions(obs))
        decision = self.guard.decide(self.episode.scene, obs, target, obstacles, self.episode.start_obstacles,
                                     env.goal, len(self.episode.strikes) + 1)
        self.vetoes += decision.vetoed
        self.none_clear += decision.clear == 0
        return decision.ranked

    def __call__(self, obs) -> int:
        return self.ranked_actions(obs)[0]
