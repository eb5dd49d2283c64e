"""The plain-MuJoCo twin: scene conversion, exact sizes, placement, strikes, rewards, refusals."""

import math

import mujoco
import numpy as np
import pytest

from mjx_strike.core.shapes import ShapeKind
from mjx_strike.envs.config import EnvConfig
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv, scene_to_params
from mjx_strike.scene.schema import ObjectDefaults, Obstacle, Scene, SceneError
from mjx_strike.sim import model as model_lib

FREE = Scene("free", (0.10, 0.09, 0.03), (-0.05, -0.05, 0.3), (0.10, 0.10, 0.0), ())
CLUTTERED = Scene(
    "cluttered",
    (0.10, 0.08, 0.03),
    (0.0, -0.1, 0.0),
    (0.0, 0.15, 0.0),
    (
        # Two long cuboids close together: their unused, parked prisms (radius = length) overlap.
        Obstacle("cuboid", (0.10, 0.03, 0.04), (-0.12, 0.08, 0.0), mass=0.15),
        Obstacle("cylinder", (0.03, 0.05), (-0.03, 0.1, 0.0)),
    ),
    friction=0.8,
    target_mass=0.3,
)


def test_scene_to_params_fills_defaults_and_kinds(blocked_scene):
    params, target, obstacles = scene_to_params(CLUTTERED)
    np.testing.assert_allclose(params.target_size, CLUTTERED.target_size)
    assert float(params.friction) == 0.8 and float(params.target_mass) == 0.3
    np.testing.assert_array_equal(params.obstacle_kind, [ShapeKind.BOX, ShapeKind.CYLINDER])
    np.testing.assert_allclose(params.obstacle_size, [[0.10, 0.03, 0.04], [0.03, 0.03, 0.05]])
    np.testing.assert_allclose(params.obstacle_mass, [0.15, 0.1])
    np.testing.assert_array_equal(params.obstacle_present, [True, True])
    np.testing.assert_allclose(target, CLUTTERED.target_pose)
    np.testing.assert_allclose(obstacles, [o.pose for o in CLUTTERED.obstacles])

    params, _, _ = scene_to_params(FREE)
    assert float(params.friction) == 1.1 and float(params.target_mass) == 0.2
    assert params.obstacle_size.shape == (0, 3)

    params, _, _ = scene_to_params(blocked_scene, ObjectDefaults(obstacle_mass=0.05))
    np.testing.assert_array_equal(params.obstacle_present, [True, False])
    assert float(params.obstacle_mass[0]) == 0.05

    crowded = Scene("crowded", FREE.target_size, FREE.target_pose, FREE.goal, (blocked_scene.obstacles[0],) * 3)
    with pytest.raises(SceneError, match="scene 'crowded': obstacles: 3 obstacles"):
        scene_to_params(crowded)


@pytest.fixture(scope="module")
def cluttered():
    return MujocoStrikeEnv(CLUTTERED)


def test_model_has_the_scene_sizes(cluttered):
    m = cluttered.model
    np.testing.assert_allclose(m.geom("target_geom").size, np.array(CLUTTERED.target_size) / 2)
    np.testing.assert_allclose(m.geom("obstacle0_box").size, np.array(CLUTTERED.obstacles[0].size) / 2)
    # The cylinder is MuJoCo's own: radius and half height.
    assert m.geom("obstacle1_cylinder").type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    np.testing.assert_allclose(m.geom("obstacle1_cylinder").size[:2], [0.03, 0.025], rtol=1e-6)
    assert m.body("target").mass[0] == pytest.approx(0.3)
    assert m.body("obstacle0").mass[0] == pytest.approx(0.15)
    assert m.geom("target_geom").friction[0] == pytest.approx(0.8)


def test_the_prism_model_scales_its_hull_to_the_scene_s_cylinder():
    m = MujocoStrikeEnv(CLUTTERED, cylinders="prism").model
    assert m.geom("obstacle1_cylinder").type[0] == mujoco.mjtGeom.mjGEOM_MESH
    mesh = m.geom("obstacle1_cylinder").dataid[0]
    start, count = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
    vertices = m.mesh_vert[start : start + count].astype(float)
    # The compiler moves a mesh to its principal axes, so compare the vertex cloud's principal
    # second moments: r^2 / 2 twice (two rims of 16 points) and (h / 2)^2 along the axis.
    moments = np.linalg.eigvalsh(np.cov(vertices.T, bias=True))
    np.testing.assert_allclose(moments, sorted([0.03**2 / 2, 0.03**2 / 2, 0.025**2]), rtol=1e-4)
    with pytest.raises(ValueError, match="cylinders must be one of"):
        MujocoStrikeEnv(CLUTTERED, cylinders="round")


