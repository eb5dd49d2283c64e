"""A scripted episode through an obstacle in plain MuJoCo: the per-scene record's disturbance
metrics equal what the obstacles' initial and final poses give."""

import numpy as np
import pytest

from mjx_strike import evaluation
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv
from mjx_strike.evaluation import episodes, metrics, policies
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.scene.io import load_scenes
from mjx_strike.scene.schema import Obstacle, Scene

# A cuboid 1 cm beyond the target's +y face and off its centre line, so that two strikes along +y
# shove and turn it; a cylinder out of the way.
SCENE = Scene(
    "shove",
    (0.10, 0.08, 0.03),
    (0.0, 0.0, 0.0),
    (0.0, 0.2, 0.0),
    (Obstacle("cuboid", (0.06, 0.03, 0.04), (0.03, 0.065, 0.0)), Obstacle("cylinder", (0.02, 0.04), (-0.15, -0.15, 0.0))),
)
STRIKES = 2


@pytest.fixture(scope="module")
def record():
    return episodes.run_global(SCENE, lambda obs: 4, EvaluationConfig(global_max_strikes=STRIKES))


def test_disturbance_metrics_follow_from_the_obstacle_poses(record):
    # The same strikes replayed on a fresh twin leave the obstacles where the record says.
    twin = MujocoStrikeEnv(SCENE, EvaluationConfig().env_config("global"))
    for _ in range(STRIKES):
        twin.step(4)
    _, final = twin.object_poses()
    initial = np.array([o.pose for o in SCENE.obstacles])
    np.testing.assert_allclose(record["obstacles_initial"], initial, atol=1e-6)
    np.testing.assert_allclose(record["obstacles_final"], final, atol=1e-6)
    assert record["strikes"] == STRIKES and not record["success"]

    moved = np.linalg.norm(final[:, :2] - initial[:, :2], axis=1)
    assert moved[0] > 0.01  # the cuboid was shoved
    turned = np.abs((final[:, 2] - initial[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    assert turned[0] > 0.01  # and turned
    assert record["apd"] == pytest.approx(moved.sum(), abs=1e-6)
    assert record["aad"] == pytest.approx(turned[0], abs=1e-6)  # a cylinder's yaw does not count
    assert record["max_obstacle_displacement"] == pytest.approx(moved.max(), abs=1e-6)


def test_astar_episode_record():
    scene = load_scenes(evaluation.SCENES_PATH)[0]
    record = evaluation.run_astar_lowlevel(scene, policies.scripted_lowlevel_policy)
    assert set(metrics.REQUIRED_KEYS) <= set(record)
    assert record["name"] == scene.name and record["framework"] == "astar_lowlevel"
    planned = np.array(record["planned_path"])
    np.testing.assert_allclose(planned[0], scene.target_pose[:2], atol=1e-5)
    np.testing.assert_allclose(planned[-1], scene.goal[:2], atol=1e-5)
    assert record["success"] == (record["final_position_error"] < 0.05)
    assert record["strikes"] == len(record["strike_log"]) > 0
    assert len(record["executed_path"]) > record["strikes"]
    assert record["planning_time_s"] > 0 and record["wall_clock_s"] > record["planning_time_s"]
    assert len(record["obstacles_final"]) == len(scene.obstacles)
    metrics.summarize([record])


class _RankedPolicy:
    """Always prefers pushing +x (action 0), then +y (action 4), then the rest."""

    def ranked_actions(self, obs):
        return [0, 4] + [a for a in range(16) if a not in (0, 4)]

    def __call__(self, obs):
        return 0


def test_a_blocked_favourite_strike_falls_back_to_the_next_executable_one(blocked_scene):
    from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv

    scene = blocked_scene
    config = evaluation.EvaluationConfig()
    env = MujocoStrikeEnv(scene, config.env_config("lowlevel"))
    assert env.plan_motion(0).status == "blocked"
    episode = episodes._Episode(scene, env, config)
    assert episode.choose(_RankedPolicy(), env.observe())[0] == 4
    assert episode.fallbacks == 1
    strict = episodes._Episode(scene, env, evaluation.EvaluationConfig(executable_fallback=False))
    assert strict.choose(_RankedPolicy(), env.observe())[0] == 0


# ----------------------------------------------------------------------------- faults
