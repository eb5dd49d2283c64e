"""Tabletop scenes: the table frame, object sizes, 2-D footprints, scene files, random scenes.

World frame == table frame: origin at the centre of the table top, x to the right, y away from
the robot, z up, yaw about z in radians. The table top is the plane z = 0 and spans x, y in
[-TABLE_HALF_EXTENT, TABLE_HALF_EXTENT]. Sizes are full extents in metres: boxes ("cube",
"cuboid", and the target) [length along local x, breadth along local y, height]; cylinders
[radius, height]. Poses are [x, y, yaw]; objects rest flat on the table (centre at z = height/2),
so two objects collide exactly when their footprints on the table overlap.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np

from mjx_strike.files import atomic_path

TABLE_HALF_EXTENT = 0.25

# Ranges in metres, keyed by size component in the order the size vector stores them.
TARGET_SIZE_RANGES = {"length": (0.08, 0.12), "breadth": (0.08, 0.12), "height": (0.02, 0.05)}
_BOX_OBSTACLE_SIZE_RANGES = {"length": (0.03, 0.12), "breadth": (0.03, 0.12), "height": (0.02, 0.08)}
OBSTACLE_SIZE_RANGES = {
    "cube": dict(_BOX_OBSTACLE_SIZE_RANGES),
    "cuboid": dict(_BOX_OBSTACLE_SIZE_RANGES),
    "cylinder": {"radius": (0.015, 0.05), "height": (0.02, 0.08)},
}
OBSTACLE_SHAPES = ("cube", "cuboid", "cylinder")
SHAPE_IDS = {"cube": 0, "cuboid": 1, "cylinder": 2}
BOX_SHAPES = frozenset({"cube", "cuboid"})
TARGET_SHAPE = "cuboid"

# Slack for float round-off: touching objects, sizes on a range edge, a cube's equal sides.
GEOMETRY_TOLERANCE = 1e-9


class SceneError(ValueError):
    """An invalid scene or scene file; the message names the scene and the field."""


# ----------------------------------------------------------------------------- footprints


def box_corners(center_xy: Sequence[float], yaw: float, length: float, breadth: float) -> np.ndarray:
    """Corners [4, 2] of a rotated rectangle, counter-clockwise from local (+length/2, +breadth/2)."""
    local = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]) * (0.5 * np.array([length, breadth]))
    cos, sin = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[cos, -sin], [sin, cos]])
    return np.asarray(center_xy, dtype=float) + local @ rotation.T


@dataclass(frozen=True, eq=False)
class BoxFootprint:
    """Rotated rectangle: centre [2], yaw, half extents [2] along its local x and y."""

    center: np.ndarray
    yaw: float
    half_extents: np.ndarray

    @property
    def axes(self) -> np.ndarray:
        """Rows are the unit local x and y axes in the world frame."""
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[cos, sin], [-sin, cos]])

    @property
    def corners(self) -> np.ndarray:
        return box_corners(self.center, self.yaw, *(2.0 * self.half_extents))

    @property
    def reach(self) -> float:
        """Largest |x| or |y| the footprint touches."""
        return float(np.max(np.abs(self.corners)))


@dataclass(frozen=True, eq=False)
class CircleFootprint:
    center: np.ndarray
    radius: float

    @property
    def reach(self) -> float:
        """Largest |x| or |y| the footprint touches."""
        return float(np.max(np.abs(self.center)) + self.radius)


Footprint = BoxFootprint | CircleFootprint


def footprint_polygon(shape: str, size: Sequence[float], pose: Sequence[float]) -> Footprint:
    """2-D footprint of an object: a BoxFootprint (``.corners`` [4, 2]) for "cube", "cuboid"
    (the target is a cuboid), or a CircleFootprint (``.center``, ``.radius``) for "cylinder"."""
    center = np.array(pose[:2], dtype=float)
    if shape in BOX_SHAPES:
        return BoxFootprint(center, float(pose[2]), 0.5 * np.array(size[:2], dtype=float))
    if shape == "cylinder":
        return CircleFootprint(center, float(size[0]))
    raise SceneError(f"unknown shape {shape!r} (expected one of {', '.join(OBSTACLE_SHAPES)})")


def max_boundary_distance(shape: str, size: Sequence[float]) -> float:
    """Largest distance from the centroid to the footprint boundary (half diagonal, or radius)."""
    if shape in BOX_SHAPES:
        return 0.5 * math.hypot(size[0], size[1])
    if shape == "cylinder":
        return float(size[0])
    raise SceneError(f"unknown shape {shape!r} (expected one of {', '.join(OBSTACLE_SHAPES)})")


def footprint_inside_table(footprint: Footprint, tolerance: float = GEOMETRY_TOLERANCE) -> bool:
    return footprint.reach <= TABLE_HALF_EXTENT + tolerance


def _boxes_overlap(a: BoxFootprint, b: BoxFootprint, tolerance: float) -> bool:
    # Separating axis theorem: two rectangles are disjoint iff their projections onto one of
    # the four edge normals are disjoint.
    corners_a, corners_b = a.corners, b.corners
    for axis in np.concatenate([a.axes, b.axes]):
        projected_a, projected_b = corners_a @ axis, corners_b @ axis
        depth = min(projected_a.max(), projected_b.max()) - max(projected_a.min(), projected_b.min())
        if depth <= tolerance:
            return False
    return True


def _box_circle_overlap(box: BoxFootprint, circle: CircleFootprint, tolerance: float) -> bool:
    local_center = box.axes @ (circle.center - box.center)
    closest = np.clip(local_center, -box.half_extents, box.half_extents)
    return float(np.linalg.norm(local_center - closest)) < circle.radius - tolerance


def _circles_overlap(a: CircleFootprint, b: CircleFootprint, tolerance: float) -> bool:
    return float(np.linalg.norm(a.center - b.center)) < a.radius + b.radius - tolerance


_OVERLAP_TESTS: dict[tuple[type, type], Callable[[Any, Any, float], bool]] = {
    (BoxFootprint, BoxFootprint): _boxes_overlap,
    (BoxFootprint, CircleFootprint): _box_circle_overlap,
    (CircleFootprint, BoxFootprint): lambda circle, box, tolerance: _box_circle_overlap(box, circle, tolerance),
    (CircleFootprint, CircleFootprint): _circles_overlap,
}


def footprints_overlap(a: Footprint, b: Footprint, tolerance: float = GEOMETRY_TOLERANCE) -> bool:
    """True when the interiors intersect by more than ``tolerance``; touching is not overlapping."""
    return _OVERLAP_TESTS[type(a), type(b)](a, b, tolerance)


# ----------------------------------------------------------------------------- scene data


@dataclass(frozen=True)
class Obstacle:
    shape: str
    size: tuple[float, ...]
    pose: tuple[float, float, float]
    mass: float | None = None

    @property
    def is_box(self) -> bool:
        return self.shape in BOX_SHAPES

    @property
    def shape_id(self) -> int:
        return SHAPE_IDS[self.shape]

    @property
    def height(self) -> float:
        return self.size[-1]

    @property
    def half_extents_xy(self) -> tuple[float, float]:
        """Half extents along the local x and y axes (a cylinder: its radius twice)."""
        if self.is_box:
            return (0.5 * self.size[0], 0.5 * self.size[1])
        return (self.size[0], self.size[0])

    @property
    def footprint(self) -> Footprint:
        return footprint_polygon(self.shape, self.size, self.pose)


@dataclass(frozen=True)
class Scene:
    name: str
    target_size: tuple[float, float, float]
    target_pose: tuple[float, float, float]
    goal: tuple[float, float, float]
    obstacles: tuple[Obstacle, ...]
    friction: float | None = None
    target_mass: float | None = None
    seed: int | None = None

    def target_footprint(self, pose: Sequence[float] | None = None) -> BoxFootprint:
        """The target's footprint at ``pose`` (default: its initial pose)."""
        return footprint_polygon(TARGET_SHAPE, self.target_size, self.target_pose if pose is None else pose)


