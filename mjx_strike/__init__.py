"""mjx_strike: push-by-strike tabletop manipulation at GPU speed on MuJoCo MJX."""

import contextlib
import io
import sys

# MJX prints "Failed to import warp" twice at import where its optional Warp backend is absent,
# which this package does not use: keep those lines off every command's output, pass the rest on.
with contextlib.redirect_stdout(io.StringIO()) as _mjx_import_output:
    from mujoco import mjx  # noqa: F401
sys.stdout.writelines(
    line for line in _mjx_import_output.getvalue().splitlines(keepends=True)
    if not line.startswith("Failed to import")
)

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
