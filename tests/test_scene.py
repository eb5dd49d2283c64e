import copy
import dataclasses
import json
import math
import os

import numpy as np
import pytest

from mjx_strike.evaluation.scene_sets import make_scenes
from mjx_strike.scene.io import load_scenes, save_scenes, scenes_from_json, scenes_to_json
from mjx_strike.scene.schema import (
    OBSTACLE_SIZE_RANGES,
    TABLE_HALF_EXTENT,
    BoxFootprint,
    CircleFootprint,
    SceneError,
    box_corners,
    footprint_polygon,
    footprints_overlap,
    validate_scene,
)

BASE_SCENE = {
    "name": "s01",
    "target": {"size": [0.10, 0.09, 0.03], "pose": [-0.15, -0.15, 0.0]},
    "goal": [0.15, 0.15, 0.5],
    "obstacles": [
        {"shape": "cube", "size": [0.05, 0.05, 0.04], "pose": [0.0, 0.0, 0.3], "mass": 0.1},
        {"shape": "cylinder", "size": [0.025, 0.04], "pose": [0.1, -0.05, 0.0]},
        {"shape": "cuboid", "size": [0.08, 0.04, 0.05], "pose": [-0.12, 0.12, 1.0]},
    ],
    "friction": 1.1,
    "target_mass": 0.2,
}


def base_file():
    return {"scenes": [copy.deepcopy(BASE_SCENE)]}


def box(x, y, yaw, length, breadth):
    return footprint_polygon("cuboid", (length, breadth, 0.03), (x, y, yaw))


def circle(x, y, radius):
    return footprint_polygon("cylinder", (radius, 0.03), (x, y, 0.0))


# ----------------------------------------------------------------------------- round trip


def test_dict_round_trip_is_exact():
    scenes = scenes_from_json(base_file())
    assert scenes_to_json(scenes) == base_file()
    assert scenes_from_json(scenes_to_json(scenes)) == scenes
    scene = scenes[0]
    assert scene.target_size == (0.10, 0.09, 0.03)
    assert all(isinstance(value, float) for value in scene.goal)
    assert scene.obstacles[0].mass == 0.1 and scene.obstacles[1].mass is None


def test_file_round_trip_is_exact(tmp_path):
    sampled = make_scenes(10, seed=0)
    with_options = dataclasses.replace(sampled[0], name="opts", friction=0.7, target_mass=0.15)
    scenes = scenes_from_json(base_file()) + sampled + [with_options]
    path = tmp_path / "scenes.json"
    save_scenes(path, scenes)
    assert load_scenes(path) == scenes
    assert json.loads(path.read_text()) == scenes_to_json(scenes)


def test_empty_scene_list_round_trips(tmp_path):
    path = tmp_path / "empty.json"
    save_scenes(path, [])
    assert load_scenes(path) == []


def test_integer_numbers_load_as_floats():
    data = base_file()
    data["scenes"][0]["obstacles"][0]["pose"] = [0, 0, 0]
    pose = scenes_from_json(data)[0].obstacles[0].pose
    assert pose == (0.0, 0.0, 0.0) and all(type(value) is float for value in pose)


# ----------------------------------------------------------------------------- invalid scenes


def set_at(path, value):
    def mutate(data):
        *parents, last = path
        node = data
        for key in parents:
            node = node[key]
        node[last] = value

    return mutate


def delete_at(path):
    def mutate(data):
        *parents, last = path
        node = data
        for key in parents:
            node = node[key]
        del node[last]

    return mutate


def duplicate_scene(data):
    data["scenes"].append(copy.deepcopy(data["scenes"][0]))


