"""tools/arm_parity.py: MJX stepping the plain-MuJoCo twin's own arm model stays with the twin.

Case 2 of the parity test (seed 5) is a clean edge strike: the twin pushes the target 5 cm, and
MJX-JAX, given the twin's model, state and servo set points, ends within 0.01 mm of it (the
parity test's tip model: several millimetres). A corner strike can part by millimetres even here
(contacts are chaotic), so the bound is for this case, not for every case.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import arm_parity  # noqa: E402

from mjx_strike.core import strike
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv
from mjx_strike.evaluation.scene_sets import make_scenes


def test_mjx_on_the_twins_arm_ends_where_the_twin_does():
    scene, action = arm_parity.parity_cases(seed=5, count=8)[2]
    result = arm_parity.compare(MujocoStrikeEnv(scene), action, "jax")
    position, yaw, obstacle = arm_parity.gaps(result)
    push = np.linalg.norm(result["twin"][:2] - result["start"][:2])
    assert 0.03 < push < 0.06, push
    assert position < 0.5e-3, position
    assert yaw < 0.01, yaw
    assert obstacle == 0.0


def test_random_scenes_are_struck_at_their_first_obstacle():
    twin = MujocoStrikeEnv(make_scenes(1, seed=5)[0])
    target, obstacles = twin.object_poses()
    to_obstacle = obstacles[0, :2] - target[:2]
    direction = np.asarray(strike.push_direction(arm_parity.strike_at_obstacle(twin)))
    assert direction @ to_obstacle / np.linalg.norm(to_obstacle) >= np.cos(np.pi / strike.NUM_ACTIONS) - 1e-6


def test_bad_arguments_exit_2(capsys):
    assert arm_parity.main(["--cases", "0"]) == 2
    assert "--cases must be positive" in capsys.readouterr().err
    assert arm_parity.main(["--random", "2", "--strikes", "0"]) == 2
    assert "--strikes must be positive" in capsys.readouterr().err
    assert arm_parity.main(["--robot", "arm", "--random", "2"]) == 2
    assert "does not take --random" in capsys.readouterr().err
    assert arm_parity.main(["--dwell-time", "-1"]) == 2
    assert "--dwell-time must be >= 0" in capsys.readouterr().err
