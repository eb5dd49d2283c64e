"""The Gymnasium vector API's construction: ``make_vec`` builds the MJX batch with the single
environment's spaces batched and same-step autoreset; bad arguments are named. Stepping it is
tested beside the compiled environment it wraps (tests/test_strike_env.py for the low-level task,
tests/test_strike_env_global.py for the global one), which shares its programs. Skipped without
the gym extra."""

import pytest

gymnasium = pytest.importorskip("gymnasium", reason='Gymnasium is not installed (pip install -e ".[gym]")')

import mjx_strike.gym as strike_gym  # noqa: E402  (registers the environments)
from mjx_strike.envs.config import EnvConfig  # noqa: E402
from mjx_strike.gym.vector import StrikeVectorEnv  # noqa: E402


@pytest.mark.parametrize("task", sorted(strike_gym.ENV_IDS))
def test_make_vec_builds_the_batch_with_batched_spaces_and_same_step_autoreset(task):
    vector = gymnasium.make_vec(strike_gym.ENV_IDS[task], num_envs=3, max_strikes=4)
    env = vector.unwrapped
    assert isinstance(env, StrikeVectorEnv) and env.num_envs == 3 and env.config.task == task
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    assert env.single_action_space == gymnasium.spaces.Discrete(16)
    assert env.action_space == gymnasium.spaces.MultiDiscrete([16] * 3)
    assert env.observation_space == gymnasium.vector.utils.batch_space(env.single_observation_space, 3)
    assert env.single_observation_space == strike_gym.StrikeGymEnv(task).observation_space
    assert env.config.max_strikes == 4 and env.config.impl == EnvConfig.impl
    with pytest.raises(RuntimeError, match="call reset\\(\\) before step\\(\\)"):
        env.step([0, 0, 0])
    # Gymnasium's own vector over the plain-MuJoCo twin stays one mode away.
    synced = gymnasium.make_vec(strike_gym.ENV_IDS[task], num_envs=2, vectorization_mode="sync")
    assert isinstance(synced, gymnasium.vector.SyncVectorEnv)
    synced.close()


def test_the_global_space_leaves_out_the_height_map_where_the_config_does():
    env = StrikeVectorEnv(2, task="global", render_heightmap=False)
    assert "heightmap" not in env.single_observation_space.spaces
    assert set(env.single_observation_space.spaces) == {"vector", "object_kinds", "object_poses", "object_sizes"}


def test_bad_constructor_arguments_are_named():
    with pytest.raises(ValueError, match="num_envs must be a positive integer, got 0"):
        StrikeVectorEnv(0)
    with pytest.raises(ValueError, match="array must be one of"):
        StrikeVectorEnv(2, array="torch")
    with pytest.raises(TypeError, match="unknown EnvConfig field\\(s\\) \\['max_strike'\\]"):
        StrikeVectorEnv(2, max_strike=3)
    with pytest.raises(ValueError, match="max_strikes"):
        StrikeVectorEnv(2, max_strikes=0)
