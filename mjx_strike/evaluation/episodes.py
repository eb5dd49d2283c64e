"""Episodes of the two frameworks in plain MuJoCo with the whole arm.

* ``astar_lowlevel`` (the disentangled framework): A* plans the target's path around the
  obstacles (``planner.plan_path``), and the low-level striker, which never sees the obstacles,
  strikes towards each waypoint in turn.
* ``global_rl``: the scene-aware agent strikes towards the goal on its own.
* ``global_shielded``: the same agent, its favourite strikes simulated in batched MJX before
  each strike and those predicted to disturb an obstacle vetoed (``shield.Shield``).
* ``mjx_lookahead``: before every strike, every candidate sequence of strikes is simulated in
  batched MJX and the best one's first strike is made (``lookahead.Lookahead``).

Both run in :class:`~mjx_strike.envs.mujoco_twin.MujocoStrikeEnv`. An episode gives a record (a
dict, JSON-ready) with the keys ``metrics.summarize`` needs plus the poses and the paths the
figures draw.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjx_strike.envs.mujoco_twin import ArmMotion, MujocoStrikeEnv, StrikeOutcome, scene_to_params
from mjx_strike.evaluation import astar, metrics
from mjx_strike.evaluation.config import EvaluationConfig, FrameHook, Policy
from mjx_strike.evaluation.lookahead import Lookahead
from mjx_strike.evaluation.planner import plan_path
from mjx_strike.evaluation.shield import Shield
from mjx_strike.scene.schema import Scene


class _Episode:
    """Collects what the strikes of one episode did, and turns it into a per-scene record."""

    def __init__(self, scene: Scene, env: MujocoStrikeEnv, config: EvaluationConfig):
        self.scene, self.env, self.config = scene, env, config
        self.began = time.perf_counter()
        self.start_target, self.start_obstacles = env.object_poses()
        self.trace = [self.start_target[:2]]
        self.strikes: list[dict] = []
        self.skipped = {"unreachable": 0, "blocked": 0}
        self.fallbacks = 0
        self.out_of_bounds = False

    def choose(self, policy: Policy, obs) -> tuple[int, ArmMotion | None]:
        """The policy's action, and its motion where that was planned to choose it; with
        ``executable_fallback``, its best strike that can be executed.

        The low-level striker never sees the obstacles, so its favourite strike may start on one;
        a policy that ranks its strikes (``ranked_actions``) then gets its next best instead.
        """
        ranked = getattr(policy, "ranked_actions", None)
        if not self.config.executable_fallback or ranked is None:
            return int(policy(obs)), None
        actions = ranked(obs)
        for action in actions:
            motion = self.env.plan_motion(action)
            if motion.status == "executed":
                if action != actions[0]:
                    self.fallbacks += 1
                return action, motion
        return actions[0], None

    def strike(self, policy: Policy, obs) -> StrikeOutcome:
        action, motion = self.choose(policy, obs)
        outcome = self.env.step(action, motion)
        samples = self.config.path_samples_per_strike
        path = outcome.target_path
        picked = np.unique(np.linspace(0, len(path) - 1, samples + 1).round().astype(int))[1:]
        self.trace.extend(path[picked])
        if not outcome.executed:
            self.skipped[outcome.status] += 1
        self.out_of_bounds |= outcome.out_of_bounds
        self.strikes.append(
            {
                "action": action,
                "status": outcome.status,
                "goal": [float(v) for v in self.env.goal],
                "target": [float(v) for v in outcome.target_pose],
                "reward": outcome.reward,
            }
        )
        return outcome

    def record(self, framework: str, reason: str, **extra) -> dict:
        target, obstacles = self.env.object_poses()
        goal = np.asarray(self.scene.goal, float)
        error = float(np.linalg.norm(target[:2] - goal[:2]))
        success = error < self.config.goal_threshold and not self.out_of_bounds
        counts_yaw = [obstacle.shape != "cylinder" for obstacle in self.scene.obstacles]
        displacement = np.linalg.norm(obstacles[:, :2] - self.start_obstacles[:, :2], axis=1)
        trace = np.array(self.trace)
        params, _, _ = scene_to_params(self.scene, self.config.defaults)
        return {
            "name": self.scene.name,
            "framework": framework,
            "success": bool(success),
            "out_of_bounds": bool(self.out_of_bounds),
            "reason": "goal reached" if success else reason,
            "apd": metrics.positional_disturbance(self.start_obstacles[:, :2], obstacles[:, :2]),
            "aad": metrics.angular_disturbance(self.start_obstacles[:, 2], obstacles[:, 2], counts_yaw),
            "final_position_error": error,
            "final_yaw_error": metrics.yaw_change(target[2], goal[2]),
            "strikes": len(self.strikes),
            "unreachable_strikes": self.skipped["unreachable"],
            "blocked_strikes": self.skipped["blocked"],
            "fallback_strikes": self.fallbacks,
            "max_obstacle_displacement": float(displacement.max()) if len(displacement) else 0.0,
            "path_length": float(np.linalg.norm(np.diff(trace, axis=0), axis=1).sum()),
            **extra,
            "wall_clock_s": time.perf_counter() - self.began,
            "target_start": [float(v) for v in self.start_target],
            "target_final": [float(v) for v in target],
            "goal": [float(v) for v in goal],
            "obstacles_initial": self.start_obstacles.tolist(),
            "obstacles_final": obstacles.tolist(),
            "physics": {
                "friction": float(params.friction),
                "target_mass": float(params.target_mass),
                "obstacle_masses": [float(m) for m in params.obstacle_mass[: len(self.scene.obstacles)]],
            },
            "executed_path": np.round(trace, 5).tolist(),
            "strike_log": self.strikes,
        }


def _stop_reason(outcome: StrikeOutcome, strike_number: int) -> str | None:
    """Why an episode cannot go on after this strike, or None. A strike that was not executed
    leaves the observation as it was, so a greedy policy would choose it again and again."""
    if outcome.out_of_bounds:
        return f"the target left the table at strike {strike_number}"
    if outcome.status == "unreachable":
        return f"strike {strike_number} (action {outcome.action}) is out of the arm's reach"
    if outcome.status == "blocked":
        return (
            f"strike {strike_number} (action {outcome.action}) would bring the tip down on "
            f"obstacle {outcome.blocking_obstacle}"
        )
    return None


# The runners share one signature (scene, the policy or planner, config, frame hook): RUNNERS maps a
# framework to its runner.
def run_astar_lowlevel(
    scene: Scene,
    policy: Policy,
    config: EvaluationConfig = EvaluationConfig(),
    frame_hook: FrameHook | None = None,
) -> dict:
    """One episode of A* + the low-level striker; returns the per-scene record.

    The striker aims at each waypoint in turn (goal yaw: the final goal's) until the target is
    within ``config.reach_threshold`` of it, for at most ``strikes_per_waypoint`` strikes. The episode
    ends early when a waypoint is not reached, the target leaves the table, or a strike cannot be
    executed. Policies are assumed greedy (deterministic).
    """
    env = MujocoStrikeEnv(scene, config.env_config("lowlevel"), config.defaults, frame_hook=frame_hook)
    episode = _Episode(scene, env, config)
    try:
        plan = plan_path(scene, config)
    except astar.NoPathError as error:
        return episode.record("astar_lowlevel", f"no path: {error}", planning_time_s=0.0, planned_path=[])
    reason = ""
    for number, waypoint in enumerate(plan.waypoints, start=1):
        env.set_goal((waypoint[0], waypoint[1], scene.goal[2]))
        threshold = config.reach_threshold(final=number == len(plan.waypoints))
        distance = float(np.linalg.norm(env.object_poses()[0][:2] - waypoint))
        strikes = 0
        while distance >= threshold and strikes < config.strikes_per_waypoint and not reason:
            outcome = episode.strike(policy, env.observe())
            distance, strikes = outcome.goal_distance, strikes + 1
            reason = _stop_reason(outcome, len(episode.strikes)) or ""
        if reason:
            break
        if distance >= threshold:
            reason = (
                f"waypoint {number} of {len(plan.waypoints)} not reached in "
                f"{config.strikes_per_waypoint} strikes"
            )
            break
    return episode.record(
        "astar_lowlevel",
        reason,
        planning_time_s=plan.planning_time_s,
        plan_cost=float(plan.cost),
        planned_path=np.round(plan.path, 5).tolist(),
    )


def run_global(
    scene: Scene,
    policy: Policy,
    config: EvaluationConfig = EvaluationConfig(),
    frame_hook: FrameHook | None = None,
) -> dict:
    """One episode of the global agent: strikes until success, out of bounds, a strike that
    cannot be executed, or the strike limit."""
    env = MujocoStrikeEnv(scene, config.env_config("global"), config.defaults, frame_hook=frame_hook)
    episode = _Episode(scene, env, config)
    reason = f"goal not reached in {config.global_max_strikes} strikes"
    for number in range(1, config.global_max_strikes + 1):
        outcome = episode.strike(policy, env.observe())
        stop = _stop_reason(outcome, number)
        if stop or outcome.success:
            reason = stop or ""
            break
    return episode.record("global_rl", reason)


class _RankedStrikes:
    """A policy that plays a decision already made: its strikes best first."""

    def __init__(self, ranked):
        self._ranked = list(ranked)

    def ranked_actions(self, obs) -> list[int]:
        return self._ranked

    def __call__(self, obs) -> int:
        return self._ranked[0]


def _play_simulated_decisions(episode: _Episode, config: EvaluationConfig, decide) -> tuple[str, dict]:
    """The strikes of a planner that simulates its strikes before making one, until success, out
    of bounds, a strike that cannot be executed, or the global agent's strike limit.
    ``decide(number, target, obstacles)`` makes each decision from the current poses: its strikes
    ``ranked`` best first, the ``seconds`` it took and the first one's ``predicted_xy``. Returns
    why the episode ended and the record's fields on decisions: how long one took (the median over
    the episode's) and how often the played strike's predicted target position came within
    ``PREDICTION_TOLERANCE`` of the arm's."""
    seconds, errors = [], []
    reason = f"goal not reached in {config.global_max_strikes} strikes"
    for number in range(1, config.global_max_strikes + 1):
        target, obstacles = episode.env.object_poses()
        decision = decide(number, target, obstacles)
        seconds.append(decision.seconds)
        outcome = episode.strike(_RankedStrikes(decision.ranked), None)
        if outcome.executed and outcome.action == decision.ranked[0]:
            errors.append(float(np.linalg.norm(outcome.target_pose[:2] - decision.predicted_xy)))
        stop = _stop_reason(outcome, number)
        if stop or outcome.success:
            reason = stop or ""
            break
    return reason, {
        # The median: the first decision of a process includes compiling the simulation.
        "decision_time_s": float(np.median(seconds)),
        "predictions": len(errors),
        "predictions_within_1cm": int(np.sum(np.asarray(errors) <= PREDICTION_TOLERANCE)),
    }


def run_lookahead(
    scene: Scene,
    planner: Lookahead,
    config: EvaluationConfig = EvaluationConfig(),
    frame_hook: FrameHook | None = None,
) -> dict:
    """One episode of the MJX lookahead planner (:func:`_play_simulated_decisions`). Records, beside
    its decisions' times and predictions, how many decisions stalled and whether the episode
    detoured (``lookahead`` module docstring)."""
    env = MujocoStrikeEnv(scene, config.env_config("global"), config.defaults, frame_hook=frame_hook)
    episode = _Episode(scene, env, config)
    guide = planner.guide(scene)
    stalled, detoured_at = 0, None

    def decide(number, target, obstacles):
        nonlocal guide, stalled, detoured_at
        decision = planner.decide(scene, guide, target, obstacles, number)
        stalled += decision.stalled
        if decision.stalled and planner.config.detour_when_stalled and detoured_at is None:
            detoured_at = number
            guide = planner.detour(scene, target, obstacles)
            spent = decision.seconds
            decision = planner.decide(scene, guide, target, obstacles, number)
            decision = dataclasses.replace(decision, seconds=spent + decision.seconds)
        return decision

    reason, decisions = _play_simulated_decisions(episode, config, decide)
    return episode.record(
        "mjx_lookahead",
        reason,
        **decisions,
        stalled_strikes=stalled,
        # 1 where a stalled decision switched the guide to the detour (lookahead module docstring): a
        # number, which summaries average, beside the strike it happened at (None without a detour).
        detoured=int(detoured_at is not None),
        detoured_at_strike=detoured_at,
        planned_path=np.round(guide, 5).tolist(),
    )


def run_global_shielded(
    scene: Scene,
    shield: Shield,
    config: EvaluationConfig = EvaluationConfig(),
    frame_hook: FrameHook | None = None,
) -> dict:
    """One episode of the shielded global agent (:func:`_play_simulated_decisions`). Records, beside
    its decisions' times and predictions, how often the shield replaced the agent's favourite
    strike (vetoes) and found none of its candidates clear (``shield`` module docstring)."""
    env = MujocoStrikeEnv(scene, config.env_config("global"), config.defaults, frame_hook=frame_hook)
    episode = _Episode(scene, env, config)
    vetoes = none_clear = 0

    def decide(number, target, obstacles):
        nonlocal vetoes, none_clear
        decision = shield.decide(scene, env.observe(), target, obstacles, episode.start_obstacles, number)
        vetoes += decision.vetoed
        none_clear += decision.clear == 0
        return decision

    reason, decisions = _play_simulated_decisions(episode, config, decide)
    return episode.record("global_shielded", reason, **decisions, shield_vetoes=vetoes, shield_none_clear=none_clear)


# How close a predicted target position must come to the arm's to count as right (metres).
PREDICTION_TOLERANCE = 0.01

RUNNERS = {
    "astar_lowlevel": run_astar_lowlevel,
    "global_rl": run_global,
    "global_shielded": run_global_shielded,
    "mjx_lookahead": run_lookahead,
}
