"""The shielded global agent (``decision.shield``) on the CPU: it vetoes a favourite strike that
would shove an obstacle or push the target towards the edge, plays the agent's own choice where
nothing is in the way, repeats its decisions for a seed, and keeps the shipped agent further from
s07's obstacles than it keeps alone, through the evaluation's runner and report; the A* striker's
edge guard."""

import pickle

import numpy as np
import pytest

from mjx_strike import evaluate as evaluate_cli
from mjx_strike.decision.config import EdgeGuardConfig, ShieldConfig
from mjx_strike.decision.policies import load_policy
from mjx_strike.decision.shield import EdgeGuard, GuardedStriker, Shield, distance_to_edge
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv
from mjx_strike.evaluation import report, runner
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.evaluation.episodes import Episode
from mjx_strike.scene import io as scene_io
from mjx_strike.scene.schema import Obstacle, Scene

SHIPPED = scene_io.load_scenes("scenes/paper12.json")
# s02: the straight path to the goal is free.
EASY = next(scene for scene in SHIPPED if scene.name == "s02")
# A cuboid 1 cm beyond the target's +x face: strike 0 (along +x) shoves it, strike 4 (along +y)
# pushes the target past it.
CRAMPED = Scene(
    "cramped",
    (0.08, 0.08, 0.03),
    (0.0, 0.0, 0.0),
    (0.0, 0.2, 0.0),
    (Obstacle("cuboid", (0.06, 0.06, 0.04), (0.08, 0.0, 0.0)), Obstacle("cylinder", (0.02, 0.04), (-0.15, -0.15, 0.0))),
)

# A target 5 cm inside the table's +x edge, nothing near it: strike 0 (along +x) pushes it to the
# rim or over, strike 8 (along -x) back towards the goal.
AT_THE_EDGE = Scene(
    "edge",
    (0.08, 0.08, 0.03),
    (0.20, 0.0, 0.0),
    (0.0, 0.0, 0.0),
    (Obstacle("cylinder", (0.02, 0.04), (-0.15, -0.15, 0.0)), Obstacle("cylinder", (0.02, 0.04), (-0.15, 0.15, 0.0))),
)


class FixedRanking:
    """A global agent that ranks its strikes in a fixed order, whatever it sees."""

    def __init__(self, ranked):
        self.ranked = list(ranked)

    def ranked_actions(self, obs):
        return self.ranked

    def __call__(self, obs):
        return self.ranked[0]


@pytest.fixture(scope="module")
def shield():
    return Shield(load_policy("checkpoints/global.msgpack", "global"), ShieldConfig())


def poses(scene):
    return np.asarray(scene.target_pose), np.array([obstacle.pose for obstacle in scene.obstacles])


def test_a_favourite_strike_into_an_obstacle_is_vetoed_within_the_episodes_budget(shield):
    agent = shield.agent
    shield.agent = FixedRanking([0, 4, *range(5, 16), 1, 2, 3])
    try:
        decision = shield.decide(CRAMPED, None, *poses(CRAMPED), poses(CRAMPED)[1], strike_number=1)
    finally:
        shield.agent = agent
    assert decision.vetoed and decision.ranked[0] == 4
    # Strike 0 comes after the clear candidates; the strikes not simulated keep the agent's order.
    assert decision.ranked.index(0) >= decision.clear >= 1
    assert sorted(decision.ranked[:4]) == [0, 4, 5, 6] and decision.ranked[4:] == [*range(7, 16), 1, 2, 3]
    # Strike 4 pushes the target along +y.
    assert decision.predicted_xy[1] > CRAMPED.target_pose[1] + 0.02

    # The budget is the episode's: with the cuboid already 1 cm from where it began, no strike is
    # clear, and the candidates go least disturbing first, so the shove comes after the others.
    target, obstacles = poses(CRAMPED)
    began = obstacles - [[0.01, 0.0, 0.0], [0.0, 0.0, 0.0]]
    shield.agent = FixedRanking([0, 4, *range(5, 16), 1, 2, 3])
    try:
        spent = shield.decide(CRAMPED, None, target, obstacles, began, strike_number=1)
    finally:
        shield.agent = agent
    assert spent.clear == 0 and spent.vetoed and spent.ranked[0] in (4, 5, 6)
    assert spent.ranked.index(0) > spent.ranked.index(4)


