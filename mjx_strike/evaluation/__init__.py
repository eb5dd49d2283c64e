"""Evaluation of the two frameworks in plain MuJoCo with the whole arm: scene sets, the planner,
episodes, the run over replicas, metrics, Table I, figures and videos.

The names below are the evaluation's public interface, each loaded from the module named beside
it on first use (so that ``mjx_strike.evaluation.frameworks`` can be read without MuJoCo).
"""

from mjx_strike.lazy import lazy_attributes

# Name -> module; the same kind of table as in the other lazily loaded package (lazy.py).
_EXPORTS = {
    "FRAMEWORKS": "mjx_strike.evaluation.frameworks",
    "FRAMEWORK_AGENTS": "mjx_strike.evaluation.frameworks",
    "FRAMEWORK_LABELS": "mjx_strike.evaluation.frameworks",
    "EvaluationConfig": "mjx_strike.evaluation.config",
    "run_astar_lowlevel": "mjx_strike.evaluation.episodes",
    "run_global": "mjx_strike.evaluation.episodes",
    "draw_grid": "mjx_strike.evaluation.figures",
    "collision_model": "mjx_strike.evaluation.planner",
    "plan_path": "mjx_strike.evaluation.planner",
    "straight_path_blocked": "mjx_strike.evaluation.planner",
    "format_table": "mjx_strike.evaluation.report",
    "machine_description": "mjx_strike.evaluation.report",
    "write_json": "mjx_strike.evaluation.report",
    "EvaluationInterrupted": "mjx_strike.evaluation.runner",
    "evaluate": "mjx_strike.evaluation.runner",
    "SCENES_PATH": "mjx_strike.evaluation.scene_sets",
    "check_scenes": "mjx_strike.evaluation.scene_sets",
    "make_scenes": "mjx_strike.evaluation.scene_sets",
    "VideoRecorder": "mjx_strike.evaluation.video",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_attributes(__name__, _EXPORTS)