S = ("scenes", 0)
INVALID_CASES = [
    # missing fields
    (delete_at((*S, "name")), "scenes[0]: name: missing field"),
    (delete_at((*S, "goal")), "scene 's01': goal: missing field"),
    (delete_at((*S, "target", "size")), "scene 's01': target.size: missing field"),
    (delete_at((*S, "obstacles", 0, "pose")), "scene 's01': obstacles[0].pose: missing field"),
    (delete_at(("scenes",)), "scene file: scenes: missing field"),
    # unknown fields, at every level
    (set_at(("version",), 2), "scene file: version: unknown field"),
    (set_at((*S, "colour"), "red"), "scene 's01': colour: unknown field"),
    (set_at((*S, "target", "mass"), 0.2), "scene 's01': target.mass: unknown field"),
    (set_at((*S, "obstacles", 2, "friction"), 1.0), "scene 's01': obstacles[2].friction: unknown field"),
    # wrong types and lengths
    (set_at(("scenes",), {}), "scene file: scenes: expected a list"),
    (set_at((*S,), [1, 2]), "scenes[0]: scene: expected an object"),
    (set_at((*S, "name"), 5), "scenes[0]: name: expected a non-empty string"),
    (set_at((*S, "name"), ""), "scenes[0]: name: expected a non-empty string"),
    (set_at((*S, "target"), [0.1, 0.1, 0.03]), "scene 's01': target: expected an object"),
    (set_at((*S, "goal"), "north"), "scene 's01': goal: expected a list of numbers"),
    (set_at((*S, "goal"), [0.1, 0.1]), "scene 's01': goal: expected 3 numbers [x, y, yaw], got 2"),
    (set_at((*S, "target", "size"), [0.1, 0.09]), "scene 's01': target.size: expected 3 numbers"),
    (set_at((*S, "obstacles"), "none"), "scene 's01': obstacles: expected a list"),
    (set_at((*S, "obstacles", 1), 3), "scene 's01': obstacles[1]: expected an object"),
    (set_at((*S, "obstacles", 0, "pose"), [0.0, "a", 0.0]), "scene 's01': obstacles[0].pose: y: expected a number"),
    (set_at((*S, "obstacles", 0, "pose"), [0.0, True, 0.0]), "scene 's01': obstacles[0].pose: y: expected a number"),
    (set_at((*S, "obstacles", 1, "size"), [0.025, 0.04, 0.04]), "scene 's01': obstacles[1].size: expected 2 numbers"),
    (set_at((*S, "seed"), 7), "scene 's01': seed: unknown field"),
    (set_at((*S, "friction"), "high"), "scene 's01': friction: expected a number"),
    # non-finite numbers
    (set_at((*S, "goal"), [float("nan"), 0.0, 0.0]), "scene 's01': goal: x: nan is not finite"),
    (set_at((*S, "target", "pose"), [0.0, float("inf"), 0.0]), "scene 's01': target.pose: y: inf is not finite"),
    (set_at((*S, "obstacles", 0, "pose"), [0.0, 0.0, 10**400]), "scene 's01': obstacles[0].pose: yaw: inf is not finite"),
    # shapes and sizes
    (set_at((*S, "obstacles", 1, "shape"), "sphere"), "scene 's01': obstacles[1].shape: unknown shape 'sphere'"),
    (set_at((*S, "target", "size"), [0.2, 0.09, 0.03]), "scene 's01': target.size: length 0.2 is outside [0.08, 0.12]"),
    (set_at((*S, "target", "size"), [0.1, 0.09, 0.01]), "scene 's01': target.size: height 0.01 is outside [0.02, 0.05]"),
    (set_at((*S, "obstacles", 1, "size"), [0.2, 0.04]), "scene 's01': obstacles[1].size: radius 0.2 is outside [0.015, 0.05]"),
    (set_at((*S, "obstacles", 2, "size"), [0.08, 0.04, 0.1]), "scene 's01': obstacles[2].size: height 0.1 is outside [0.02, 0.08]"),
    (set_at((*S, "obstacles", 2, "size"), [0.08, 0.02, 0.05]), "scene 's01': obstacles[2].size: breadth 0.02 is outside"),
    (set_at((*S, "obstacles", 0, "size"), [0.05, 0.06, 0.04]), "scene 's01': obstacles[0].size: a cube needs length == breadth"),
    # off the table (the rotated cube fits only when axis aligned)
    (set_at((*S, "target", "pose"), [-0.22, -0.15, 0.0]), "scene 's01': target.pose: footprint leaves the table"),
    (set_at((*S, "obstacles", 1, "pose"), [0.24, -0.05, 0.0]), "scene 's01': obstacles[1].pose: footprint leaves the table"),
    (set_at((*S, "obstacles", 0, "pose"), [0.22, 0.0, math.pi / 4]), "scene 's01': obstacles[0].pose: footprint leaves the table"),
    # overlaps
    (set_at((*S, "obstacles", 0, "pose"), [-0.12, -0.12, 0.0]), "scene 's01': obstacles[0].pose: footprint overlaps target"),
    (set_at((*S, "obstacles", 1, "pose"), [0.04, 0.0, 0.0]), "scene 's01': obstacles[1].pose: footprint overlaps obstacles[0]"),
    (set_at((*S, "obstacles", 2, "pose"), [0.07, -0.05, 0.0]), "scene 's01': obstacles[2].pose: footprint overlaps obstacles[1]"),
    # goal
    (set_at((*S, "goal"), [0.24, 0.15, 0.0]), "scene 's01': goal: the target's footprint at the goal leaves the table"),
    (set_at((*S, "goal"), [0.0, 0.05, 0.0]), "scene 's01': goal: the target's footprint at the goal overlaps obstacles[0]"),
    # physical parameters
    (set_at((*S, "friction"), 0.0), "scene 's01': friction: must be positive"),
    (set_at((*S, "friction"), -1.0), "scene 's01': friction: must be positive"),
    (set_at((*S, "target_mass"), 0), "scene 's01': target_mass: must be positive"),
    (set_at((*S, "obstacles", 0, "mass"), -0.1), "scene 's01': obstacles[0].mass: must be positive"),
    # one file, one name per scene
    (duplicate_scene, "scene 's01': name: duplicate of scenes[0]"),
]