def test_a_favourite_strike_towards_the_edge_is_vetoed(shield):
    agent = shield.agent
    shield.agent = FixedRanking([0, 8, *range(1, 8), *range(9, 16)])
    try:
        decision = shield.decide(AT_THE_EDGE, None, *poses(AT_THE_EDGE), poses(AT_THE_EDGE)[1], strike_number=1)
    finally:
        shield.agent = agent
    assert decision.vetoed and decision.ranked[0] == 8
    assert decision.predicted_xy[0] < AT_THE_EDGE.target_pose[0] - 0.02


def test_decisions_repeat_for_a_seed_and_survive_pickling(shield):
    obs = MujocoStrikeEnv(EASY, EvaluationConfig().env_config("global")).observe()
    first = shield.decide(EASY, obs, *poses(EASY), poses(EASY)[1], strike_number=1)
    # Worker processes get the agent and the settings with the shield.
    again = pickle.loads(pickle.dumps(shield)).decide(EASY, obs, *poses(EASY), poses(EASY)[1], strike_number=1)
    assert first.ranked == again.ranked and first.clear == again.clear
    np.testing.assert_allclose(first.predicted_xy, again.predicted_xy, atol=1e-6)
    # Nothing in the way: the agent's own favourite is played.
    assert not first.vetoed and first.ranked[0] == shield.agent.ranked_actions(obs)[0]


def test_the_shipped_agent_behind_the_shield_disturbs_s07s_obstacles_less_than_alone(shield):
    # s07's goal sits next to an obstacle: alone the shipped agent moves it more than 1 cm in most
    # replicas (Table I). Behind the shield it moves it less in every replica, by a margin no
    # chaotic contact closes; how far below 1 cm it stays depends on the tip model's prediction
    # and on the CPU's floating point (XLA compiles for the processor it runs on).
    hard = next(scene for scene in SHIPPED if scene.name == "s07")
    deciders = {"global_shielded": shield, "global_rl": shield.agent}
    results = runner.evaluate([hard], deciders, EvaluationConfig(), progress=False, replicas=2)
    summary = results.summary("global_shielded")
    episodes = summary.episodes()
    alone = results.summary("global_rl").episodes()
    assert [episode.replica for episode in episodes] == [0, 1]
    for record, unshielded in zip(episodes, alone, strict=True):
        assert record.success, record.reason
        assert unshielded.max_obstacle_displacement > 0.01
        assert record.max_obstacle_displacement < unshielded.max_obstacle_displacement - 0.003
        # The played strikes' predictions came true within 1 cm for most of them.
        assert 1 <= record.decisions.predictions <= record.strikes
        assert record.decisions.predictions_within_1cm >= 0.5 * record.decisions.predictions
        assert record.decisions.time_s > 0
    mean = np.mean([record.max_obstacle_displacement for record in episodes])
    assert mean <= 0.6 * np.mean([record.max_obstacle_displacement for record in alone])
    # Alone the agent shoves an obstacle here: the shield had to say no at least once.
    assert sum(record.shield.vetoes for record in episodes) >= 1
    assert summary.shield_vetoes.value == pytest.approx(np.mean([record.shield.vetoes for record in episodes]))
    table = report.format_table(results)
    assert "Global RL + shield" in table and f"{summary.shield_vetoes.value:.1f} of the agent's favourite " \
        "strikes vetoed per episode" in table


def test_a_shield_needs_an_agent_that_ranks_its_strikes():
    with pytest.raises(ValueError, match="ranks its strikes"):
        Shield(lambda obs: 0)


@pytest.mark.parametrize("flags, message", [
    (["--shield-candidates", "0"], "--shield-candidates must be in [1, 16], got 0"),
    (["--shield-samples", "0"], "--shield-samples must be a positive integer, got 0"),
    (["--shield-threshold", "-0.01"], "--shield-threshold must be a finite number > 0, got -0.01"),
    (["--shield-edge-margin", "0.3"], "--shield-edge-margin must be less than 0.25, got 0.3"),
    (["--global-checkpoint", "missing.msgpack"], "--global-checkpoint"),
])
def test_evaluate_rejects_impossible_shield_settings(capsys, flags, message):
    assert evaluate_cli.main(["--scenes", "1", "--frameworks", "global_shielded", *flags,
                              "--json", "unused.json"]) == 2
    assert message in capsys.readouterr().err


# ------------------------------------------------------------------------- the edge guard
def episode_at(scene):
    """A fresh A* episode of ``scene``: the twin with the scene's poses and goal."""
    return Episode(scene, "lowlevel", EvaluationConfig())


