import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_strike.core import kinematics
from mjx_strike.scene.schema import TABLE_HALF_EXTENT
from mjx_strike.sim import model as model_lib


@pytest.fixture(scope="module")
def arm():
    m = model_lib.full_model(with_obstacles=False)
    return m, mujoco.MjData(m)


def _site_tip(m, d, q):
    d.qpos[[m.joint(n).qposadr[0] for n in model_lib.ARM_JOINTS]] = q
    mujoco.mj_kinematics(m, d)
    return d.site("tip").xpos.copy()


def test_model_matches_dh_table_plus_tool_offset(arm):
    m, d = arm
    rng = np.random.default_rng(0)
    base = d.body("ur5_base")
    for _ in range(50):
        q = rng.uniform(np.asarray(kinematics.JOINT_LOWER), np.asarray(kinematics.JOINT_UPPER))
        tip = _site_tip(m, d, q)
        # The tip relative to ur5_base equals DH forward kinematics plus the fixed tool offset.
        relative = base.xmat.reshape(3, 3).T @ (tip - base.xpos)
        pose = np.asarray(kinematics.flange_pose(q), np.float64)
        expected = pose[:3, 3] + kinematics.TOOL_OFFSET * pose[:3, 2]
        assert np.linalg.norm(relative - expected) < 1e-3
        assert np.linalg.norm(tip - np.asarray(kinematics.tip_position(q))) < 1e-3


def test_model_constants_match_file(arm):
    m, d = arm
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.body("ur5_base").xpos, kinematics.BASE_POSITION, atol=1e-9)
    np.testing.assert_allclose(m.site("tip").pos, [0, 0, kinematics.TOOL_OFFSET], atol=1e-9)
    for name, low, high in zip(model_lib.ARM_JOINTS, kinematics.JOINT_LOWER, kinematics.JOINT_UPPER):
        np.testing.assert_allclose(m.joint(name).range, [low, high], atol=1e-5)


@pytest.mark.parametrize("height", [0.01, 0.025, 0.05, 0.14])
def test_ik_round_trip_over_the_whole_table(arm, height):
    m, d = arm
    axis = np.linspace(-TABLE_HALF_EXTENT, TABLE_HALF_EXTENT, 26)
    xy = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
    tips = np.concatenate([xy, np.full((len(xy), 1), height)], 1)
    q, reachable = jax.jit(kinematics.tip_inverse_kinematics)(tips)
    assert bool(np.all(reachable))
    error = np.linalg.norm(np.asarray(kinematics.tip_position(q)) - tips, axis=1)
    assert error.max() < 1e-3
    # The closed form agrees with MuJoCo too, and the tool points straight down.
    for i in range(0, len(tips), 97):
        assert np.linalg.norm(_site_tip(m, d, np.asarray(q[i])) - tips[i]) < 1e-3
        z_axis = np.asarray(kinematics.flange_pose(q[i]))[:3, 2]
        assert z_axis[2] < -0.9999


def test_ik_branch_is_elbow_up(arm):
    m, d = arm
    q, _ = kinematics.tip_inverse_kinematics(np.array([[0.2, 0.2, 0.02], [-0.2, -0.2, 0.02]]))
    for row in np.asarray(q):
        _site_tip(m, d, row)
        shoulder, elbow = d.body("upper_arm_link").xpos, d.body("forearm_link").xpos
        assert elbow[2] > shoulder[2]


def test_continuous_tip_path_gives_continuous_joint_path():
    t = np.linspace(0, 1, 400)[:, None]
    path = (1 - t) * np.array([-0.25, -0.25, 0.02]) + t * np.array([0.25, 0.25, 0.05])
    q, reachable = kinematics.tip_inverse_kinematics(path)
    assert bool(np.all(reachable))
    assert np.abs(np.diff(np.asarray(q), axis=0)).max() < 0.05


def test_unreachable_targets_are_reported_not_clipped():
    q, reachable = kinematics.tip_inverse_kinematics(np.array([[2.0, 0.0, 0.02], [0.0, 0.0, 0.02]]))
    assert not bool(reachable[0])
    assert bool(reachable[1])


def test_vmap_and_numpy_inputs_agree():
    tips = np.array([[0.1, 0.0, 0.03], [-0.1, 0.2, 0.02]], np.float32)
    batched, _ = kinematics.tip_inverse_kinematics(tips)
    single = jax.vmap(lambda p: kinematics.tip_inverse_kinematics(p)[0])(jnp.asarray(tips))
    np.testing.assert_allclose(np.asarray(batched), np.asarray(single), atol=1e-5)
