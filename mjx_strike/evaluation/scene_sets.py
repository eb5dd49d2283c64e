"""The scene sets an evaluation runs: the shipped scenes, generated random ones, generated
validation scenes unlike anything training draws, and generated edge scenes that bring the target
near the table's edge.

The shipped ``paper12.json`` is ``make_scenes(12, seed=12, prefix="s")`` rounded to 0.1 mm and
1e-4 rad: ten of its twelve straight paths are blocked.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from importlib import resources

import numpy as np

from mjx_strike.core import layouts
from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.decision import astar
from mjx_strike.decision.planner import collision_model, plan_path, straight_path_blocked
from mjx_strike.envs.mujoco_twin import scene_to_params
from mjx_strike.scene import schema as scene_lib
from mjx_strike.scene.io import load_scenes
from mjx_strike.scene.schema import Obstacle, Scene, SceneError

SCENES_PATH = resources.files("mjx_strike.scene") / "paper12.json"
# The first letter of the scenes' names in each set: the shipped file's, then the generators'.
SET_PREFIXES = {"shipped": "s", "generated": "r", "validation": "v", "edge": "e"}

# Obstacle sizes of the generated scenes: around the authors' 5 cm cube, cuboid and 2.5 cm
# cylinder, inside the ranges scene.py allows.
_GENERATED_SIZES = {
    "cube": {"side": (0.04, 0.07), "height": (0.03, 0.06)},
    "cuboid": {"length": (0.06, 0.10), "breadth": (0.03, 0.05), "height": (0.03, 0.06)},
    "cylinder": {"radius": (0.02, 0.035), "height": (0.03, 0.06)},
}
_START_LIMIT = 0.17  # target starts and goals keep their centre this far from the table centre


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
    goal = start + rng.uniform(*layouts.GOAL_DISTANCE) * np.array([math.cos(heading), math.sin(heading)])
    if np.any(np.abs(goal) > _START_LIMIT):
        return None
    yaws = rng.uniform(-math.pi, math.pi, 4)
    poses = []
    for index in range(2):
        if blocked and (index == 0 or rng.random() < 0.5):
            # On or near the straight line, so that it is blocked (the first) or the detour
            # has to weave (the second).
            along = start + rng.uniform(*layouts.BLOCKING_ALONG) * (goal - start)
            normal = np.array([-math.sin(heading), math.cos(heading)])
            side = layouts.BLOCKING_OFFSET if index == 0 else layouts.WEAVING_OFFSET
            offset = rng.uniform(-side, side)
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


def make_scenes(count: int, seed: int, blocked_fraction: float = 5 / 6,
                prefix: str = SET_PREFIXES["generated"]) -> list[Scene]:
    """``count`` valid evaluation scenes, the same for the same seed, named prefix01, prefix02...

    Each has a target, a goal 0.25-0.4 m away and two obstacles (cubes, cuboids, cylinders);
    in about ``blocked_fraction`` of them an obstacle blocks the straight path to the goal
    (:func:`straight_path_blocked`), in the others the straight path is free. Every scene has an
    A* path. Friction and masses are left to the evaluation defaults.
    """
    def draw(rng, index, name):
        blocked = bool(rng.random() < blocked_fraction)
        return lambda: _try_generated_scene(rng, name, blocked)

    return _draw_scenes(count, seed, prefix, draw)


# Draws of one scene before a scene set gives up.
SCENE_DRAWS = 10_000


def _draw_scenes(count: int, seed: int, prefix: str, draw) -> list[Scene]:
    """``count`` scenes named prefix01, prefix02... from one generator of ``seed``;
    ``draw(rng, index, name)`` gives a function returning a valid scene or None, tried until it
    gives one."""
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    scenes = []
    for index in range(count):
        name = f"{prefix}{index + 1:02d}"
        attempt = draw(rng, index, name)
        for _ in range(SCENE_DRAWS):
            scene = attempt()
            if scene is not None:
                scenes.append(scene)
                break
        else:
            raise SceneError(f"scene {name!r}: no valid scene found in {SCENE_DRAWS} draws")
    return scenes


# The kinds of validation scene, drawn in turn: an obstacle just beside the straight path (outside
# its collision radius, where training's blocking obstacles stand inside it), a goal near the
# table's edge, two obstacles touching each other astride the straight path.
VALIDATION_KINDS = ("beside", "edge_goal", "touching")
# How far beyond its collision radius a "beside" obstacle stands from the straight path (metres).
BESIDE_MARGIN = (0.0, 0.02)
# How far an "edge_goal" goal's centre is from the nearest edge (metres).
EDGE_GOAL_DISTANCE = (0.05, 0.12)
# The gap between two "touching" obstacles' footprints (metres).
TOUCHING_GAP = 0.001


def _half_extent(obstacle_size, shape: str) -> float:
    """Half the obstacle's footprint along its own x axis."""
    return obstacle_size[0] if shape == "cylinder" else obstacle_size[0] / 2