# ----------------------------------------------------------------------------- validation

# A check returns a description of the problem with a value, or None when the value is fine.
Check = Callable[[Any], "str | None"]


def _number_problem(value: Any) -> str | None:
    if isinstance(value, bool) or not isinstance(value, Real):
        return f"expected a number, got {value!r}"
    if not math.isfinite(value):
        return f"{value!r} is not finite"
    return None


def _vector_check(component_names: Sequence[str]) -> Check:
    expected = f"expected {len(component_names)} numbers [{', '.join(component_names)}]"

    def check(value: Any) -> str | None:
        if not isinstance(value, tuple):
            return f"{expected}, got {value!r}"
        if len(value) != len(component_names):
            return f"{expected}, got {len(value)}"
        for name, component in zip(component_names, value):
            problem = _number_problem(component)
            if problem:
                return f"{name}: {problem}"
        return None

    return check


def _cube_sides_problem(size: tuple[float, ...]) -> str | None:
    if abs(size[0] - size[1]) <= GEOMETRY_TOLERANCE:
        return None
    return f"a cube needs length == breadth, got {size[0]!r} and {size[1]!r}"


# Shape-specific rules beyond the per-component ranges.
_EXTRA_SIZE_RULES: dict[str, Callable[[tuple[float, ...]], str | None]] = {"cube": _cube_sides_problem}


