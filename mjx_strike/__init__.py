"""mjx_strike: push-by-strike tabletop manipulation at GPU speed on MuJoCo MJX.

The names below are loaded on first use, so that importing a command-line module (which must
choose MuJoCo's OpenGL backend before MuJoCo is imported) does not import MuJoCo.
"""

import importlib

_EXPORTS = {
    "EnvConfig": "mjx_strike.envs.strike_env",
    "State": "mjx_strike.envs.strike_env",
    "StrikeEnv": "mjx_strike.envs.strike_env",
    "Transition": "mjx_strike.envs.rollout",
    "random_policy": "mjx_strike.envs.rollout",
    "rollout": "mjx_strike.envs.rollout",
    "StrikeConfig": "mjx_strike.core.strike",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'mjx_strike' has no attribute {name!r}")
