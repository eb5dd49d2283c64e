"""Parity of the two engines: one strike in MJX (the tip alone) and in plain MuJoCo (the full arm).

Both decode the strike with the same code; they differ in what drives the tip (a light sphere on
stiff slide servos against the six-joint arm on its joint servos, with the moves between strokes
simulated) and in the solver (MJX keeps the model file's 4 iterations; the twin converges). Over 48
random low-level cases (target size, pose and strike uniform; defaults for friction and mass) the
final target positions differed by 3.7 mm in the median, 11.6 mm at the 90th percentile and
45.5 mm at most, the yaws by 0.04 rad in the median, 0.20 at the 90th percentile and 0.99 at most,
for pushes of 44 mm (median in both engines). The tail is the contact, not the arm: moving the
target by 1 mm and 0.01 rad changes the twin's own outcome by up to 34 mm and 0.52 rad (a strike on
a corner can turn the box either way), and MJX's outliers come with the box tipping up on the tip
under its unconverged solver. So the test bounds the typical difference, not the worst: the median
within 8 mm (a fifth of the push) and 0.1 rad, three cases in four within 15 mm, and every push of
the twin between 3.5 and 5.5 cm.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike import metrics
from mjx_strike.env import EnvConfig, StrikeEnv
from mjx_strike.mujoco_env import MujocoStrikeEnv, scene_to_params
from mjx_strike.scene import TARGET_SIZE_RANGES, Scene

NUM_CASES = 8


def random_cases(seed):
    rng = np.random.default_rng(seed)
    cases = []
    for index in range(NUM_CASES):
        size = tuple(float(rng.uniform(*bounds)) for bounds in TARGET_SIZE_RANGES.values())
        pose = (
            float(rng.uniform(-0.12, 0.12)),
            float(rng.uniform(-0.12, 0.12)),
            float(rng.uniform(-np.pi, np.pi)),
        )
        cases.append((Scene(f"parity{index}", size, pose, (0.0, 0.0, 0.0), ()), int(rng.integers(16))))
    return cases


@pytest.fixture(scope="module")
def outcomes():
    cases = random_cases(seed=5)
    env = StrikeEnv(EnvConfig(task="lowlevel"))

    def one_strike(params, target_pose, action):
        data = env.place(params, target_pose, jnp.zeros((0, 3)))
        data, _, _ = env.run_strike(params, data, action)
        return env.object_poses(data)[0]

    converted = [scene_to_params(scene) for scene, _ in cases]
    params = jax.tree.map(lambda *leaves: jnp.asarray(np.stack(leaves)), *[c[0] for c in converted])
    targets = jnp.asarray(np.stack([c[1] for c in converted]), jnp.float32)
    actions = jnp.asarray([action for _, action in cases])
    mjx_final = np.asarray(jax.jit(jax.vmap(one_strike))(params, targets, actions))
    twin_final = np.array([MujocoStrikeEnv(scene).step(action).target_pose for scene, action in cases])
    starts = np.array([scene.target_pose for scene, _ in cases])
    return starts, mjx_final, twin_final


def test_target_pose_after_one_strike_agrees(outcomes):
    starts, mjx_final, twin_final = outcomes
    position_gap = np.linalg.norm(mjx_final[:, :2] - twin_final[:, :2], axis=1)
    yaw_gap = metrics.yaw_change(mjx_final[:, 2], twin_final[:, 2])
    report = f"xy gaps (mm) {np.round(1e3 * position_gap, 1)}, yaw gaps (rad) {np.round(yaw_gap, 3)}"
    assert np.median(position_gap) < 0.008, report
    assert np.mean(position_gap < 0.015) >= 0.75, report
    assert np.median(yaw_gap) < 0.1, report
    twin_push = np.linalg.norm(twin_final[:, :2] - starts[:, :2], axis=1)
    mjx_push = np.linalg.norm(mjx_final[:, :2] - starts[:, :2], axis=1)
    assert np.all((twin_push > 0.035) & (twin_push < 0.055)), np.round(1e3 * twin_push, 1)
    assert 0.035 < np.median(mjx_push) < 0.055, np.round(1e3 * mjx_push, 1)