def _size_check(ranges: dict[str, tuple[float, float]], extra_rule: Callable | None = None) -> Check:
    vector_check = _vector_check(tuple(ranges))

    def check(value: Any) -> str | None:
        problem = vector_check(value)
        if problem:
            return problem
        for (name, (low, high)), component in zip(ranges.items(), value):
            if not low - GEOMETRY_TOLERANCE <= component <= high + GEOMETRY_TOLERANCE:
                return f"{name} {component!r} is outside [{low!r}, {high!r}]"
        return extra_rule(value) if extra_rule else None

    return check


_POSE_CHECK = _vector_check(("x", "y", "yaw"))
_TARGET_SIZE_CHECK = _size_check(TARGET_SIZE_RANGES)
_OBSTACLE_SIZE_CHECKS = {
    shape: _size_check(OBSTACLE_SIZE_RANGES[shape], _EXTRA_SIZE_RULES.get(shape)) for shape in OBSTACLE_SHAPES
}


def _name_problem(value: Any) -> str | None:
    return None if isinstance(value, str) and value else f"expected a non-empty string, got {value!r}"


def _shape_problem(value: Any) -> str | None:
    if value in OBSTACLE_SHAPES and isinstance(value, str):
        return None
    return f"unknown shape {value!r} (expected one of {', '.join(OBSTACLE_SHAPES)})"


def _optional_positive_problem(value: Any) -> str | None:
    if value is None:
        return None
    return _number_problem(value) or (None if value > 0 else f"must be positive, got {value!r}")


def _optional_integer_problem(value: Any) -> str | None:
    if value is None or (isinstance(value, Integral) and not isinstance(value, bool)):
        return None
    return f"expected an integer, got {value!r}"


def _obstacles_problem(value: Any) -> str | None:
    if isinstance(value, tuple) and all(isinstance(obstacle, Obstacle) for obstacle in value):
        return None
    return f"expected a tuple of Obstacle, got {value!r}"


def _field_checks(scene: Scene) -> Iterator[tuple[str, Any, Check]]:
    """(field path as written in a scene file, value, check), in an order where each check may
    rely on the earlier ones having passed (an obstacle's shape before its size)."""
    yield "name", scene.name, _name_problem
    yield "target.size", scene.target_size, _TARGET_SIZE_CHECK
    yield "target.pose", scene.target_pose, _POSE_CHECK
    yield "goal", scene.goal, _POSE_CHECK
    yield "friction", scene.friction, _optional_positive_problem
    yield "target_mass", scene.target_mass, _optional_positive_problem
    yield "seed", scene.seed, _optional_integer_problem
    yield "obstacles", scene.obstacles, _obstacles_problem
    for index, obstacle in enumerate(scene.obstacles):
        path = f"obstacles[{index}]"
        yield f"{path}.shape", obstacle.shape, _shape_problem
        yield f"{path}.size", obstacle.size, _OBSTACLE_SIZE_CHECKS[obstacle.shape]
        yield f"{path}.pose", obstacle.pose, _POSE_CHECK
        yield f"{path}.mass", obstacle.mass, _optional_positive_problem


def _table_problem(footprint: Footprint) -> str | None:
    if footprint_inside_table(footprint):
        return None
    return f"reaches {footprint.reach:.4f} m from the table centre, beyond its half extent {TABLE_HALF_EXTENT}"


def _geometry_problems(scene: Scene) -> Iterator[tuple[str, str]]:
    """(field path, problem) for objects off the table or overlapping, and for a bad goal."""
    placed = [("target", scene.target_footprint())]
    placed += [(f"obstacles[{index}]", obstacle.footprint) for index, obstacle in enumerate(scene.obstacles)]
    for label, footprint in placed:
        problem = _table_problem(footprint)
        if problem:
            yield f"{label}.pose", f"footprint leaves the table: {problem}"
    for (first_label, first), (second_label, second) in itertools.combinations(placed, 2):
        if footprints_overlap(first, second):
            yield f"{second_label}.pose", f"footprint overlaps {first_label}"
    at_goal = scene.target_footprint(scene.goal)
    problem = _table_problem(at_goal)
    if problem:
        yield "goal", f"the target's footprint at the goal leaves the table: {problem}"
    for label, footprint in placed[1:]:
        if footprints_overlap(at_goal, footprint):
            yield "goal", f"the target's footprint at the goal overlaps {label}"


