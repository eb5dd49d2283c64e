"""Properties over spaces of inputs, not cases (Hypothesis): strike decoding over poses, sizes and
strikes; height maps against a brute-force rasteriser; A* plans that keep out of the obstacles'
radii; scene files corrupted at random refused by name. Each jitted function compiles once, for
all the examples."""

import copy
import json
import math

import jax
import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from test_heightmap import reference_heightmap

from mjx_strike.core import strike
from mjx_strike.core.heightmap import SHAPE_BOX, SHAPE_CYLINDER, render_heightmap
from mjx_strike.core.strike import FOOTPRINT_POINTS, StrikeConfig
from mjx_strike.decision import astar
from mjx_strike.scene.io import scenes_from_json
from mjx_strike.scene.schema import TARGET_SIZE_RANGES, SceneError

# Derandomised: every run of the suite draws the same examples.
EXAMPLES = settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
CONFIG = StrikeConfig()
TIMESTEP = 0.005

lengths = st.floats(*TARGET_SIZE_RANGES["length"])
heights = st.floats(*TARGET_SIZE_RANGES["height"])
table = st.floats(-0.12, 0.12)
yaws = st.floats(-math.pi, math.pi)
actions = st.integers(0, strike.NUM_ACTIONS - 1)

_decode = jax.jit(lambda pose, size, action: strike.decode_strike(pose, size, action, CONFIG, TIMESTEP))


@EXAMPLES
@given(x=table, y=table, yaw=yaws, length=lengths, breadth=lengths, height=heights, action=actions)
def test_a_decoded_strike_pushes_through_its_lowest_torque_point_from_outside(x, y, yaw, length, breadth, height,
                                                                             action):
    pose = np.array([x, y, yaw], np.float32)
    size = np.array([length, breadth, height], np.float32)
    decoded = jax.device_get(_decode(pose, size, action))
    direction = np.asarray(strike.push_direction(action))
    # The contact point is a footprint point whose outward normal faces the push, of least torque.
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s], [s, c]])
    unit = np.asarray(FOOTPRINT_POINTS)
    points = pose[:2] + (unit * size[:2] / 2) @ rotation.T
    normals = unit @ rotation.T
    torque = np.abs((points - pose[:2]) @ np.array([direction[1], -direction[0]]))
    allowed = normals @ direction < -1e-6
    index = int(decoded.contact_index)
    assert allowed[index] and torque[index] <= torque[allowed].min() + 1e-6
    np.testing.assert_allclose(decoded.contact_point, points[index], atol=1e-6)
    # The tip starts behind the point, moves along the push, and stops push_length past it, at
    # the strike height inside the target.
    start = decoded.contact_point - (CONFIG.approach_gap + CONFIG.tip_radius) * direction
    travel = CONFIG.approach_gap + CONFIG.push_length
    np.testing.assert_allclose(decoded.tip_path[-1, :2], start + travel * direction, atol=2e-3)
    along = (decoded.tip_path[:, :2] - start) @ direction
    assert np.all(np.diff(along) > 0)
    np.testing.assert_allclose(decoded.tip_path[:, 2], CONFIG.strike_height_fraction * height, atol=2e-3)
    assert bool(decoded.reachable)


STEP = 0.05  # the planner's default node spacing
LATTICE_SLACK = 3e-3  # how far inside a radius a node of the best path has been seen
RES = 24
HALF = 0.25
_render = jax.jit(lambda kinds, poses, sizes, valid: render_heightmap(kinds, poses, sizes, valid, RES, HALF))

objects = st.tuples(
    st.sampled_from([SHAPE_BOX, SHAPE_CYLINDER]), st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), yaws,
    st.floats(0.02, 0.12), st.floats(0.02, 0.12), st.floats(0.01, 0.08),
)


@EXAMPLES
@given(scene=st.lists(objects, min_size=1, max_size=3), present=st.lists(st.booleans(), min_size=3, max_size=3))
def test_height_maps_are_the_brute_force_rasterisers(scene, present):
    kinds = np.zeros(3, np.int32)
    poses = np.zeros((3, 3), np.float32)
    sizes = np.zeros((3, 3), np.float32)
    valid = np.zeros(3, bool)
    for slot, (kind, x, y, yaw, a, b, height) in enumerate(scene):
        kinds[slot], poses[slot], valid[slot] = kind, (x, y, yaw), present[slot]
        sizes[slot] = (a / 2 if kind == SHAPE_CYLINDER else a, b, height)
    rendered = np.asarray(_render(kinds, poses, sizes, valid))
    reference = reference_heightmap(kinds, poses, sizes, valid, resolution=RES, half_extent=HALF)
    # A pixel centre within float32's reach of a footprint's edge may fall either way.
    differing = np.argwhere(rendered != reference)
    assert len(differing) <= 2, differing


