"""Evaluation scene sets: the shipped scenes and the random-scene generator."""


import numpy as np
import pytest

from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.decision.planner import collision_model, plan_path, straight_path_blocked
from mjx_strike.evaluation.scene_sets import (
    BESIDE_MARGIN,
    EDGE_GOAL_DISTANCE,
    EDGE_KINDS,
    SCENES_PATH,
    TOUCHING_GAP,
    VALIDATION_KINDS,
    check_scenes,
    make_edge_scenes,
    make_scenes,
    make_validation_scenes,
    scene_set,
)
from mjx_strike.scene.io import load_scenes
from mjx_strike.scene.schema import footprints_overlap


def test_shipped_scenes_block_most_straight_paths():
    scenes = load_scenes(SCENES_PATH)
    assert [s.name for s in scenes] == [f"s{i:02d}" for i in range(1, 13)]
    assert sum(straight_path_blocked(s) for s in scenes) >= 9
    assert {o.shape for s in scenes for o in s.obstacles} == {"cube", "cuboid", "cylinder"}
    check_scenes(scenes)
    for scene in scenes:
        plan = plan_path(scene)
        np.testing.assert_allclose(plan.waypoints[-1], scene.goal[:2])


def test_make_scenes_is_reproducible_and_blocks_as_asked():
    first, again = make_scenes(4, seed=7), make_scenes(4, seed=7)
    assert first == again and [s.name for s in first] == ["r01", "r02", "r03", "r04"]
    assert make_scenes(4, seed=8) != first
    assert all(
        straight_path_blocked(s) for s in make_scenes(3, 1, blocked_fraction=1.0)
    )
    assert not any(
        straight_path_blocked(s) for s in make_scenes(3, 1, blocked_fraction=0.0)
    )


def _segment_distance(start, goal, point):
    start, goal, point = map(np.asarray, (start, goal, point))
    line = goal - start
    fraction = np.clip((point - start) @ line / (line @ line), 0.0, 1.0)
    return float(np.linalg.norm(point - (start + fraction * line)))


def drawn_reproducibly(make, prefix: str, count: int, seed: int):
    """``make(count, seed)``'s scenes, checked valid, named prefix01..., the same for the seed and
    others for another."""
    scenes = make(count, seed=seed)
    assert [s.name for s in scenes] == [f"{prefix}{i:02d}" for i in range(1, count + 1)]
    assert make(count, seed=seed) == scenes and make(count, seed=seed + 1) != scenes
    check_scenes(scenes)
    return scenes


def test_validation_scenes_are_the_layouts_training_never_draws():
    """Each kind in turn: an obstacle just outside its collision radius of the straight path
    (training's blocking ones stand well inside it), a goal 5-12 cm from an edge, two obstacles
    whose footprints are a millimetre apart; valid, with an A* path, the same for the same seed."""
    scenes = drawn_reproducibly(make_validation_scenes, "v", 12, seed=4)
    for index, scene in enumerate(scenes):
        plan_path(scene)
        kind = VALIDATION_KINDS[index % 3]
        first, second = scene.obstacles
        if kind == "beside":
            radius = float(collision_model(scene)[1][0])
            distance = _segment_distance(scene.target_pose[:2], scene.goal[:2], first.pose[:2])
            assert radius <= distance <= radius + BESIDE_MARGIN[1] + 1e-9
        elif kind == "edge_goal":
            from_edge = TABLE_HALF_EXTENT - max(abs(scene.goal[0]), abs(scene.goal[1]))
            assert EDGE_GOAL_DISTANCE[0] - 1e-9 <= from_edge <= EDGE_GOAL_DISTANCE[1] + 1e-9
        else:
            assert first.pose[2] == second.pose[2]
            gap = np.linalg.norm(np.subtract(first.pose[:2], second.pose[:2]))
            reach = sum(o.size[0] if o.shape == "cylinder" else o.size[0] / 2 for o in (first, second))
            assert gap == pytest.approx(reach + TOUCHING_GAP, abs=1e-9)
            assert not footprints_overlap(first.footprint, second.footprint)
    with pytest.raises(ValueError, match="--validation needs at least 1 scene"):
        scene_set(validation=0)
    assert scene_set(validation=3, seed=4) == scenes[:3]


def _from_edges(xy) -> np.ndarray:
    """How far a centre is from the table's two nearest edges, the nearest first."""
    return np.sort(TABLE_HALF_EXTENT - np.abs(np.asarray(xy[:2])))


def test_edge_scenes_bring_the_target_near_the_edge_past_an_obstacle():
    """Each kind in turn: the target starting near a corner (5-12 cm from both edges), the goal
    5-12 cm from an edge, the goal near a corner; an obstacle on the straight path between; valid,
    with an A* path, the same for the same seed."""
    low, high = EDGE_GOAL_DISTANCE[0] - 1e-9, EDGE_GOAL_DISTANCE[1] + 1e-9
    scenes = drawn_reproducibly(make_edge_scenes, "e", 9, seed=3)
    for index, scene in enumerate(scenes):
        plan_path(scene)
        kind = EDGE_KINDS[index % 3]
        near = scene.target_pose if kind == "corner_start" else scene.goal
        edges = _from_edges(near)
        assert low <= edges[0] <= high, (kind, edges)
        if kind != "edge_goal":
            assert edges[1] <= high, (kind, edges)
        first = scene.obstacles[0]
        assert _segment_distance(scene.target_pose[:2], scene.goal[:2], first.pose[:2]) < 1e-9
        assert straight_path_blocked(scene)
    with pytest.raises(ValueError, match="--edge needs at least 1 scene"):
        scene_set(edge=0)
    assert scene_set(edge=2, seed=3) == scenes[:2]
