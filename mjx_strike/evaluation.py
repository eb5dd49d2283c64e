"""Evaluation of the two frameworks in plain MuJoCo: episodes, metrics, Table I, figures, videos.

* ``astar_lowlevel`` (the disentangled framework): A* plans the target's path around the
  obstacles (``astar.plan``, collision radii from the footprints), and the low-level striker,
  which never sees the obstacles, strikes towards each waypoint in turn.
* ``global_rl``: the scene-aware agent strikes towards the goal on its own.

Both run in :class:`~mjx_strike.mujoco_env.MujocoStrikeEnv` with the full arm. An episode gives a
record (a dict, JSON-ready) with the keys ``metrics.summarize`` needs plus the poses and, for
replica 0, the paths the figures draw; :func:`evaluate` runs the frameworks over replicas of the
scenes (``mjx_strike.replicas``), in worker processes if asked, and summarises them.

The shipped ``scenes/paper12.json`` is ``make_scenes(12, seed=12, prefix="s")`` rounded to 0.1 mm
and 1e-4 rad: ten of its twelve straight paths are blocked.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import shutil
import signal
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from tqdm import tqdm

from mjx_strike import astar, metrics, replicas as replica_lib, scene as scene_lib
from mjx_strike.env import EnvConfig
from mjx_strike.files import atomic_path
from mjx_strike.mujoco_env import ArmMotion, MujocoStrikeEnv, ObjectDefaults, StrikeOutcome, scene_to_params
from mjx_strike.replicas import Perturbation
from mjx_strike.scene import TABLE_HALF_EXTENT, TARGET_SHAPE, Obstacle, Scene, SceneError

FRAMEWORKS = ("astar_lowlevel", "global_rl")
FRAMEWORK_LABELS = {"astar_lowlevel": "A* + low-level RL", "global_rl": "Global RL"}
# What each framework's policy is: the agent whose checkpoint it loads.
FRAMEWORK_AGENTS = {"astar_lowlevel": "lowlevel", "global_rl": "global"}
SCENES_PATH = Path(__file__).resolve().parent.parent / "scenes" / "paper12.json"

Policy = Callable[[Any], int]
FrameHook = Callable[[Any, Any], None]


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """How episodes are run. Lengths in metres.

    ``strikes_per_waypoint`` is the authors' limit; ``global_max_strikes`` gives the global agent
    about 2.5 times the strikes of a straight push along the table's diagonal. The planner's nodes
    stay ``planner_margin`` inside the table edge so that waypoints keep the target's centre off
    the rim.

    The planner's cost departs from the paper's in two settings, both measured with the shipped
    low-level striker (README, results): ``planner_clearance`` is added to every collision
    radius, room for the striker's tracking error (on the shipped scenes the executed paths came
    up to 2 cm closer to the obstacles than the planned ones, and a waypoint counts as reached
    within 5 cm of it);
    ``planner_collision_weight`` weighs the collision cost against path length, and at 10 the
    planner leaves the collision radii wherever a detour exists instead of trading a centimetre
    of penetration for a centimetre of path. The paper's planner is ``planner_clearance=0``,
    ``planner_collision_weight=1`` (``evaluate.py --planner-clearance 0 --collision-weight 1``).
    ``executable_fallback``: a policy that ranks its strikes plays its best executable one
    (see ``_Episode.choose``). ``disturbance_threshold``: an episode in which an obstacle moved
    further than this is disturbed, and its success not collision-free. ``perturbation``: how
    far replicas of a scene depart from it (``mjx_strike.replicas``).
    """

    goal_threshold: float = 0.05
    strikes_per_waypoint: int = 20
    global_max_strikes: int = 40
    planner_step: float = 0.05
    planner_margin: float = 0.04
    planner_collision_weight: float = 10.0
    planner_clearance: float = 0.015
    path_samples_per_strike: int = 8
    executable_fallback: bool = True
    disturbance_threshold: float = 0.01
    defaults: ObjectDefaults = ObjectDefaults()
    perturbation: Perturbation = Perturbation()

    def env_config(self, task: str) -> EnvConfig:
        return EnvConfig(task=task, goal_threshold=self.goal_threshold)


# ----------------------------------------------------------------------------- planning


def collision_model(scene: Scene, clearance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle centroids [M, 2] and collision radii [M] (the paper's R_c, ``astar.collision_radius``) of a scene, each
    radius widened by ``clearance``."""
    target_reach = scene_lib.max_boundary_distance(TARGET_SHAPE, scene.target_size)
    centers = np.array([obstacle.pose[:2] for obstacle in scene.obstacles]).reshape(-1, 2)
    reaches = [scene_lib.max_boundary_distance(o.shape, o.size) for o in scene.obstacles]
    return centers, astar.collision_radius(np.asarray(reaches, float), target_reach) + clearance