def test_the_edge_guard_puts_a_strike_off_the_table_last_and_leaves_the_centre_alone():
    """Near the edge the striker's favourite (strike 0, along +x, 5 cm from the +x edge) is
    predicted to leave the target at the rim or beyond: the guard plays its next best instead, and
    counts the intervention; at the table's centre the striker's own order stands, unsimulated."""
    striker = FixedRanking([0, 8, *range(1, 8), *range(9, 16)])
    guard = EdgeGuard(striker, EdgeGuardConfig(enabled=True))
    assert distance_to_edge(AT_THE_EDGE.target_pose) == pytest.approx(0.05)
    guarded = GuardedStriker(guard, episode_at(AT_THE_EDGE))
    ranked = guarded.ranked_actions(None)
    assert ranked[0] == 8 and ranked.index(0) >= 1 and sorted(ranked) == list(range(16))
    assert guarded.vetoes == 1 and guarded(None) == 8
    away = GuardedStriker(guard, episode_at(CRAMPED))
    assert not guard.near_edge(CRAMPED.target_pose)
    assert away.ranked_actions(None) == striker.ranked and away.vetoes == 0
    # The guard travels to worker processes with its striker and settings.
    again = pickle.loads(pickle.dumps(guard))
    assert again.config == guard.config and again.striker.ranked == striker.ranked


# The target 5 cm inside the +x edge with a cuboid 1 cm beyond its +y face: strike 4 (along +y)
# keeps the target on the table and shoves the cuboid, strike 8 (along -x) does neither.
AT_THE_EDGE_CRAMPED = Scene(
    "edge-cramped",
    (0.08, 0.08, 0.03),
    (0.20, 0.0, 0.0),
    (0.0, 0.0, 0.0),
    (Obstacle("cuboid", (0.06, 0.06, 0.04), (0.20, 0.08, 0.0)), Obstacle("cylinder", (0.02, 0.04), (-0.15, -0.15, 0.0))),
)


def test_near_the_edge_a_strike_that_keeps_off_the_obstacles_goes_first():
    """Of the strikes that keep the target inside, the guard plays first those predicted to leave
    every obstacle within the episode's budget, in the striker's order; with the budget already
    spent, the least disturbing first."""
    striker = FixedRanking([4, 8, *range(0, 4), *range(5, 8), *range(9, 16)])
    guard = EdgeGuard(striker, EdgeGuardConfig(enabled=True))
    target, obstacles = poses(AT_THE_EDGE_CRAMPED)
    decision = guard.decide(AT_THE_EDGE_CRAMPED, None, target, obstacles, obstacles, AT_THE_EDGE_CRAMPED.goal, 1)
    assert decision.vetoed and decision.ranked[0] == 8 and decision.clear >= 1
    assert decision.ranked.index(4) >= decision.clear and sorted(decision.ranked) == list(range(16))
    # Strike 8 pushes the target along -x, away from the edge.
    assert decision.predicted_xy[0] < AT_THE_EDGE_CRAMPED.target_pose[0] - 0.02
    # The cuboid already 1 cm from where it began: nothing is clear, the shove still goes after strike 8.
    began = obstacles - [[0.0, 0.01, 0.0], [0.0, 0.0, 0.0]]
    spent = guard.decide(AT_THE_EDGE_CRAMPED, None, target, obstacles, began, AT_THE_EDGE_CRAMPED.goal, 1)
    assert spent.clear == 0 and spent.ranked.index(4) > spent.ranked.index(8)


def test_the_edge_guard_needs_a_striker_that_ranks_and_a_trained_one(tmp_path, capsys):
    with pytest.raises(ValueError, match="the edge guard needs a striker that ranks its strikes"):
        EdgeGuard(lambda obs: 0)
    code = evaluate_cli.main(["--scenes", "1", "--policy", "scripted", "--frameworks", "astar_lowlevel",
                              "--edge-guard", "--json", str(tmp_path / "r.json")])
    assert code == 2 and "--edge-guard needs the striker's ranking" in capsys.readouterr().err
    code = evaluate_cli.main(["--scenes", "1", "--frameworks", "global_rl", "--edge-guard", "--json",
                              str(tmp_path / "r.json")])
    assert code == 2 and "--edge-guard sets astar_lowlevel, which is not among the frameworks run" in \
        capsys.readouterr().err
