"""Running an evaluation: every framework on replicas of every scene (``mjx_strike.scene.replicas``),
in worker processes if asked, summarised into the results."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from tqdm import tqdm

from mjx_strike import xla_setup
from mjx_strike.evaluation import metrics
from mjx_strike.evaluation.config import EvaluationConfig, FrameHook, Policy
from mjx_strike.evaluation.episodes import RUNNERS
from mjx_strike.evaluation.frameworks import FRAMEWORKS
from mjx_strike.evaluation.scene_sets import check_scenes
from mjx_strike.scene import io as scene_io
from mjx_strike.scene import replicas as replica_lib
from mjx_strike.scene.schema import Scene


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
    # Ctrl-C reaches every process of the terminal, and `timeout` signals its whole process
    # group: the main process alone handles them (a worker that died first would break the
    # pool under the main process while it collects what finished).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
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
    (``mjx_strike.scene.replicas``) of every scene.

    Returns ``{"frameworks": {framework: summary with "per_scene"}, "scenes": [...], ...}``;
    rates are in [0, 1], APD in metres, AAD in radians. ``frame_hooks`` maps (scene name,
    framework) to a frame hook for that scene's replica 0 (videos).

    ``workers`` > 1 runs the episodes in that many processes; the policies must then pickle
    (those of ``mjx_strike.evaluation.policies`` do). Episodes are independent and deterministic, so the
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


def worker_pool(processes: int, policies: dict[str, Policy], config: EvaluationConfig) -> ProcessPoolExecutor:
    """The worker processes of :func:`evaluate`, spawned: JAX's threads do not survive a fork."""
    # On a GPU each spawned worker would take most of the card's memory at its first JAX call,
    # starving the others and any training beside them; spawned, they inherit the setting.
    xla_setup.allocate_gpu_memory_on_demand(this_process=False)
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(processes, context, initializer=_start_worker, initargs=(policies, config))


def _run_in_workers(tasks, indices, policies, config, processes, finish) -> None:
    with worker_pool(processes, policies, config) as pool:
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
        "scenes": scene_io.scenes_to_json(scenes)["scenes"],
        "settings": _jsonable(dataclasses.asdict(config)),
        "num_replicas": replicas,
        "processes": processes,
        "wall_clock_s": time.perf_counter() - began,
    }