def _segment_distances(start, end, points) -> np.ndarray:
    start, end, points = np.asarray(start), np.asarray(end), np.asarray(points).reshape(-1, 2)
    direction = end - start
    fraction = np.clip((points - start) @ direction / max(direction @ direction, 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (start + fraction[:, None] * direction), axis=1)


def straight_path_blocked(scene: Scene) -> bool:
    """True when the straight line from the target to the goal enters an obstacle's collision
    radius, i.e. where the planner has to weigh a detour."""
    centers, radii = collision_model(scene)
    distances = _segment_distances(scene.target_pose[:2], scene.goal[:2], centers)
    return bool(np.any(distances < radii))


def plan_path(scene: Scene, config: EvaluationConfig = EvaluationConfig()) -> astar.Plan:
    centers, radii = collision_model(scene, config.planner_clearance)
    return astar.plan(
        scene.target_pose[:2],
        scene.goal[:2],
        centers,
        radii,
        step=config.planner_step,
        half_extent=TABLE_HALF_EXTENT,
        margin=config.planner_margin,
        collision_weight=config.planner_collision_weight,
    )


# ----------------------------------------------------------------------------- scenes

# Obstacle sizes of the generated scenes: around the authors' 5 cm cube, cuboid and 2.5 cm
# cylinder, inside the ranges scene.py allows.
_GENERATED_SIZES = {
    "cube": {"side": (0.04, 0.07), "height": (0.03, 0.06)},
    "cuboid": {"length": (0.06, 0.10), "breadth": (0.03, 0.05), "height": (0.03, 0.06)},
    "cylinder": {"radius": (0.02, 0.035), "height": (0.03, 0.06)},
}
_START_LIMIT = 0.17  # target starts and goals keep their centre this far from the table centre
_GOAL_DISTANCE = (0.25, 0.40)


def _generated_obstacle(rng, pose) -> Obstacle:
    shape = scene_lib.OBSTACLE_SHAPES[int(rng.integers(len(scene_lib.OBSTACLE_SHAPES)))]
    draw = {name: float(rng.uniform(*bounds)) for name, bounds in _GENERATED_SIZES[shape].items()}
    if shape == "cube":
        size = (draw["side"], draw["side"], draw["height"])
    elif shape == "cuboid":
        size = (draw["length"], draw["breadth"], draw["height"])
    else:
        size = (draw["radius"], draw["height"])
    return Obstacle(shape, size, pose)


def _try_generated_scene(rng, name: str, blocked: bool) -> Scene | None:
    target_size = tuple(float(rng.uniform(*bounds)) for bounds in scene_lib.TARGET_SIZE_RANGES.values())
    start = rng.uniform(-_START_LIMIT, _START_LIMIT, 2)
    heading = rng.uniform(-math.pi, math.pi)
    goal = start + rng.uniform(*_GOAL_DISTANCE) * np.array([math.cos(heading), math.sin(heading)])
    if np.any(np.abs(goal) > _START_LIMIT):
        return None
    yaws = rng.uniform(-math.pi, math.pi, 4)
    poses = []
    for index in range(2):
        if blocked and (index == 0 or rng.random() < 0.5):
            # On or near the straight line, so that it is blocked (the first) or the detour
            # has to weave (the second).
            along = start + rng.uniform(0.3, 0.7) * (goal - start)
            normal = np.array([-math.sin(heading), math.cos(heading)])
            offset = rng.uniform(-0.03, 0.03) if index == 0 else rng.uniform(-0.09, 0.09)
            xy = along + offset * normal
        else:
            xy = rng.uniform(-0.2, 0.2, 2)
        poses.append((float(xy[0]), float(xy[1]), float(yaws[2 + index])))
    scene = Scene(
        name=name,
        target_size=target_size,
        target_pose=(float(start[0]), float(start[1]), float(yaws[0])),
        goal=(float(goal[0]), float(goal[1]), float(yaws[1])),
        obstacles=tuple(_generated_obstacle(rng, pose) for pose in poses),
    )
    try:
        scene_lib.validate_scene(scene)
        plan_path(scene)
    except (SceneError, astar.NoPathError):
        return None
    return scene if straight_path_blocked(scene) == blocked else None


def make_scenes(count: int, seed: int, blocked_fraction: float = 5 / 6, prefix: str = "r") -> list[Scene]:
    """``count`` valid evaluation scenes, the same for the same seed, named prefix01, prefix02...

    Each has a target, a goal 0.25-0.4 m away and two obstacles (cubes, cuboids, cylinders);
    in about ``blocked_fraction`` of them an obstacle blocks the straight path to the goal
    (:func:`straight_path_blocked`), in the others the straight path is free. Every scene has an
    A* path. Friction and masses are left to the evaluation defaults.
    """
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    scenes = []
    for index in range(count):
        name = f"{prefix}{index + 1:02d}"
        blocked = bool(rng.random() < blocked_fraction)
        for _ in range(10_000):
            scene = _try_generated_scene(rng, name, blocked)
            if scene is not None:
                scenes.append(scene)
                break
        else:
            raise SceneError(f"scene {name!r}: no valid scene found in 10000 draws")
    return scenes


def check_scenes(scenes: Sequence[Scene]) -> None:
    """Raise SceneError (naming the scene) for a scene the evaluation cannot run: invalid, or
    with more obstacles than the model has slots."""
    for scene in scenes:
        scene_lib.validate_scene(scene)
        scene_to_params(scene)


# ----------------------------------------------------------------------------- episodes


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


def run_astar_lowlevel(
    scene: Scene,
    policy: Policy,
    config: EvaluationConfig = EvaluationConfig(),
    frame_hook: FrameHook | None = None,
) -> dict:
    """One episode of A* + the low-level striker; returns the per-scene record.

    The striker aims at each waypoint in turn (goal yaw: the final goal's) until the target is
    within the goal threshold of it, for at most ``strikes_per_waypoint`` strikes. The episode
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
        distance = float(np.linalg.norm(env.object_poses()[0][:2] - waypoint))
        strikes = 0
        while distance >= config.goal_threshold and strikes < config.strikes_per_waypoint and not reason:
            outcome = episode.strike(policy, env.observe())
            distance, strikes = outcome.goal_distance, strikes + 1
            reason = _stop_reason(outcome, len(episode.strikes)) or ""
        if reason:
            break
        if distance >= config.goal_threshold:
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


RUNNERS = {"astar_lowlevel": run_astar_lowlevel, "global_rl": run_global}


def _jsonable(value):
    """Values for JSON: tuples as lists, NaN (an interval of one scene) as null, recursively."""
    if isinstance(value, dict):
        return {key: _jsonable(v) for key, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summarize_framework(framework: str, records: Sequence[dict], config: EvaluationConfig) -> dict:
    """Table I figures and the rest of one framework over its episode records, every replica
    kept under ``per_scene``."""
    summary = metrics.summarize(records, disturbance_threshold=config.disturbance_threshold)
    summary = {key: _jsonable(value) for key, value in summary.items()}
    summary["paper"] = metrics.PAPER_TABLE_I[framework]
    return summary


# Per-episode fields that hold a whole trajectory: kept for replica 0, the scene as written,
# which the figures draw; the other replicas keep their figures and poses.
TRAJECTORY_FIELDS = ("executed_path", "planned_path", "strike_log")


@dataclasses.dataclass(frozen=True)
class _Task:
    framework: str
    scene: Scene
    replica: int


def _run_task(task: _Task, policy: Policy, config: EvaluationConfig, frame_hook=None) -> dict:
    record = RUNNERS[task.framework](task.scene, policy, config, frame_hook)
    if task.replica > 0:
        record = {key: value for key, value in record.items() if key not in TRAJECTORY_FIELDS}
    return {**record, "replica": task.replica}


# What a worker process of :func:`evaluate` runs with, set once by its initializer.
_worker_setup: tuple[dict[str, Policy], EvaluationConfig] | None = None


def _start_worker(policies: dict[str, Policy], config: EvaluationConfig) -> None:
    global _worker_setup
    # Ctrl-C reaches every process of the terminal: the main process alone handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _worker_setup = (policies, config)


def _run_task_in_worker(task: _Task) -> dict:
    policies, config = _worker_setup
    return _run_task(task, policies[task.framework], config)


class EvaluationInterrupted(Exception):
    """Ctrl-C during :func:`evaluate`; ``results`` summarises the scenes whose every replica had
    finished (``results["partial"]`` is True), ``records`` holds every finished episode."""

    def __init__(self, results: dict, records: list[dict]):
        super().__init__("evaluation interrupted")
        self.results = results
        self.records = records


def episode_key(record: dict) -> tuple[str, str, int]:
    """What identifies an episode of an evaluation: framework, scene name, replica index."""
    return record["framework"], record["name"], record["replica"]


def evaluate(
    scenes: Sequence[Scene],
    policies: dict[str, Policy],
    config: EvaluationConfig = EvaluationConfig(),
    progress: bool = True,
    frame_hooks: dict[tuple[str, str], FrameHook] | None = None,
    replicas: int = 1,
    workers: int = 1,
    finished: Sequence[dict] = (),
    on_episode: Callable[[dict], None] | None = None,
) -> dict:
    """Run every framework in ``policies`` ({framework: policy}) on ``replicas`` replicas
    (``mjx_strike.replicas``) of every scene.

    Returns ``{"frameworks": {framework: summary with "per_scene"}, "scenes": [...], ...}``;
    rates are in [0, 1], APD in metres, AAD in radians. ``frame_hooks`` maps (scene name,
    framework) to a frame hook for that scene's replica 0 (videos).

    ``workers`` > 1 runs the episodes in that many processes; the policies must then pickle
    (those of ``mjx_strike.policies`` do). Episodes are independent and deterministic, so the
    results are those of one process, in the same order. ``finished`` holds records of episodes
    run before (an interrupted evaluation's), which are not run again; ``on_episode`` is called
    with every new record as it finishes. Ctrl-C raises :class:`EvaluationInterrupted`.
    """
    unknown = sorted(set(policies) - set(FRAMEWORKS))
    if unknown:
        raise ValueError(f"unknown frameworks {unknown}; expected some of {FRAMEWORKS}")
    if replicas < 1 or workers < 1:
        raise ValueError(f"replicas and workers must be at least 1, got {replicas} and {workers}")
    check_scenes(scenes)
    frame_hooks = frame_hooks or {}
    began = time.perf_counter()
    tasks = [
        _Task(framework, replica_lib.replica(scene, index, config.defaults, config.perturbation), index)
        for scene in scenes
        for index in range(replicas)
        for framework in policies
    ]
    done = {episode_key(record): record for record in finished}
    records = [done.get((task.framework, task.scene.name, task.replica)) for task in tasks]
    bar = tqdm(total=len(tasks), initial=len(tasks) - records.count(None), desc="episodes",
               unit="episode", disable=not progress)

    def hook_of(task: _Task):
        return frame_hooks.get((task.scene.name, task.framework)) if task.replica == 0 else None

    def finish(index: int, record: dict) -> None:
        records[index] = record
        if on_episode is not None:
            on_episode(record)
        bar.update()

    to_run = [i for i, record in enumerate(records) if record is None]
    pooled = [i for i in to_run if workers > 1 and hook_of(tasks[i]) is None]
    processes = min(workers, len(pooled)) if pooled else 1
    in_pool = set(pooled)
    try:
        for i in to_run:
            if i not in in_pool:
                finish(i, _run_task(tasks[i], policies[tasks[i].framework], config, hook_of(tasks[i])))
        if pooled:
            _run_in_workers(tasks, pooled, policies, config, processes, finish)
    except KeyboardInterrupt:
        bar.close()
        kept = [record for record in records if record is not None]
        results = _results(scenes, policies, kept, config, replicas, processes, began, partial=True)
        raise EvaluationInterrupted(results, kept) from None
    bar.close()
    return _results(scenes, policies, records, config, replicas, processes, began, partial=False)


def _run_in_workers(tasks, indices, policies, config, processes, finish) -> None:
    context = multiprocessing.get_context("spawn")  # JAX's threads do not survive a fork
    with ProcessPoolExecutor(
        processes, context, initializer=_start_worker, initargs=(policies, config)
    ) as pool:
        futures = {pool.submit(_run_task_in_worker, tasks[i]): i for i in indices}
        try:
            for future in as_completed(futures):
                finish(futures[future], future.result())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _results(scenes, policies, records, config, replicas, processes, began, partial) -> dict:
    """The results of the finished ``records`` (in task order): every framework summarised over
    the scenes whose ``replicas`` replicas all finished (all of them unless ``partial``)."""
    frameworks = {}
    for framework in policies:
        own = [record for record in records if record["framework"] == framework]
        counts: dict[str, int] = {}
        for record in own:
            counts[record["name"]] = counts.get(record["name"], 0) + 1
        complete = [record for record in own if counts[record["name"]] == replicas]
        if complete:
            frameworks[framework] = summarize_framework(framework, complete, config)
    return {
        "frameworks": frameworks,
        "partial": partial,
        "scenes": scene_lib.scenes_to_json(scenes)["scenes"],
        "settings": _jsonable(dataclasses.asdict(config)),
        "num_replicas": replicas,
        "processes": processes,
        "wall_clock_s": time.perf_counter() - began,
    }


def machine_description() -> dict:
    """What a result was measured on: the CPU, the platform, JAX's backend and the versions of
    the packages that decide the physics and the arithmetic."""
    import importlib.metadata
    import platform

    import jax

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            names = [line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    packages = ("mujoco", "mujoco-mjx", "jax", "jaxlib", "numpy", "scipy", "flax")
    return {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax_backend": jax.default_backend(),
        "versions": {name: importlib.metadata.version(name) for name in packages},
    }


# ----------------------------------------------------------------------------- Table I


def _interval(summary: dict, key: str, scale: float, digits: int) -> str:
    low, high = summary.get(f"{key}_ci") or (None, None)
    if low is None:
        return "-"
    return f"[{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def format_table(results: dict) -> str:
    """Table I (ours beside the paper's) and the further metrics, as plain text."""
    frameworks = results["frameworks"]
    present = [f for f in FRAMEWORKS if f in frameworks]
    first = frameworks[present[0]] if present else {"num_scenes": 0, "num_replicas": 0}
    scenes, replicas = first["num_scenes"], first["num_replicas"]
    threshold = 100 * results.get("settings", {}).get("disturbance_threshold", 0.01)
    lines = [
        "PARTIAL: interrupted; the scenes whose every replica finished" if results.get("partial") else "",
        f"Table I: ours on {scenes} scenes x {replicas} replicas = {scenes * replicas} episodes "
        "(95% interval over scenes and replicas), the paper's on its own 12 scenes",
        f"{'':<19}| {'success %':^26}| {'collision-free %':^18}| {'Average APD x 1e-3':^31}"
        f"| {'Average AAD (rad)':^28}",
        f"{'framework':<19}| {'ours':>6} {'paper':>6} {'interval':>11} | {'ours':>5} {'interval':>11} |"
        f" {'ours':>7} {'paper':>6} {'interval':>15} | {'ours':>5} {'paper':>5} {'interval':>15}",
    ]
    for framework in present:
        s, paper = frameworks[framework], metrics.PAPER_TABLE_I[framework]
        success = f"{100 * s['success_rate']:>6.1f} {100 * paper['success_rate']:>6.1f}"
        apd = f"{1e3 * s['avg_apd']:>7.2f} {1e3 * paper['avg_apd']:>6.2f}"
        aad = f"{s['avg_aad']:>5.2f} {paper['avg_aad']:>5.2f}"
        lines.append(
            f"{FRAMEWORK_LABELS[framework]:<19}|"
            f" {success} {_interval(s, 'success_rate', 100, 0):>11} |"
            f" {100 * s['collision_free_success_rate']:>5.1f}"
            f" {_interval(s, 'collision_free_success_rate', 100, 0):>11} |"
            f" {apd} {_interval(s, 'avg_apd', 1e3, 1):>15} |"
            f" {aad} {_interval(s, 'avg_aad', 1, 2):>15}"
        )
    lines += [
        f"collision-free: the goal reached and no obstacle moved more than {threshold:g} cm",
        "",
        "Further metrics (means over scenes and replicas)",
        f"{'framework':<19}| {'pos err cm':>10} {'yaw err':>8} {'strikes':>8} {'path m':>7}"
        f" {'plan ms':>8} {'episode s':>10} {f'moved >{threshold:g}cm':>11} {'not executed':>13}",
    ]
    for framework in present:
        s = frameworks[framework]
        planning = s.get("mean_planning_time_s")
        lines.append(
            f"{FRAMEWORK_LABELS[framework]:<19}| {100 * s['mean_final_position_error']:>10.2f}"
            f" {s['mean_final_yaw_error']:>8.2f} {s['mean_strikes']:>8.1f} {s['mean_path_length']:>7.3f}"
            f" {'-' if planning is None else f'{1e3 * planning:.1f}':>8} {s['mean_wall_clock_s']:>10.2f}"
            f" {100 * s['disturbed_fraction']:>10.0f}%"
            f" {s['mean_unreachable_strikes'] + s['mean_blocked_strikes']:>13.2f}"
        )
    lines.append(
        "pos/yaw err: target to goal at the end; path: the target's; moved: episodes in which an "
        "obstacle moved more than that; not executed: strikes per episode out of reach or onto an "
        "obstacle"
    )
    if replicas > 1:
        lines += ["", "Scenes whose replicas spread most in APD x 1e-3 (mean, min to max)"]
        for framework in present:
            spread = sorted(
                frameworks[framework]["per_scene"], key=lambda s: s["apd_max"] - s["apd_min"], reverse=True
            )[:3]
            worst = ", ".join(
                f"{s['name']} {1e3 * s['apd']:.1f} ({1e3 * s['apd_min']:.1f} to {1e3 * s['apd_max']:.1f})"
                for s in spread
            )
            lines.append(f"{FRAMEWORK_LABELS[framework]:<19}| {worst}")
    return "\n".join(lines).lstrip("\n")


# ----------------------------------------------------------------------------- files


def write_json(path, results: dict) -> None:
    with atomic_path(Path(path)) as temporary:
        # Compact: a results file holds every replica of every scene.
        text = json.dumps(results, separators=(",", ":"), allow_nan=False)
        temporary.write_text(text + "\n", encoding="utf-8")


# ----------------------------------------------------------------------------- figures


def _footprint_patch(shape: str, size, pose, **style):
    from matplotlib.patches import Circle, Polygon

    if shape == "cylinder":
        return Circle(pose[:2], size[0], **style)
    return Polygon(scene_lib.box_corners(pose[:2], pose[2], size[0], size[1]), closed=True, **style)


def draw_episode(ax, scene: Scene, scene_summary: dict) -> None:
    """One panel in the manner of the paper's Fig. 5, top-down, robot at the bottom: replica 0
    (the scene as written) drawn, the figures over all replicas in the title."""
    record = scene_summary["replicas"][0]
    h = TABLE_HALF_EXTENT
    ax.add_patch(_footprint_patch("cuboid", (2 * h, 2 * h), (0, 0, 0), fc="#f4efe6", ec="#8c7b65", lw=1))
    for obstacle, final in zip(scene.obstacles, record["obstacles_final"]):
        ax.add_patch(
            _footprint_patch(
                obstacle.shape, obstacle.size, obstacle.pose, fc="#4caf50", ec="#2e7d32", alpha=0.85
            )
        )
        ax.add_patch(_footprint_patch(obstacle.shape, obstacle.size, final, fill=False, ec="#d32f2f", lw=1.3))
    size = scene.target_size
    ax.add_patch(_footprint_patch("cuboid", size, record["goal"], fill=False, ec="#d32f2f", ls="--", lw=0.8))
    ax.add_patch(
        _footprint_patch("cuboid", size, record["target_start"], fill=False, ec="#555555", ls=":", lw=0.8)
    )
    ax.add_patch(
        _footprint_patch("cuboid", size, record["target_final"], fc="#1e88e5", alpha=0.25, ec="#1e88e5", lw=1)
    )
    planned = np.asarray(record.get("planned_path") or np.zeros((0, 2)))
    if len(planned):
        ax.plot(planned[:, 0], planned[:, 1], "-o", color="#1565c0", lw=1.2, ms=2.2, zorder=4)
    executed = np.asarray(record["executed_path"])
    ax.plot(executed[:, 0], executed[:, 1], "-", color="#fb8c00", lw=1.6, zorder=5)
    ax.plot(*record["target_start"][:2], "o", color="black", ms=4.5, zorder=6)
    ax.plot(*record["goal"][:2], "o", color="#d32f2f", ms=4.5, zorder=6)
    ax.set_xlim(-h - 0.01, h + 0.01)
    ax.set_ylim(-h - 0.01, h + 0.01)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    count = scene_summary["num_replicas"]
    successes = round(count * scene_summary["success_rate"])
    collision_free = round(count * scene_summary["collision_free_success_rate"])
    ax.set_title(
        f"{scene.name} | {FRAMEWORK_LABELS[record['framework']]}\n"
        f"success {successes}/{count}, collision-free {collision_free}/{count}\n"
        f"mean APD {1e3 * scene_summary['apd']:.1f} mm, {scene_summary['strikes']:.1f} strikes",
        fontsize=7.5,
        color="#1b5e20" if collision_free == count else "#b71c1c",
    )


def draw_grid(path, scenes: Sequence[Scene], results: dict) -> None:
    """Every scene's episodes (one panel per framework, side by side) in one PNG grid; the PNG's
    Description names the command that made it, where the results give one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    frameworks = [f for f in FRAMEWORKS if f in results["frameworks"]]
    per_scene = {f: {r["name"]: r for r in results["frameworks"][f]["per_scene"]} for f in frameworks}
    scenes_per_row = 3 if len(frameworks) > 1 else 4
    columns = scenes_per_row * len(frameworks)
    rows = math.ceil(len(scenes) / scenes_per_row)
    figure, axes = plt.subplots(rows, columns, figsize=(2.6 * columns, 3.0 * rows + 0.7), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for index, scene in enumerate(scenes):
        row, first = divmod(index, scenes_per_row)
        for offset, framework in enumerate(frameworks):
            ax = axes[row, first * len(frameworks) + offset]
            ax.axis("on")
            draw_episode(ax, scene, per_scene[framework][scene.name])
    legend = [
        Patch(fc="#4caf50", ec="#2e7d32", label="obstacle before"),
        Patch(fill=False, ec="#d32f2f", label="obstacle after"),
        Line2D([], [], color="#1565c0", marker="o", ms=3, label="A* path"),
        Line2D([], [], color="#fb8c00", lw=2, label="executed path"),
        Line2D([], [], color="black", marker="o", ls="", label="start"),
        Line2D([], [], color="#d32f2f", marker="o", ls="", label="goal"),
        Patch(fc="#1e88e5", alpha=0.35, ec="#1e88e5", label="target at the end"),
        Patch(fill=False, ec="#d32f2f", ls="--", label="target at the goal"),
    ]
    legend_rows = 1 if columns >= 6 else 2
    figure.legend(
        handles=legend,
        loc="lower center",
        ncol=math.ceil(len(legend) / legend_rows),
        fontsize=9,
        frameon=False,
    )
    figure.tight_layout(rect=(0, 0.3 * legend_rows / (3.0 * rows + 0.7), 1, 1))
    with atomic_path(Path(path)) as temporary:
        figure.savefig(
            temporary, dpi=90, format="png", metadata={"Description": results.get("command", "")}
        )
    plt.close(figure)


# ----------------------------------------------------------------------------- videos


class VideoRecorder:
    """A frame hook that renders every ``every``-th call from the model's "side" camera (the
    environment calls it every 4 substeps, 20 ms: every 2nd call gives 25 frames a second).

    Rendering needs an OpenGL backend, chosen through MUJOCO_GL before MuJoCo is imported (a
    backend that does not work can abort the process); ``evaluate.py`` finds one first.
    """

    def __init__(self, width: int = 400, height: int = 300, camera: str = "side", every: int = 2):
        self.width, self.height, self.camera, self.every = width, height, camera, every
        self.frames: list[np.ndarray] = []
        self._calls = 0
        self._renderer = None

    def __call__(self, model, data) -> None:
        import mujoco

        self._calls += 1
        if (self._calls - 1) % self.every:
            return
        if self._renderer is None:
            self._renderer = mujoco.Renderer(model, self.height, self.width)
        self._renderer.update_scene(data, camera=self.camera)
        self.frames.append(self._renderer.render().copy())

    def save(self, path, fps: int = 25) -> Path:
        """Write the frames to ``path``: MP4 where ffmpeg exists, else a GIF beside it."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if not self.frames:
            raise ValueError("no frames were recorded")
        path = Path(path)
        if path.suffix == ".mp4" and shutil.which("ffmpeg") is None:
            path = path.with_suffix(".gif")
        with atomic_path(path) as temporary:
            if path.suffix == ".mp4":
                import matplotlib

                matplotlib.use("Agg")
                import matplotlib.pyplot as plt
                from matplotlib.animation import FFMpegWriter

                figure = plt.figure(figsize=(self.width / 100, self.height / 100), dpi=100)
                axes = figure.add_axes((0, 0, 1, 1))
                axes.axis("off")
                image = axes.imshow(self.frames[0])
                writer = FFMpegWriter(fps=fps)
                with writer.saving(figure, str(temporary), dpi=100):
                    for frame in self.frames:
                        image.set_data(frame)
                        writer.grab_frame()
                plt.close(figure)
            else:
                from PIL import Image

                images = [Image.fromarray(frame) for frame in self.frames]
                images[0].save(
                    temporary,
                    format="GIF",
                    save_all=True,
                    append_images=images[1:],
                    duration=1000 // fps,
                    loop=0,
                )
        return path