def _near_corner(rng) -> np.ndarray:
    """A centre ``EDGE_GOAL_DISTANCE`` from both edges of a random corner."""
    return rng.choice([-1.0, 1.0], 2) * (TABLE_HALF_EXTENT - rng.uniform(*EDGE_GOAL_DISTANCE, 2))


def _away(rng, point) -> np.ndarray:
    """A point ``layouts.GOAL_DISTANCE`` from ``point`` in a random direction."""
    heading = rng.uniform(-math.pi, math.pi)
    return point + rng.uniform(*layouts.GOAL_DISTANCE) * np.array([math.cos(heading), math.sin(heading)])


def _validation_layout(rng, kind: str):
    """(start [2], goal [2]) of a validation or edge scene of ``kind``, or None where it leaves
    the table."""
    if kind == "corner_start":
        start = _near_corner(rng)
        goal = _away(rng, start)
        return None if np.any(np.abs(goal) > _START_LIMIT) else (start, goal)
    if kind == "corner_goal":
        goal = _near_corner(rng)
        start = _away(rng, goal)
        return None if np.any(np.abs(start) > _START_LIMIT) else (start, goal)
    if kind == "edge_goal":
        goal = rng.uniform(-_START_LIMIT, _START_LIMIT, 2)
        axis = int(rng.integers(2))
        goal[axis] = rng.choice([-1.0, 1.0]) * (TABLE_HALF_EXTENT - rng.uniform(*EDGE_GOAL_DISTANCE))
        heading = rng.uniform(-math.pi, math.pi)
        start = goal + rng.uniform(*layouts.GOAL_DISTANCE) * np.array([math.cos(heading), math.sin(heading)])
        return None if np.any(np.abs(start) > _START_LIMIT) else (start, goal)
    start = rng.uniform(-_START_LIMIT, _START_LIMIT, 2)
    heading = rng.uniform(-math.pi, math.pi)
    goal = start + rng.uniform(*layouts.GOAL_DISTANCE) * np.array([math.cos(heading), math.sin(heading)])
    return None if np.any(np.abs(goal) > _START_LIMIT) else (start, goal)


def _try_validation_scene(rng, name: str, kind: str) -> Scene | None:
    layout = _validation_layout(rng, kind)
    if layout is None:
        return None
    start, goal = layout
    line = goal - start
    normal = np.array([-line[1], line[0]]) / np.linalg.norm(line)
    along = start + rng.uniform(*layouts.BLOCKING_ALONG) * line
    yaws = rng.uniform(-math.pi, math.pi, 4)
    first = _generated_obstacle(rng, (float(along[0]), float(along[1]), float(yaws[2])))
    second = _generated_obstacle(rng, (0.0, 0.0, 0.0))
    target_size = tuple(float(rng.uniform(*bounds)) for bounds in scene_lib.TARGET_SIZE_RANGES.values())
    probe = Scene(name, target_size, (float(start[0]), float(start[1]), float(yaws[0])),
                  (float(goal[0]), float(goal[1]), float(yaws[1])), (first,))
    if kind == "beside":
        radius = float(collision_model(probe)[1][0])
        xy = along + rng.choice([-1.0, 1.0]) * (radius + rng.uniform(*BESIDE_MARGIN)) * normal
        first = dataclasses.replace(first, pose=(float(xy[0]), float(xy[1]), first.pose[2]))
    if kind == "touching":
        # Both turned alike and side by side along their common x axis, a hair apart.
        yaw = float(yaws[2])
        reach = _half_extent(first.size, first.shape) + _half_extent(second.size, second.shape) + TOUCHING_GAP
        xy = along + reach * np.array([math.cos(yaw), math.sin(yaw)])
        second = dataclasses.replace(second, pose=(float(xy[0]), float(xy[1]), yaw))
    else:
        xy = rng.uniform(-0.2, 0.2, 2)
        second = dataclasses.replace(second, pose=(float(xy[0]), float(xy[1]), float(yaws[3])))
    scene = dataclasses.replace(probe, obstacles=(first, second))
    try:
        scene_lib.validate_scene(scene)
        plan_path(scene)
    except (SceneError, astar.NoPathError):
        return None
    if kind == "beside":
        centers, radii = collision_model(scene)
        if abs(float(normal @ (centers[0] - start))) < radii[0]:
            return None
    return scene


