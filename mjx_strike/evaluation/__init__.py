"""Evaluation of the two frameworks in plain MuJoCo with the whole arm: scene sets, the planner,
episodes, the run over replicas, metrics, Table I, figures and videos.

The names below are the evaluation's public interface, each loaded from the module named beside
it on first use (so that ``mjx_strike.evaluation.frameworks`` can be read without MuJoCo).
"""

import importlib

_EXPORTS = {
    "FRAMEWORKS": "frameworks",
    "FRAMEWORK_AGENTS": "frameworks",
    "FRAMEWORK_LABELS": "frameworks",
    "EvaluationConfig": "config",
    "run_astar_lowlevel": "episodes",
    "run_global": "episodes",
    "draw_grid": "figures",
    "collision_model": "planner",
    "plan_path": "planner",
    "straight_path_blocked": "planner",
    "format_table": "report",
    "machine_description": "report",
    "write_json": "report",
    "EvaluationInterrupted": "runner",
    "evaluate": "runner",
    "SCENES_PATH": "scene_sets",
    "check_scenes": "scene_sets",
    "make_scenes": "scene_sets",
    "VideoRecorder": "video",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"mjx_strike.evaluation.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'mjx_strike.evaluation' has no attribute {name!r}")