def _scene_label(name: Any, index: int | None = None) -> str:
    if (not isinstance(name, str) or not name) and index is not None:
        return f"scenes[{index}]"
    return f"scene {name!r}"


def _validate(scene: Scene, label: str) -> None:
    for path, value, check in _field_checks(scene):
        problem = check(value)
        if problem:
            raise SceneError(f"{label}: {path}: {problem}")
    for path, problem in _geometry_problems(scene):
        raise SceneError(f"{label}: {path}: {problem}")


def validate_scene(scene: Scene) -> None:
    """Raise SceneError naming the scene and the field if ``scene`` is not a valid scene."""
    if not isinstance(scene, Scene):
        raise SceneError(f"expected a Scene, got {type(scene).__name__}")
    _validate(scene, _scene_label(scene.name))


def _check_unique_names(scenes: Sequence[Scene]) -> None:
    first_index_of_name: dict[str, int] = {}
    for index, scene in enumerate(scenes):
        if scene.name in first_index_of_name:
            raise SceneError(f"scene {scene.name!r}: name: duplicate of scenes[{first_index_of_name[scene.name]}]")
        first_index_of_name[scene.name] = index


def _validate_all(scenes: Sequence[Scene]) -> None:
    for index, scene in enumerate(scenes):
        if not isinstance(scene, Scene):
            raise SceneError(f"scenes[{index}]: expected a Scene, got {type(scene).__name__}")
        _validate(scene, _scene_label(scene.name, index))
    _check_unique_names(scenes)


# ----------------------------------------------------------------------------- JSON

# (required keys, optional keys) of each JSON object; any other key is an error.
_FILE_KEYS = (("scenes",), ())
_SCENE_KEYS = (("name", "target", "goal", "obstacles"), ("friction", "target_mass", "seed"))
_TARGET_KEYS = (("size", "pose"), ())
_OBSTACLE_KEYS = (("shape", "size", "pose"), ("mass",))


def _as_float(value: Any) -> Any:
    """JSON numbers become Python floats; anything else is kept for validation to report."""
    if isinstance(value, bool) or not isinstance(value, Real):
        return value
    try:
        return float(value)
    except OverflowError:  # an integer too large for a float
        return math.inf


def _fields(raw: Any, keys: tuple[tuple[str, ...], tuple[str, ...]], label: str, where: str) -> dict[str, Any]:
    """The object's fields (missing optional ones as None), refusing missing and unknown keys."""
    required, optional = keys
    prefix = f"{where}." if where else ""
    if not isinstance(raw, dict):
        raise SceneError(f"{label}: {where or 'scene'}: expected an object, got {raw!r}")
    for key in raw:
        if key not in required and key not in optional:
            allowed = ", ".join(required + optional)
            raise SceneError(f"{label}: {prefix}{key}: unknown field (allowed: {allowed})")
    for key in required:
        if key not in raw:
            raise SceneError(f"{label}: {prefix}{key}: missing field")
    return {key: raw.get(key) for key in required + optional}


def _list(raw: Any, label: str, path: str, of_what: str) -> list | tuple:
    if not isinstance(raw, (list, tuple)):
        raise SceneError(f"{label}: {path}: expected a list of {of_what}, got {raw!r}")
    return raw


def _numbers(raw: Any, label: str, path: str) -> tuple:
    return tuple(_as_float(value) for value in _list(raw, label, path, "numbers"))


def _obstacle_from_json(raw: Any, label: str, where: str) -> Obstacle:
    fields = _fields(raw, _OBSTACLE_KEYS, label, where)
    return Obstacle(
        shape=fields["shape"],
        size=_numbers(fields["size"], label, f"{where}.size"),
        pose=_numbers(fields["pose"], label, f"{where}.pose"),
        mass=_as_float(fields["mass"]),
    )