def make_validation_scenes(count: int, seed: int, prefix: str = SET_PREFIXES["validation"]) -> list[Scene]:
    """``count`` valid scenes built unlike the training layouts (``VALIDATION_KINDS`` in turn),
    the same for the same seed, named prefix01, prefix02...: for choosing among snapshots on
    layouts training never drew, never for reporting. Every scene has an A* path."""
    def draw(rng, index, name):
        kind = VALIDATION_KINDS[index % len(VALIDATION_KINDS)]
        return lambda: _try_validation_scene(rng, name, kind)

    return _draw_scenes(count, seed, prefix, draw)


# The kinds of edge scene, drawn in turn: the target starting near a corner, the goal near an
# edge, the goal near a corner; in each an obstacle stands on the straight path between them.
EDGE_KINDS = ("corner_start", "edge_goal", "corner_goal")


def make_edge_scenes(count: int, seed: int, prefix: str = SET_PREFIXES["edge"]) -> list[Scene]:
    """``count`` valid scenes that bring the target near the table's edge (``EDGE_KINDS`` in
    turn; the centres ``EDGE_GOAL_DISTANCE`` from the edges), the same for the same seed, named
    prefix01, prefix02...: where a striker's last pushes can send the target off the table. Every
    scene has an A* path."""
    def draw(rng, index, name):
        kind = EDGE_KINDS[index % len(EDGE_KINDS)]
        return lambda: _try_validation_scene(rng, name, kind)

    return _draw_scenes(count, seed, prefix, draw)


def check_scenes(scenes: Sequence[Scene]) -> None:
    """Raise SceneError (naming the scene) for a scene the evaluation cannot run: invalid, or
    with more obstacles than the model has slots."""
    for scene in scenes:
        scene_lib.validate_scene(scene)
    check_model_fits(scenes)


def check_model_fits(scenes: Sequence[Scene]) -> None:
    """Raise SceneError (naming the scene) for a valid scene with more obstacles than the model
    has slots."""
    for scene in scenes:
        scene_to_params(scene)


def scene_set(scene_file=None, random: int | None = None, seed: int = 0, shipped: int | None = None,
              validation: int | None = None, edge: int | None = None) -> list[Scene]:
    """The scenes of a scene file, or ``random`` generated ones from ``seed``, or ``validation``
    generated validation ones, or ``edge`` generated edge ones, or else the first ``shipped``
    (default 12) shipped ones; ValueError naming the problem (a file that cannot be read or holds
    no scenes, a count out of range), SceneError for an invalid file."""
    if scene_file is not None:
        try:
            scenes = load_scenes(scene_file)
        except OSError as error:
            raise ValueError(f"scene file {scene_file}: cannot be read: {error.strerror or error}") from error
        if not scenes:
            raise ValueError(f"scene file {scene_file}: holds no scenes")
        return scenes
    if random is not None:
        if random < 1:
            raise ValueError(f"--random needs at least 1 scene, got {random}")
        return make_scenes(random, seed)
    if validation is not None:
        if validation < 1:
            raise ValueError(f"--validation needs at least 1 scene, got {validation}")
        return make_validation_scenes(validation, seed)
    if edge is not None:
        if edge < 1:
            raise ValueError(f"--edge needs at least 1 scene, got {edge}")
        return make_edge_scenes(edge, seed)
    return shipped_scenes(12 if shipped is None else shipped)


def shipped_scenes(count: int = 12) -> list[Scene]:
    """The first ``count`` shipped scenes (``SCENES_PATH``)."""
    shipped = load_scenes(SCENES_PATH)
    if not 1 <= count <= len(shipped):
        raise ValueError(
            f"--scenes must be between 1 and {len(shipped)} (the scenes in {SCENES_PATH.name}), got {count}"
        )
    return shipped[:count]


def with_physics(scenes: Sequence[Scene], friction=None, target_mass=None, obstacle_mass=None) -> list[Scene]:
    """The scenes with each physical parameter given (not None) set on every scene, replacing what
    the scene says; ValueError for a value that is not a finite number > 0."""
    values = {"friction": friction, "target_mass": target_mass, "obstacle_mass": obstacle_mass}
    for name, value in values.items():
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be a finite number > 0, got {value}")
    fields = {name: value for name, value in values.items() if value is not None and name != "obstacle_mass"}

    def changed(scene):
        obstacles = scene.obstacles
        if obstacle_mass is not None:
            obstacles = tuple(dataclasses.replace(o, mass=obstacle_mass) for o in scene.obstacles)
        return dataclasses.replace(scene, obstacles=obstacles, **fields)

    return [changed(scene) for scene in scenes]