@pytest.mark.parametrize("mutate, expected", INVALID_CASES, ids=[expected for _, expected in INVALID_CASES])
def test_invalid_scene_is_refused_naming_scene_and_field(mutate, expected, tmp_path):
    data = base_file()
    mutate(data)
    with pytest.raises(SceneError) as refused:
        scenes_from_json(data)
    assert expected in str(refused.value)
    # Through a file the message also names the file.
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneError, match="bad.json"):
        load_scenes(path)


def test_base_scene_is_valid():
    validate_scene(scenes_from_json(base_file())[0])


@pytest.mark.parametrize("text", ['{"scenes": [{"name": "s01", "target": {"si', "", "not json", '{"scenes": [}'])
def test_malformed_json_file_names_the_file(text, tmp_path):
    path = tmp_path / "truncated.json"
    path.write_text(text)
    with pytest.raises(SceneError, match="truncated.json.*not a valid JSON"):
        load_scenes(path)


def test_truncated_saved_file_is_refused(tmp_path):
    path = tmp_path / "scenes.json"
    save_scenes(path, scenes_from_json(base_file()))
    path.write_text(path.read_text()[:-20])
    with pytest.raises(SceneError, match="scenes.json"):
        load_scenes(path)


def test_validate_scene_alone_checks_dataclasses():
    scene = scenes_from_json(base_file())[0]
    with pytest.raises(SceneError, match=r"scene 's01': goal: the target's footprint at the goal leaves"):
        validate_scene(dataclasses.replace(scene, goal=(0.3, 0.0, 0.0)))
    with pytest.raises(SceneError, match=r"scene 's01': target.pose: expected 3 numbers"):
        validate_scene(dataclasses.replace(scene, target_pose=[-0.15, -0.15, 0.0]))
    with pytest.raises(SceneError, match=r"scene 's01': obstacles: expected a tuple of Obstacle"):
        validate_scene(dataclasses.replace(scene, obstacles=[scene.obstacles[0]]))
    with pytest.raises(SceneError, match="expected a Scene"):
        validate_scene(BASE_SCENE)


# ----------------------------------------------------------------------------- geometry


def test_box_corners_and_footprints():
    corners = box_corners((0.1, -0.1), math.pi / 2, 0.08, 0.04)
    np.testing.assert_allclose(corners, [[0.08, -0.06], [0.08, -0.14], [0.12, -0.14], [0.12, -0.06]], atol=1e-12)
    assert isinstance(footprint_polygon("cube", (0.05, 0.05, 0.04), (0, 0, 0)), BoxFootprint)
    assert isinstance(footprint_polygon("cylinder", (0.025, 0.04), (0, 0, 0)), CircleFootprint)
    with pytest.raises(SceneError, match="unknown shape"):
        footprint_polygon("sphere", (0.02,), (0, 0, 0))


