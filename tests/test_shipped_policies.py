"""The shipped checkpoints still work: A* + the low-level striker on the 12 shipped scenes."""

from pathlib import Path

import numpy as np
import pytest

from mjx_strike import evaluation
from mjx_strike.policies import load_policy
from mjx_strike.scene import load_scenes

ROOT = Path(__file__).resolve().parent.parent
LOWLEVEL = ROOT / "checkpoints" / "lowlevel.msgpack"
GLOBAL = ROOT / "checkpoints" / "global.msgpack"


def test_astar_with_the_shipped_lowlevel_policy_solves_the_shipped_scenes():
    policy = load_policy(LOWLEVEL, "lowlevel")
    scenes = load_scenes(evaluation.SCENES_PATH)[:12]
    records = [evaluation.run_astar_lowlevel(scene, policy) for scene in scenes]
    failures = [(r["name"], r["reason"]) for r in records if not r["success"]]
    assert sum(r["success"] for r in records) >= 11, failures
    # The paper's Table I figure for A* + low-level RL, which the default planner beats.
    average_apd = np.mean([r["apd"] for r in records])
    assert average_apd <= 6.06e-3, [(r["name"], round(r["apd"], 4)) for r in records]


@pytest.mark.parametrize("path, agent", [(LOWLEVEL, "lowlevel"), (GLOBAL, "global")])
def test_shipped_checkpoints_fit_their_networks(path, agent):
    # Loading checks every parameter's shape against the agent's network; then it must act.
    policy = load_policy(path, agent)
    vector = np.array([0.0, 0.0, 0.0, 0.1, 0.1, 0.0], np.float32)
    obs = vector if agent == "lowlevel" else {"heightmap": np.zeros((224, 224, 1), np.float32), "vector": vector}
    assert 0 <= policy(obs) < 16
