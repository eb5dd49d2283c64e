"""A* over a scene: the planner's clearance widens the collision radii and the detour."""


import numpy as np

from mjx_strike import evaluation
from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.scene.io import load_scenes


def test_planner_clearance_widens_the_collision_radii_and_the_detour():
    scene = load_scenes(evaluation.SCENES_PATH)[2]  # start and goal outside the radii
    centers, radii = evaluation.collision_model(scene)
    _, widened = evaluation.collision_model(scene, clearance=0.02)
    np.testing.assert_allclose(widened, radii + 0.02)
    paper = evaluation.EvaluationConfig(planner_collision_weight=1.0, planner_clearance=0.0)
    ours = evaluation.EvaluationConfig()

    def closest_approach(config):
        # The planned path, sampled every millimetre, against the radii of the paper's cost.
        path = evaluation.plan_path(scene, config).path
        points = np.concatenate([np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:])])
        return np.min(np.linalg.norm(points[:, None] - centers[None], axis=-1) - radii[None])

    # The paper's cost cuts into a collision radius of this scene; ours keeps out of them.
    assert closest_approach(paper) < -0.01
    assert closest_approach(ours) > -1e-3


def test_planner_margin_keeps_the_path_off_the_table_edge():
    scene = load_scenes(evaluation.SCENES_PATH)[6]  # s07: its default path runs 5.5 cm from the edge

    def closest_to_edge(config):
        # Start and goal are the scene's; the waypoints between them are the planner's nodes.
        inner = evaluation.plan_path(scene, config).path[1:-1]
        return TABLE_HALF_EXTENT - np.abs(inner).max()

    default = closest_to_edge(evaluation.EvaluationConfig())
    assert evaluation.EvaluationConfig().planner_margin <= default + 1e-9 < 0.06
    assert closest_to_edge(evaluation.EvaluationConfig(planner_margin=0.06)) >= 0.06 - 1e-9