def _scene_from_json(raw: Any, index: int) -> Scene:
    label = _scene_label(raw.get("name") if isinstance(raw, dict) else None, index)
    fields = _fields(raw, _SCENE_KEYS, label, "")
    target = _fields(fields["target"], _TARGET_KEYS, label, "target")
    obstacles = _list(fields["obstacles"], label, "obstacles", "obstacle objects")
    scene = Scene(
        name=fields["name"],
        target_size=_numbers(target["size"], label, "target.size"),
        target_pose=_numbers(target["pose"], label, "target.pose"),
        goal=_numbers(fields["goal"], label, "goal"),
        obstacles=tuple(_obstacle_from_json(obstacle, label, f"obstacles[{i}]") for i, obstacle in enumerate(obstacles)),
        friction=_as_float(fields["friction"]),
        target_mass=_as_float(fields["target_mass"]),
        seed=fields["seed"],
    )
    _validate(scene, label)
    return scene


def scenes_from_json(obj: Any) -> list[Scene]:
    """Parse and validate ``{"scenes": [...]}`` (see the scene file format)."""
    raw_scenes = _list(_fields(obj, _FILE_KEYS, "scene file", "")["scenes"], "scene file", "scenes", "scene objects")
    scenes = [_scene_from_json(raw, index) for index, raw in enumerate(raw_scenes)]
    _check_unique_names(scenes)
    return scenes


def _floats(values: Sequence[float]) -> list[float]:
    return [float(value) for value in values]


def _obstacle_to_json(obstacle: Obstacle) -> dict[str, Any]:
    out: dict[str, Any] = {"shape": obstacle.shape, "size": _floats(obstacle.size), "pose": _floats(obstacle.pose)}
    if obstacle.mass is not None:
        out["mass"] = float(obstacle.mass)
    return out


# Optional scene fields and how each is written; absent (None) ones are left out of the file.
_OPTIONAL_SCENE_FIELDS: dict[str, Callable[[Any], Any]] = {"friction": float, "target_mass": float, "seed": int}


def _scene_to_json(scene: Scene) -> dict[str, Any]:
    out: dict[str, Any] = {
        "name": scene.name,
        "target": {"size": _floats(scene.target_size), "pose": _floats(scene.target_pose)},
        "goal": _floats(scene.goal),
        "obstacles": [_obstacle_to_json(obstacle) for obstacle in scene.obstacles],
    }
    for key, convert in _OPTIONAL_SCENE_FIELDS.items():
        value = getattr(scene, key)
        if value is not None:
            out[key] = convert(value)
    return out


def scenes_to_json(scenes: Sequence[Scene]) -> dict[str, Any]:
    """Validate the scenes (names unique) and return ``{"scenes": [...]}``."""
    _validate_all(scenes)
    return {"scenes": [_scene_to_json(scene) for scene in scenes]}


def _format_scene_file(obj: dict[str, Any]) -> str:
    """One field per line and one obstacle per line, so that scene files diff readably."""
    scene_texts = []
    for scene in obj["scenes"]:
        lines = []
        for key, value in scene.items():
            if key == "obstacles" and value:
                obstacle_lines = ",\n".join("     " + json.dumps(obstacle, allow_nan=False) for obstacle in value)
                lines.append(f'"obstacles": [\n{obstacle_lines}]')
            else:
                lines.append(f"{json.dumps(key)}: {json.dumps(value, allow_nan=False)}")
        scene_texts.append("  {" + ",\n   ".join(lines) + "}")
    if not scene_texts:
        return '{"scenes": []}\n'
    return '{"scenes": [\n' + ",\n".join(scene_texts) + "\n]}\n"


def load_scenes(path: str | os.PathLike) -> list[Scene]:
    """Read and validate a scene file; any problem raises SceneError naming the file."""
    path = Path(path)
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise SceneError(f"{path}: not a valid JSON scene file: {error}") from error
    try:
        return scenes_from_json(obj)
    except SceneError as error:
        raise SceneError(f"{path}: {error}") from error


def save_scenes(path: str | os.PathLike, scenes: Sequence[Scene]) -> None:
    """Validate, then write atomically: a temporary file beside ``path`` replaces it in one step,
    so readers never see a half-written file and an invalid list writes nothing."""
    path = Path(path)
    text = _format_scene_file(scenes_to_json(scenes))
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


# ----------------------------------------------------------------------------- sampling

_PLACEMENT_TRIES = 100  # pose draws per object before the whole scene is drawn again


def _sample_size(rng: np.random.Generator, ranges: dict[str, tuple[float, float]]) -> list[float]:
    return [float(rng.uniform(low, high)) for low, high in ranges.values()]


def _sample_obstacle_shape_and_size(rng: np.random.Generator) -> tuple[str, tuple[float, ...]]:
    shape = OBSTACLE_SHAPES[int(rng.integers(len(OBSTACLE_SHAPES)))]
    size = _sample_size(rng, OBSTACLE_SIZE_RANGES[shape])
    if shape == "cube":
        size[1] = size[0]
    return shape, tuple(size)