@EXAMPLES
@example(obstacles=[(0.0234375, 0.0, 0.07)], start=(0.1328125, 0.10546875), goal=(-0.109375, 0.0))
@given(
    obstacles=st.lists(st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.03, 0.07)), min_size=1,
                       max_size=2),
    start=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)),
    goal=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)),
)
def test_plans_keep_out_of_the_collision_radii_where_they_can(obstacles, start, goal):
    centers = np.array([(x, y) for x, y, _ in obstacles])
    radii = np.array([r for _, _, r in obstacles])
    for point in (start, goal):
        # A start or goal inside a radius leaves nothing to keep out of.
        assume(np.all(np.linalg.norm(centers - np.asarray(point), axis=1) >= radii + 0.03))
    plan = astar.plan(start, goal, centers, radii, collision_weight=1000.0, margin=0.02)
    # Every node keeps out, to within the graph's lattice (its nodes cannot sit anywhere); an
    # edge between two nodes dips into a circle by at most the sagitta of a chord one step long.
    node_depth = np.max(radii - np.linalg.norm(plan.path[:, None] - centers[None], axis=-1))
    assert node_depth < LATTICE_SLACK, (node_depth, plan.path)
    samples = np.concatenate([np.linspace(a, b, 40) for a, b in zip(plan.path[:-1], plan.path[1:])])
    depth = radii - np.linalg.norm(samples[:, None] - centers[None], axis=-1)
    sagitta = radii - np.sqrt(radii**2 - (STEP / 2) ** 2)
    assert np.all(depth.max(axis=0) < sagitta + LATTICE_SLACK), (depth.max(axis=0), sagitta, plan.path)
    # And the path is no longer than a detour needs: at most the straight line plus the obstacles'
    # half circumferences.
    length = np.sum(np.linalg.norm(np.diff(plan.path, axis=0), axis=1))
    assert length <= np.linalg.norm(np.subtract(goal, start)) + np.pi * radii.sum() + 0.05


VALID = {
    "name": "p",
    "target": {"size": [0.10, 0.09, 0.03], "pose": [-0.15, -0.15, 0.0]},
    "goal": [0.15, 0.15, 0.0],
    "obstacles": [
        {"shape": "cube", "size": [0.05, 0.05, 0.04], "pose": [0.0, 0.0, 0.3]},
        {"shape": "cylinder", "size": [0.025, 0.04], "pose": [0.1, -0.05, 0.0]},
    ],
}
# Where a corruption goes: (path of keys and indices, the field a message must name).
PLACES = [
    (("target", "size"), "target.size"), (("target", "pose"), "target.pose"), (("goal",), "goal"),
    (("obstacles", 0, "size"), "obstacles[0].size"), (("obstacles", 1, "pose"), "obstacles[1].pose"),
    (("obstacles", 0, "shape"), "obstacles[0].shape"), (("name",), "name"),
]
BAD_VALUES = st.one_of(st.just(None), st.just("text"), st.just([]), st.just(float("nan")), st.just(1e9),
                       st.just(-1.0), st.just([0.5, 0.5, 0.0]), st.just([0.0, 0.0, 0.0, 0.0]), st.just({"a": 1}))


@EXAMPLES
@given(place=st.sampled_from(PLACES), value=BAD_VALUES, action=st.sampled_from(["replace", "delete", "extra"]))
def test_a_corrupted_scene_file_is_refused_naming_the_scene_and_the_field(place, value, action):
    keys, field = place
    raw = copy.deepcopy(VALID)
    holder = raw
    for key in keys[:-1]:
        holder = holder[key]
    if action == "delete":
        del holder[keys[-1]]
    elif action == "extra":
        holder = holder if isinstance(holder, dict) else raw
        holder["colour"] = value
        field = "colour"
    else:
        holder[keys[-1]] = value
    text = json.dumps({"scenes": [raw]})
    try:
        scenes_from_json(json.loads(text))
    except SceneError as error:
        message = str(error)
        assert "scene 'p'" in message or "scenes[0]" in message, message
        assert field.split(".")[0].split("[")[0] in message, message
        return
    # Only a replacement that happens to be valid (a goal elsewhere on the table, say) may pass.
    assert action == "replace", raw
