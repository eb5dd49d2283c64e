"""``mjx_lookahead``: a planner that simulates its candidate strikes in batched MJX before making one.

At every strike, from the current poses of the target and the obstacles (sizes known from the
scene; friction and masses unknown, so drawn ``physics_samples`` times from the training ranges),
every sequence of ``depth`` strikes runs under every physics sample in one batched MJX rollout of
the global task's tip model: ``candidates`` first strikes (all 16 by default; otherwise those
proposed by ``proposer``, below) followed by every strike. Each simulated strike is scored by the
environment's own rule (``rules.strike_outcome``: the goal bonus, the out-of-bounds penalty, and
the obstacle penalties ``collision_penalty`` per metre and ``obstacle_moved_penalty`` per obstacle
moved beyond its threshold), with the distance term measured along a guide instead of straight
to the goal: the A* path of the scene (``planner.plan_path``, planned once per episode), so that progress
around an obstacle counts as progress. A sequence scores the sum of
its strikes' rewards (nothing after the goal is reached or the target has left the table),
averaged over the physics samples; the planner plays the first strike of the best sequence, and
ranks the first strikes by their best sequence for the evaluation's executable fallback.

Where the guide runs into an obstacle (A* with the paper's cost plans through collision radii),
every strike along it disturbs the obstacle, and a planner that will not pay for that retreats
and returns until the strikes run out. So where no sequence scores above zero, the decision is
*stalled*: the sequences are ranked again with their disturbance charged at
``stalled_disturbance_weight`` of its cost (1 by default: never relax; 0: follow the guide
through, as the A* striker would). With ``detour_when_stalled`` the episode's first stalled
decision instead switches the guide, for the rest of the episode, to a detour: the A* path from
the poses of that moment under the project's default planner cost (collision radii widened and
collisions weighed 10 times, ``EvaluationConfig``), which leaves the radii wherever it can; the
decision is then made again along it.

Fewer than 16 first strikes are proposed by ``proposer``: "direction" takes those pushing closest
to the direction from the target to the guide one push ahead; "striker" asks the learned low-level
striker (the A* framework's) for its top-ranked strikes towards the guide point as far ahead as the
A* framework's striker aims at most (its waypoint threshold plus one planner step), so that the
search chooses among the striker's strikes the one whose simulated outcome keeps to the path.

The tip model stands in for the arm that executes the strike, so its prediction errs by the
MJX-to-arm gap (README, parity); each decision records the best sequence's predicted first-strike
target position, which the episode compares with what the arm then did.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_strike.core import rules
from mjx_strike.core.strike import NUM_ACTIONS
from mjx_strike.core.tasks import GLOBAL, LOWLEVEL
from mjx_strike.envs.mujoco_twin import scene_to_params
from mjx_strike.envs.observation import observe
from mjx_strike.envs.strike_env import EnvConfig, StrikeTask
from mjx_strike.evaluation import astar
from mjx_strike.evaluation.config import EvaluationConfig, Policy
from mjx_strike.evaluation.frameworks import LOOKAHEAD_PROPOSERS
from mjx_strike.evaluation.planner import plan_path
from mjx_strike.scene.schema import Scene
from mjx_strike.sim import model as model_lib

# The guide polyline is padded to a fixed number of points, so that one shape is ever compiled.
GUIDE_POINTS = 64


@dataclasses.dataclass(frozen=True)
class LookaheadConfig:
    """How the planner searches. ``depth`` strikes per candidate sequence (16 ** depth sequences),
    each under ``physics_samples`` draws of friction and masses; ``seed`` makes the draws (and so
    every decision) repeat. ``proposer`` picks the ``candidates`` first strikes (module
    docstring). The penalties score a simulated strike as the environment's rule does (per metre
    of summed obstacle displacement, and per obstacle moved beyond the threshold)."""

    depth: int = 1
    physics_samples: int = 1
    candidates: int = NUM_ACTIONS
    proposer: str = "direction"
    collision_penalty: float = 1000.0
    obstacle_moved_penalty: float = 50.0
    obstacle_moved_threshold: float = 0.005
    stalled_disturbance_weight: float = 1.0
    detour_when_stalled: bool = False
    seed: int = 0

    def validate(self) -> None:
        if self.depth not in (1, 2):
            raise ValueError(f"lookahead depth must be 1 or 2, got {self.depth}")
        if self.physics_samples < 1:
            raise ValueError(f"lookahead physics_samples must be >= 1, got {self.physics_samples}")
        if not 1 <= self.candidates <= NUM_ACTIONS:
            raise ValueError(f"lookahead candidates must be in [1, {NUM_ACTIONS}], got {self.candidates}")
        if self.proposer not in LOOKAHEAD_PROPOSERS:
            raise ValueError(
                f"lookahead proposer must be one of {', '.join(LOOKAHEAD_PROPOSERS)}, got {self.proposer!r}"
            )
        if self.proposer == "striker" and self.candidates == NUM_ACTIONS:
            raise ValueError(
                f"lookahead proposer 'striker' chooses fewer than all {NUM_ACTIONS} first strikes: "
                f"set the candidates (--lookahead-candidates) below {NUM_ACTIONS}"
            )
        if not 0.0 <= self.stalled_disturbance_weight <= 1.0:
            raise ValueError(
                f"lookahead stalled_disturbance_weight must be in [0, 1], got {self.stalled_disturbance_weight}"
            )

    @property
    def sequences(self) -> int:
        return self.candidates * NUM_ACTIONS ** (self.depth - 1)


def _guide_cost_to_go(points, guide, lengths):
    """Cost to go [...] from points [..., 2] along the guide polyline [P, 2] (segment lengths
    [P - 1]): the distance to the nearest point of the guide plus the guide's length after it.
    (The smallest such sum over all segments would be no guide at all: by the triangle
    inequality it is the straight distance to the guide's end.)"""
    start, end = guide[:-1], guide[1:]
    direction = end - start
    squared = jnp.maximum(jnp.sum(direction**2, -1), 1e-12)
    offsets = points[..., None, :] - start
    fraction = jnp.clip(jnp.sum(offsets * direction, -1) / squared, 0.0, 1.0)
    nearest = start + fraction[..., None] * direction
    across = jnp.linalg.norm(points[..., None, :] - nearest, axis=-1)
    after = jnp.cumsum(lengths[::-1])[::-1] - lengths  # length of the segments after each one
    left = (1.0 - fraction) * lengths + after
    segment = jnp.argmin(across, axis=-1)
    pick = lambda values: jnp.take_along_axis(values, segment[..., None], -1)[..., 0]
    return pick(left) + pick(across)


class Lookahead:
    """The planner of one evaluation process: its MJX task and jitted rollout, built once and
    reused for every scene (sizes, poses and goals are inputs). ``striker``: the low-level policy
    that proposes the first strikes where ``config.proposer`` is "striker" (one that ranks its
    strikes, ``policies.QPolicy``)."""

    def __init__(
        self,
        config: LookaheadConfig = LookaheadConfig(),
        evaluation: EvaluationConfig = EvaluationConfig(),
        striker: Policy | None = None,
    ):
        config.validate()
        if config.proposer == "striker" and getattr(striker, "ranked_actions", None) is None:
            raise ValueError("the lookahead's proposer 'striker' needs a low-level striker that ranks its strikes")
        self.config = config
        self.evaluation = evaluation
        self.striker = striker
        self.env_config = EnvConfig(
            task=GLOBAL,
            goal_threshold=evaluation.goal_threshold,
            render_heightmap=False,
            collision_penalty_scale=config.collision_penalty,
            obstacle_moved_penalty=config.obstacle_moved_penalty,
            obstacle_moved_threshold=config.obstacle_moved_threshold,
            # The guide replaces the straight-line distance term (see the module docstring).
            distance_reward_scale=0.0,
        )
        self.task = StrikeTask(self.env_config)
        self._scores = jax.jit(self._sequence_scores)

    def __getstate__(self) -> dict:
        # For worker processes: the settings and the striker travel, the task and the jitted rollout
        # are rebuilt.
        return {"config": self.config, "evaluation": self.evaluation, "striker": self.striker}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["config"], state["evaluation"], state["striker"])

    # ------------------------------------------------------------------------------ rollout
    def _sequence_scores(self, sequences, params, target, obstacles, goal, guide, lengths):
        """Scores [S] of the sequences [S, depth] averaged over the physics samples (``params``
        carry a leading [K] axis), the part of them that the obstacle penalties took [S], and each
        sequence's predicted target position after its first strike, averaged likewise [S, 2]."""
        task = self.task
        # Progress along the guide earns what progress towards the goal earns in training.
        scale = EnvConfig.distance_reward_scale

        def one(params, actions):
            data = task.place(params, target, obstacles)
            score = jnp.zeros(())
            disturbance = jnp.zeros(())
            alive = jnp.ones((), bool)
            first_xy = target[:2]
            for step in range(actions.shape[0]):
                before_target, before_obstacles = task.object_poses(data)
                data, plan, blocked = task.run_strike(params, data, actions[step])
                after_target, after_obstacles = task.object_poses(data)
                outcome = rules.strike_outcome(
                    self.env_config, before_target, after_target, data.qpos[task.index.target_qpos + 2],
                    before_obstacles, after_obstacles, goal,
                )
                progress = _guide_cost_to_go(before_target[:2], guide, lengths) - _guide_cost_to_go(
                    after_target[:2], guide, lengths
                )
                reward = outcome["reward"] + scale * progress
                executed = plan.reachable & ~blocked
                stable = ~task.diverged(data)
                # A first strike the arm cannot make is never chosen; a later one changes nothing.
                reward = jnp.where(executed | (step > 0), reward, -jnp.inf)
                reward = jnp.where(stable, reward, -jnp.inf)
                score = score + jnp.where(alive, reward, 0.0)
                disturbance = disturbance + jnp.where(alive, outcome["obstacle_penalty"], 0.0)
                alive = alive & ~(outcome["success"] | outcome["out_of_bounds"])
                if step == 0:
                    first_xy = after_target[:2]
            return score, disturbance, first_xy

        per_sample = jax.vmap(lambda p: jax.vmap(lambda a: one(p, a))(sequences))
        scores, disturbance, first_xy = per_sample(params)  # [K, S], [K, S], [K, S, 2]
        return jnp.mean(scores, 0), jnp.mean(disturbance, 0), jnp.mean(first_xy, 0)

    # ----------------------------------------------------------------------------- decision
    def first_strikes(self, target, goal_yaw: float, guide, lengths) -> np.ndarray:
        """The ``candidates`` first strikes [C] from the target pose [3] along ``guide`` (the
        scene's goal yaw ``goal_yaw``): all of them, or those the proposer gives (module docstring)."""
        if self.config.candidates == NUM_ACTIONS:
            return np.arange(NUM_ACTIONS, dtype=np.int32)
        cost = np.asarray(_guide_cost_to_go(jnp.asarray(target[:2], jnp.float32), jnp.asarray(guide, jnp.float32),
                                            jnp.asarray(lengths, jnp.float32)))
        arc = np.concatenate([[0.0], np.cumsum(lengths)])  # arc length at each guide point
        covered = arc[-1] - float(cost)

        def along(ahead):
            at = np.clip(covered + ahead, 0.0, arc[-1])
            return np.array([np.interp(at, arc, guide[:, 0]), np.interp(at, arc, guide[:, 1])])

        if self.config.proposer == "striker":
            aim = along(self.evaluation.reach_threshold(final=False) + self.evaluation.planner_step)
            goal = np.array([aim[0], aim[1], goal_yaw], np.float32)
            # The low-level task observes neither obstacles nor sizes.
            obs = observe(LOWLEVEL, False, np.asarray(target, np.float32), None, goal, None, None, None)
            ranked = self.striker.ranked_actions(np.asarray(obs))
            return np.asarray(ranked[: self.config.candidates], np.int32)
        point = along(self.env_config.strike.push_length)
        heading = np.arctan2(*(point - target[:2])[::-1])
        angles = 2 * np.pi * np.arange(NUM_ACTIONS) / NUM_ACTIONS
        gap = np.abs((angles - heading + np.pi) % (2 * np.pi) - np.pi)
        return np.argsort(gap, kind="stable")[: self.config.candidates].astype(np.int32)

    def sequences(self, first) -> np.ndarray:
        """Every sequence [S, depth] that starts with one of the strikes ``first`` [C]."""
        rest = np.meshgrid(*[np.arange(NUM_ACTIONS)] * (self.config.depth - 1), indexing="ij")
        rest = np.stack([g.reshape(-1) for g in rest], -1) if rest else np.zeros((1, 0), np.int64)
        heads = np.repeat(np.asarray(first), len(rest))
        return np.concatenate([heads[:, None], np.tile(rest, (len(first), 1))], 1).astype(np.int32)

    def physics_samples(self, scene: Scene, strike_number: int):
        """The scene's object parameters [K] with friction and masses drawn from the training
        ranges (:func:`drawn_physics` under the planner's seed)."""
        return drawn_physics(scene, self.evaluation, self.env_config, self.config.physics_samples,
                             self.config.seed, strike_number)

    def guide(self, scene: Scene) -> np.ndarray:
        """The A* path [GUIDE_POINTS, 2] of the scene as written (the planner's settings of the
        evaluation), padded with its last point; the straight line where no path is found. It is
        planned once per episode: replanned from poses inside an obstacle's collision radius, A*
        first leaves the radius, so the path would swing from one side of the obstacle to the
        other between strikes."""
        return self._padded_guide(scene, self.evaluation)

    @staticmethod
    def _padded_guide(scene: Scene, evaluation: EvaluationConfig) -> np.ndarray:
        try:
            path = np.asarray(plan_path(scene, evaluation).path, float)
        except astar.NoPathError:
            path = np.array([scene.target_pose[:2], scene.goal[:2]], float)
        if len(path) > GUIDE_POINTS:
            raise ValueError(f"scene {scene.name!r}: its A* path has {len(path)} points, more than {GUIDE_POINTS}")
        return np.concatenate([path, np.repeat(path[-1:], GUIDE_POINTS - len(path), 0)])

    def detour(self, scene: Scene, target, obstacles) -> np.ndarray:
        """The detour guide (module docstring) from the current target pose [3] and obstacle poses
        [K, 3], padded as :meth:`guide`'s."""
        now = dataclasses.replace(
            scene,
            target_pose=tuple(float(v) for v in target),
            obstacles=tuple(
                dataclasses.replace(obstacle, pose=tuple(float(v) for v in pose))
                for obstacle, pose in zip(scene.obstacles, obstacles)
            ),
        )
        default = EvaluationConfig()
        clear = dataclasses.replace(
            self.evaluation,
            planner_clearance=default.planner_clearance,
            planner_collision_weight=default.planner_collision_weight,
        )
        return self._padded_guide(now, clear)

    def decide(self, scene: Scene, guide, target, obstacles, strike_number: int) -> Decision:
        """Rank the first strikes from the current poses (target [3], the scene's obstacles [K, 3])
        along ``guide`` (:meth:`guide`)."""
        began = time.perf_counter()
        lengths = np.linalg.norm(np.diff(guide, axis=0), axis=1)
        sequences = self.sequences(self.first_strikes(target, scene.goal[2], guide, lengths))
        scores, disturbance, first_xy = self._scores(
            jnp.asarray(sequences),
            self.physics_samples(scene, strike_number),
            jnp.asarray(target, jnp.float32),
            jnp.asarray(obstacle_slots(obstacles)),
            jnp.asarray(scene.goal, jnp.float32),
            jnp.asarray(guide, jnp.float32),
            jnp.asarray(lengths, jnp.float32),
        )
        ranked, best, score, stalled = rank_sequences(
            sequences[:, 0], np.asarray(scores, float), np.asarray(disturbance, float),
            self.config.stalled_disturbance_weight,
        )
        return Decision(
            ranked=ranked,
            best_score=score,
            predicted_xy=np.asarray(first_xy, float)[best],
            seconds=time.perf_counter() - began,
            stalled=stalled,
        )