def test_objects_rest_where_the_scene_puts_them(cluttered):
    cluttered.reset()
    target, obstacles = cluttered.object_poses()
    np.testing.assert_allclose(target, CLUTTERED.target_pose, atol=1e-6)
    np.testing.assert_allclose(obstacles, [o.pose for o in CLUTTERED.obstacles], atol=1e-6)
    np.testing.assert_allclose(cluttered.tip_position(), model_lib.TIP_HOME, atol=1e-5)
    for _ in range(100):
        mujoco.mj_step(cluttered.model, cluttered.data)
    target_after, obstacles_after = cluttered.object_poses()
    np.testing.assert_allclose(target_after, target, atol=1e-4)
    np.testing.assert_allclose(obstacles_after, obstacles, atol=1e-4)


def test_a_strike_pushes_the_target_and_scores_like_mjx():
    env = MujocoStrikeEnv(FREE)
    obs = env.observe()
    assert obs.dtype == np.float32 and obs.shape == (6,)
    np.testing.assert_allclose(obs, np.r_[FREE.target_pose, FREE.goal], atol=1e-6)
    tips = []
    env.frame_hook, env.frame_every = (lambda m, d: tips.append(d.site_xpos[m.site("tip").id].copy())), 1
    motion = env.arm_motion(2)  # push along +45 degrees, towards the goal
    outcome = env.step(2)
    assert outcome.executed and outcome.substeps == len(motion.joint_path)
    moved = outcome.target_pose[:2] - np.array(FREE.target_pose[:2])
    assert 0.03 < np.linalg.norm(moved) < 0.06
    assert moved @ np.array([math.sqrt(0.5), math.sqrt(0.5)]) > 0.9 * np.linalg.norm(moved)
    before = np.linalg.norm(np.array(FREE.target_pose[:2]) - np.array(FREE.goal[:2]))
    assert outcome.reward == pytest.approx(100.0 * (before - outcome.goal_distance), abs=1e-6)
    assert not outcome.success and not outcome.out_of_bounds
    # The arm is at rest on the pre-strike point when the stroke begins, then follows the stroke.
    tips = np.array(tips)
    start = motion.stroke_start
    pre_strike = motion.strike.tip_path[0] - np.r_[0.25 * 0.005 * motion.strike.direction, 0.0]
    assert np.linalg.norm(tips[start - 1] - pre_strike) < 1e-3
    stroke_error = np.linalg.norm(
        tips[start : start + len(motion.strike.tip_path)] - motion.strike.tip_path, axis=1
    )
    assert stroke_error.mean() < 3e-3


def test_strikes_into_obstacles_are_refused_and_change_nothing(blocked_scene):
    env = MujocoStrikeEnv(blocked_scene)
    outcome = env.step(0)
    assert outcome.status == "blocked" and outcome.blocking_obstacle == 0
    assert outcome.substeps == 0 and outcome.reward == 0.0 and env.strikes == 1
    np.testing.assert_allclose(outcome.target_pose, blocked_scene.target_pose, atol=1e-6)
    with pytest.raises(ValueError, match="action"):
        env.step(16)


def test_pushed_off_the_table_is_out_of_bounds():
    edge = Scene("edge", (0.08, 0.08, 0.03), (0.19, 0.0, 0.0), (0.0, 0.0, 0.0), ())
    env = MujocoStrikeEnv(edge)
    outcomes = [env.step(0), env.step(0)]
    assert not outcomes[0].out_of_bounds
    assert outcomes[1].out_of_bounds and outcomes[1].done and not outcomes[1].success
    distance_before = np.linalg.norm(outcomes[0].target_pose[:2])
    assert outcomes[1].reward == pytest.approx(100.0 * (distance_before - outcomes[1].goal_distance) - 100.0)


def test_global_observation_and_collision_penalty():
    # The cylinder stands 1 cm beyond the target's +y face: pushing +y pushes it too.
    scene = Scene(
        "contact",
        (0.10, 0.08, 0.03),
        (0.0, 0.0, 0.0),
        (0.0, -0.15, 0.0),
        (Obstacle("cylinder", (0.025, 0.05), (0.0, 0.075, 0.0)),),
    )
    env = MujocoStrikeEnv(scene, EnvConfig(task="global"))
    obs = env.observe()
    assert obs["heightmap"].shape == (224, 224, 1)
    assert obs["heightmap"].max() == pytest.approx(0.05)
    np.testing.assert_allclose(obs["vector"], np.r_[scene.target_pose, scene.goal], atol=1e-6)
    np.testing.assert_allclose(obs["object_poses"][1], scene.obstacles[0].pose, atol=1e-6)
    outcome = env.step(4)
    assert outcome.obstacle_displacement[0] > 0.01
    start = np.linalg.norm(np.array(scene.target_pose[:2]) - np.array(scene.goal[:2]))
    gdr = 100.0 * (start - outcome.goal_distance)
    assert outcome.reward == pytest.approx(gdr - 100.0 * outcome.obstacle_displacement.sum(), abs=1e-6)
