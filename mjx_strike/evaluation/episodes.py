"""Episodes in plain MuJoCo with the whole arm: what every framework's episode shares.

An :class:`Episode` runs strikes in a :class:`~mjx_strike.envs.mujoco_twin.MujocoStrikeEnv`,
keeps what they did, and turns it into an :class:`~mjx_strike.evaluation.records.EpisodeRecord`.
The loops the frameworks are made of (``evaluation.frameworks``) are here: strikes towards a
sequence of waypoints (:func:`strike_towards_waypoints`), strikes straight for the goal
(:func:`strike_for_goal`), and strikes decided by simulating them first
(:func:`play_simulated_decisions`).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from mjx_strike.decision.policies import Policy
from mjx_strike.envs.mujoco_twin import ArmMotion, MujocoStrikeEnv, StrikeOutcome, scene_to_params
from mjx_strike.evaluation import metrics
from mjx_strike.evaluation.config import EvaluationConfig, FrameHook
from mjx_strike.evaluation.records import Decisions, EpisodeRecord, Physics, StrikeEntry, Trajectory
from mjx_strike.scene.schema import Scene

# How close a predicted target position must come to the arm's to count as right (metres).
PREDICTION_TOLERANCE = 0.01


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _points(array) -> tuple[tuple[float, ...], ...]:
    return tuple(_floats(row) for row in np.round(np.asarray(array, float), 5))


class Episode:
    """One episode of a scene under ``config``: the twin for ``task`` (its observation and reward),
    and what the strikes did."""

    def __init__(self, scene: Scene, task: str, config: EvaluationConfig, frame_hook: FrameHook | None = None):
        self.scene, self.config = scene, config
        self.env = MujocoStrikeEnv(scene, config.env_config(task), config.defaults, frame_hook=frame_hook,
                                   cylinders=config.cylinders)
        self.began = time.perf_counter()
        self.start_target, self.start_obstacles = self.env.object_poses()
        self.trace = [self.start_target[:2]]
        self.strikes: list[StrikeEntry] = []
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
            motion = self.env.arm_motion(action)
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
        self.strikes.append(StrikeEntry(action=action, status=outcome.status, goal=_floats(self.env.goal),
                                        target=_floats(outcome.target_pose), reward=float(outcome.reward)))
        return outcome

    def record(self, framework: str, reason: str, replica: int, planned_path=(), **parts) -> EpisodeRecord:
        """The episode's record. ``parts``: the framework's own (``planning``, ``decisions``,
        ``shield``, ``lookahead``); the trajectory (with ``planned_path``) is kept for replica 0."""
        target, obstacles = self.env.object_poses()
        goal = np.asarray(self.scene.goal, float)
        error = float(np.linalg.norm(target[:2] - goal[:2]))
        success = error < self.config.goal_threshold and not self.out_of_bounds
        counts_yaw = [obstacle.shape != "cylinder" for obstacle in self.scene.obstacles]
        displacement = np.linalg.norm(obstacles[:, :2] - self.start_obstacles[:, :2], axis=1)
        trace = np.array(self.trace)
        params, _, _ = scene_to_params(self.scene, self.config.defaults)
        trajectory = None
        if replica == 0:
            planned = _points(np.reshape(planned_path, (-1, 2)))
            trajectory = Trajectory(executed_path=_points(trace), planned_path=planned, strikes=tuple(self.strikes))
        return EpisodeRecord(
            name=self.scene.name,
            framework=framework,
            replica=replica,
            success=bool(success),
            out_of_bounds=bool(self.out_of_bounds),
            reason="goal reached" if success else reason,
            apd=metrics.positional_disturbance(self.start_obstacles[:, :2], obstacles[:, :2]),
            aad=metrics.angular_disturbance(self.start_obstacles[:, 2], obstacles[:, 2], counts_yaw),
            final_position_error=error,
            final_yaw_error=metrics.yaw_change(target[2], goal[2]),
            strikes=len(self.strikes),
            unreachable_strikes=self.skipped["unreachable"],
            blocked_strikes=self.skipped["blocked"],
            fallback_strikes=self.fallbacks,
            max_obstacle_displacement=float(displacement.max()) if len(displacement) else 0.0,
            path_length=float(np.linalg.norm(np.diff(trace, axis=0), axis=1).sum()),
            wall_clock_s=time.perf_counter() - self.began,
            target_start=_floats(self.start_target),
            target_final=_floats(target),
            goal=_floats(goal),
            obstacles_initial=tuple(_floats(row) for row in self.start_obstacles),
            obstacles_final=tuple(_floats(row) for row in obstacles),
            physics=Physics(friction=float(params.friction), target_mass=float(params.target_mass),
                            obstacle_masses=_floats(params.obstacle_mass[: len(self.scene.obstacles)])),
            trajectory=trajectory,
            **parts,
        )


def stop_reason(outcome: StrikeOutcome, strike_number: int) -> str | None:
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


def strike_towards_waypoints(episode: Episode, policy: Policy, waypoints) -> str:
    """Strikes of ``policy`` towards each waypoint in turn (goal yaw: the scene's) until the target
    is within ``config.reach_threshold`` of it, for at most ``strikes_per_waypoint`` strikes each;
    it stops early when a waypoint is not reached, the target leaves the table, or a strike cannot
    be executed. Returns why it stopped ("" when every waypoint was reached)."""
    config, env = episode.config, episode.env
    reason = ""
    for number, waypoint in enumerate(waypoints, start=1):
        env.set_goal((waypoint[0], waypoint[1], episode.scene.goal[2]))
        threshold = config.reach_threshold(final=number == len(waypoints))
        distance = float(np.linalg.norm(env.object_poses()[0][:2] - waypoint))
        strikes = 0
        while distance >= threshold and strikes < config.strikes_per_waypoint and not reason:
            outcome = episode.strike(policy, env.observe())
            distance, strikes = outcome.goal_distance, strikes + 1
            reason = stop_reason(outcome, len(episode.strikes)) or ""
        if reason:
            return reason
        if distance >= threshold:
            return f"waypoint {number} of {len(waypoints)} not reached in {config.strikes_per_waypoint} strikes"
    return reason


def strike_for_goal(episode: Episode, policy: Policy) -> str:
    """Strikes of ``policy`` until success, out of bounds, a strike that cannot be executed, or
    ``global_max_strikes``; returns why the episode ended."""
    limit = episode.config.global_max_strikes
    for number in range(1, limit + 1):
        outcome = episode.strike(policy, episode.env.observe())
        stop = stop_reason(outcome, number)
        if stop or outcome.success:
            return stop or ""
    return f"goal not reached in {limit} strikes"


class RankedStrikes:
    """A policy that plays a decision already made: its strikes best first."""

    def __init__(self, ranked):
        self._ranked = list(ranked)

    def ranked_actions(self, obs) -> list[int]:
        return self._ranked

    def __call__(self, obs) -> int:
        return self._ranked[0]


# What a planner that simulates before it strikes decides, from the strike's number and the
# current poses: an object with the strikes ``ranked`` best first, the ``seconds`` it took and
# the first one's ``predicted_xy``.
Decide = Callable[[int, np.ndarray, np.ndarray], object]


def play_simulated_decisions(episode: Episode, decide: Decide) -> tuple[str, Decisions]:
    """The strikes of a planner that simulates its strikes before making one, until success, out
    of bounds, a strike that cannot be executed, or the strike limit. Returns why the episode
    ended and its decisions' record: how long one took (the median over the episode's, since the
    first of a process includes compiling) and how often the played strike's predicted target
    position came within ``PREDICTION_TOLERANCE`` of the arm's."""
    seconds, errors = [], []
    limit = episode.config.global_max_strikes
    reason = f"goal not reached in {limit} strikes"
    for number in range(1, limit + 1):
        target, obstacles = episode.env.object_poses()
        decision = decide(number, target, obstacles)
        seconds.append(decision.seconds)
        outcome = episode.strike(RankedStrikes(decision.ranked), None)
        if outcome.executed and outcome.action == decision.ranked[0]:
            errors.append(float(np.linalg.norm(outcome.target_pose[:2] - decision.predicted_xy)))
        stop = stop_reason(outcome, number)
        if stop or outcome.success:
            reason = stop or ""
            break
    return reason, Decisions(
        time_s=float(np.median(seconds)),
        predictions=len(errors),
        predictions_within_1cm=int(np.sum(np.asarray(errors) <= PREDICTION_TOLERANCE)),
    )