def rank_sequences(first, scores, disturbance, stalled_weight: float):
    """The first strikes ranked by their best sequence (sequences' first strikes ``first`` [S],
    ``scores`` [S], the obstacle penalties' part of them ``disturbance`` [S]): (ranked strikes,
    the best sequence's index, its score, whether the decision stalled: no sequence scored above
    zero). A stalled decision's scores charge disturbance at ``stalled_weight`` of its cost."""
    stalled = bool(np.max(scores) <= 0.0)
    if stalled and stalled_weight < 1.0:
        # Sequences that cannot be played (-inf) stay unplayable.
        relief = np.where(np.isfinite(scores), (1.0 - stalled_weight) * disturbance, 0.0)
        scores = scores + relief
    best_per_first = np.full(NUM_ACTIONS, -np.inf)
    np.maximum.at(best_per_first, first, scores)
    ranked = [int(a) for a in np.argsort(-best_per_first, kind="stable")]
    best = int(np.argmax(scores))
    return ranked, best, float(scores[best]), stalled


@dataclasses.dataclass(frozen=True)
class Decision:
    ranked: list[int]  # first strikes, best first
    best_score: float  # as ranked (relaxed where stalled)
    predicted_xy: np.ndarray  # [2] the best sequence's target position after its first strike
    seconds: float
    stalled: bool  # no sequence scored above zero (module docstring)