def test_rotated_boxes_touching_vs_overlapping_vs_separated():
    square = box(0.0, 0.0, 0.0, 0.1, 0.1)
    # A diamond whose left corner touches the square's right edge.
    touch_x = 0.05 + 0.05 * math.sqrt(2.0)
    assert not footprints_overlap(square, box(touch_x, 0.0, math.pi / 4, 0.1, 0.1))
    assert footprints_overlap(square, box(touch_x - 1e-6, 0.0, math.pi / 4, 0.1, 0.1))
    assert not footprints_overlap(square, box(touch_x + 1e-3, 0.0, math.pi / 4, 0.1, 0.1))
    # Two rotated boxes sharing an edge touch without overlapping.
    assert not footprints_overlap(box(0.0, 0.0, 0.7, 0.1, 0.04), box(-0.04 * math.sin(0.7), 0.04 * math.cos(0.7), 0.7, 0.1, 0.04))
    # Parallel thin boxes at 45 degrees: bounding boxes overlap, the boxes do not.
    thin = box(0.0, 0.0, math.pi / 4, 0.1, 0.02)
    assert not footprints_overlap(thin, box(0.04, -0.04, math.pi / 4, 0.1, 0.02))
    assert footprints_overlap(thin, box(0.01, -0.01, math.pi / 4, 0.1, 0.02))
    # One inside the other.
    assert footprints_overlap(square, box(0.0, 0.0, 1.0, 0.02, 0.02))


def test_box_circle_overlap():
    square = box(0.0, 0.0, 0.0, 0.1, 0.1)
    assert footprints_overlap(square, circle(0.06, 0.06, 0.02))  # reaches past the corner
    assert not footprints_overlap(square, circle(0.065, 0.065, 0.02))  # bounding boxes overlap, shapes do not
    assert footprints_overlap(circle(0.065, 0.065, 0.022), square)  # argument order does not matter
    assert not footprints_overlap(square, circle(0.07, 0.0, 0.02))  # touching the edge
    assert footprints_overlap(square, circle(0.07 - 1e-6, 0.0, 0.02))
    assert footprints_overlap(square, circle(0.01, 0.0, 0.015))  # centre inside
    diamond = box(0.0, 0.0, math.pi / 4, 0.1, 0.1)
    edge_distance = 0.05 + 0.02  # from the centre along the normal of an edge, at 45 degrees
    tangent = circle(edge_distance / math.sqrt(2.0), edge_distance / math.sqrt(2.0), 0.02)
    assert not footprints_overlap(diamond, tangent)
    assert footprints_overlap(diamond, circle(0.06, 0.0, 0.02))


def test_circle_circle_overlap():
    assert not footprints_overlap(circle(0.0, 0.0, 0.02), circle(0.05, 0.0, 0.03))
    assert footprints_overlap(circle(0.0, 0.0, 0.02), circle(0.05 - 1e-6, 0.0, 0.03))
    assert not footprints_overlap(circle(0.0, 0.0, 0.02), circle(0.04, 0.04, 0.03))


def test_objects_may_touch_the_table_edge():
    data = base_file()
    data["scenes"][0]["obstacles"][1]["pose"] = [TABLE_HALF_EXTENT - 0.025, -0.05, 0.0]
    scenes_from_json(data)


def test_size_range_constants():
    assert OBSTACLE_SIZE_RANGES["cylinder"] == {"radius": (0.015, 0.05), "height": (0.02, 0.08)}
    box = {"length": (0.03, 0.12), "breadth": (0.03, 0.12), "height": (0.02, 0.08)}
    assert OBSTACLE_SIZE_RANGES["cube"] == OBSTACLE_SIZE_RANGES["cuboid"] == box


# ----------------------------------------------------------------------------- atomic save


def test_save_leaves_only_the_file(tmp_path):
    save_scenes(tmp_path / "scenes.json", scenes_from_json(base_file()))
    assert os.listdir(tmp_path) == ["scenes.json"]


def test_failed_save_of_invalid_scene_writes_nothing(tmp_path):
    scene = scenes_from_json(base_file())[0]
    overlapping = dataclasses.replace(scene, goal=(0.0, 0.0, 0.0))
    with pytest.raises(SceneError, match="goal"):
        save_scenes(tmp_path / "scenes.json", [overlapping])
    assert os.listdir(tmp_path) == []
    with pytest.raises(SceneError, match="duplicate"):
        save_scenes(tmp_path / "scenes.json", [scene, scene])
    assert os.listdir(tmp_path) == []


def test_failed_save_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "scenes.json"
    scenes = scenes_from_json(base_file())
    save_scenes(path, scenes)
    before = path.read_text()
    with pytest.raises(SceneError):
        save_scenes(path, [dataclasses.replace(scenes[0], friction=-1.0)])

    def broken_replace(source, destination):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        save_scenes(path, [dataclasses.replace(scenes[0], friction=0.5)])
    assert path.read_text() == before
    assert os.listdir(tmp_path) == ["scenes.json"]
