"""mjx_strike: push-by-strike tabletop manipulation at GPU speed on MuJoCo MJX."""

from mjx_strike.env import EnvConfig, State, StrikeEnv
from mjx_strike.rollout import Transition, random_policy, rollout
from mjx_strike.strike import StrikeConfig

__all__ = [
    "EnvConfig",
    "State",
    "StrikeConfig",
    "StrikeEnv",
    "Transition",
    "random_policy",
    "rollout",
]