def _uniform_pose(rng: np.random.Generator, inner_radius: float) -> tuple[float, float, float]:
    # Any centre closer than the footprint's inner radius to an edge is off the table anyway,
    # so drawing from the shrunk square wastes fewer tries and stays uniform over valid poses.
    half = TABLE_HALF_EXTENT - inner_radius
    x, y = rng.uniform(-half, half, size=2)
    return (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))


def _place(
    draw_pose: Callable[[], tuple[float, float, float]],
    footprint_at: Callable[[tuple[float, float, float]], Footprint],
    avoid: Sequence[Footprint],
) -> tuple[tuple[float, float, float], Footprint] | None:
    """A drawn pose whose footprint is on the table and clear of ``avoid``, or None."""
    for _ in range(_PLACEMENT_TRIES):
        pose = draw_pose()
        footprint = footprint_at(pose)
        if footprint_inside_table(footprint) and not any(footprints_overlap(footprint, other) for other in avoid):
            return pose, footprint
    return None


def _try_sample_scene(
    rng: np.random.Generator, name: str, num_obstacles: int, goal_distance_range: tuple[float, float] | None
) -> Scene | None:
    target_size = tuple(_sample_size(rng, TARGET_SIZE_RANGES))
    target_inner_radius = 0.5 * min(target_size[:2])

    def target_at(pose: tuple[float, float, float]) -> Footprint:
        return footprint_polygon(TARGET_SHAPE, target_size, pose)

    placed_target = _place(lambda: _uniform_pose(rng, target_inner_radius), target_at, [])
    if placed_target is None:
        return None
    target_pose, target_footprint = placed_target

    obstacles, obstacle_footprints = [], []
    for _ in range(num_obstacles):
        shape, size = _sample_obstacle_shape_and_size(rng)
        inner_radius = size[0] if shape == "cylinder" else 0.5 * min(size[:2])
        placed = _place(
            lambda: _uniform_pose(rng, inner_radius),
            lambda pose: footprint_polygon(shape, size, pose),
            [target_footprint, *obstacle_footprints],
        )
        if placed is None:
            return None
        obstacles.append(Obstacle(shape, size, placed[0]))
        obstacle_footprints.append(placed[1])

    def draw_goal() -> tuple[float, float, float]:
        if goal_distance_range is None:
            return _uniform_pose(rng, target_inner_radius)
        distance = rng.uniform(*goal_distance_range)
        direction = rng.uniform(-math.pi, math.pi)
        x = target_pose[0] + distance * math.cos(direction)
        y = target_pose[1] + distance * math.sin(direction)
        return (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))

    placed_goal = _place(draw_goal, target_at, obstacle_footprints)
    if placed_goal is None:
        return None
    return Scene(name, target_size, target_pose, placed_goal[0], tuple(obstacles))


def sample_scene(
    rng: np.random.Generator,
    name: str,
    num_obstacles: int = 2,
    goal_distance_range: tuple[float, float] | None = None,
    max_attempts: int = 200,
) -> Scene:
    """A random valid scene drawn by rejection: target size uniform in its ranges, obstacle
    shapes uniform over OBSTACLE_SHAPES with sizes uniform in their ranges, poses and goal
    uniform over the valid ones (with ``goal_distance_range`` = (min, max), the goal centre is
    that far from the target's start). The same generator state gives the same scene; friction
    and masses are left to the simulator's defaults."""
    if not isinstance(num_obstacles, Integral) or num_obstacles < 0:
        raise SceneError(f"scene {name!r}: num_obstacles must be a non-negative integer, got {num_obstacles!r}")
    if goal_distance_range is not None:
        low, high = goal_distance_range
        if not 0.0 <= low <= high:
            raise SceneError(f"scene {name!r}: goal_distance_range must satisfy 0 <= min <= max, got {goal_distance_range!r}")
    for _ in range(max_attempts):
        scene = _try_sample_scene(rng, name, int(num_obstacles), goal_distance_range)
        if scene is not None:
            validate_scene(scene)
            return scene
    raise SceneError(
        f"scene {name!r}: no valid scene with {num_obstacles} obstacles"
        f"{'' if goal_distance_range is None else f' and goal distance in {goal_distance_range}'}"
        f" found in {max_attempts} attempts; ask for fewer obstacles or a wider goal distance range"
    )
