"""Evaluation of the two frameworks in plain MuJoCo with the whole arm: scene sets, the planner,
episodes, the run over replicas, metrics, Table I, figures and videos.

The names below are the evaluation's public interface; each lives in the module named beside it.
"""

from mjx_strike.evaluation.config import FRAMEWORK_AGENTS, FRAMEWORK_LABELS, FRAMEWORKS, EvaluationConfig
from mjx_strike.evaluation.episodes import run_astar_lowlevel, run_global
from mjx_strike.evaluation.figures import draw_grid
from mjx_strike.evaluation.planner import collision_model, plan_path, straight_path_blocked
from mjx_strike.evaluation.report import format_table, machine_description, write_json
from mjx_strike.evaluation.runner import EvaluationInterrupted, evaluate
from mjx_strike.evaluation.scene_sets import SCENES_PATH, check_scenes, make_scenes
from mjx_strike.evaluation.video import VideoRecorder

__all__ = [
    "FRAMEWORKS",
    "FRAMEWORK_AGENTS",
    "FRAMEWORK_LABELS",
    "SCENES_PATH",
    "EvaluationConfig",
    "EvaluationInterrupted",
    "VideoRecorder",
    "check_scenes",
    "collision_model",
    "draw_grid",
    "evaluate",
    "format_table",
    "machine_description",
    "make_scenes",
    "plan_path",
    "run_astar_lowlevel",
    "run_global",
    "straight_path_blocked",
    "write_json",
]