def drawn_physics(scene: Scene, evaluation: EvaluationConfig, env_config: EnvConfig, samples: int, seed: int,
                  strike_number: int) -> model_lib.ObjectParams:
    """The scene's object parameters, every obstacle slot of the global model filled, with a
    leading axis of ``samples`` draws of friction and masses from ``env_config``'s training ranges:
    a planner knows the objects' sizes and poses, not their physics. The draws come from a seed of
    ``seed``, the scene's name and the strike's number, so that every decision repeats."""
    params, _, _ = scene_to_params(scene, evaluation.defaults)
    params = _padded_to_slots(params)
    digest = hashlib.sha256(f"{seed}/{scene.name}/{strike_number}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    m = model_lib.NUM_OBSTACLE_SLOTS

    def draw(bounds, shape=()):
        return rng.uniform(bounds[0], bounds[1], (samples, *shape)).astype(np.float32)

    batched = jax.tree.map(lambda leaf: np.repeat(np.asarray(leaf)[None], samples, 0), params)
    return batched.replace(
        friction=draw(env_config.friction_range),
        target_mass=draw(env_config.target_mass_range),
        obstacle_mass=draw(env_config.obstacle_mass_range, (m,)),
    )


def obstacle_slots(obstacles) -> np.ndarray:
    """The obstacle poses [K, 3] in every obstacle slot of the global model [M, 3], the unused
    slots (absent obstacles, :func:`drawn_physics`) at the origin."""
    slots = np.zeros((model_lib.NUM_OBSTACLE_SLOTS, 3), np.float32)
    slots[: len(obstacles)] = obstacles
    return slots


def _padded_to_slots(params: model_lib.ObjectParams) -> model_lib.ObjectParams:
    """A scene's parameters with every obstacle slot of the global model, the unused ones absent."""
    slots = model_lib.NUM_OBSTACLE_SLOTS
    count = len(params.obstacle_kind)
    if count == slots:
        return params
    pad = slots - count
    return params.replace(
        obstacle_kind=np.concatenate([params.obstacle_kind, np.zeros(pad, np.int32)]),
        obstacle_size=np.concatenate([params.obstacle_size.reshape(-1, 3), np.tile([[0.05, 0.05, 0.04]], (pad, 1))]),
        obstacle_mass=np.concatenate([params.obstacle_mass, np.full(pad, 0.1)]),
        obstacle_present=np.concatenate([params.obstacle_present, np.zeros(pad, bool)]),
    )


def decision_budget_note(config: LookaheadConfig) -> str:
    proposed = {"direction": "pushing closest along the A* path", "striker": "the low-level striker's top-ranked"}
    chosen = "all 16" if config.candidates == NUM_ACTIONS else f"{config.candidates} ({proposed[config.proposer]})"
    return (
        f"{chosen} first strikes: {config.sequences} sequences of {config.depth} "
        f"strike{'s' * (config.depth > 1)} x "
        f"{config.physics_samples} physics sample{'s' * (config.physics_samples > 1)} = "
        f"{config.sequences * config.physics_samples} simulated episodes per decision"
    )


