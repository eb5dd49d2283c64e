"""The frameworks an evaluation compares, by name, label and the agent each one's policy is.

This module imports nothing heavy, so that a command line can read it before choosing MuJoCo's
OpenGL backend.
"""

from mjx_strike.core.tasks import GLOBAL, LOWLEVEL

FRAMEWORKS = ("astar_lowlevel", "global_rl", "global_shielded", "mjx_lookahead")
# The paper's two frameworks: what an evaluation runs unless told otherwise.
DEFAULT_FRAMEWORKS = ("astar_lowlevel", "global_rl")
FRAMEWORK_LABELS = {
    "astar_lowlevel": "A* + low-level RL",
    "global_rl": "Global RL",
    "global_shielded": "Global RL + shield",
    "mjx_lookahead": "MJX lookahead",
}
# What each learned framework's policy is: the agent whose checkpoint it loads (the shielded
# global agent, ``evaluation.shield``, the global one's). The lookahead planner
# (``evaluation.lookahead``) loads none of its own.
FRAMEWORK_AGENTS = {"astar_lowlevel": LOWLEVEL, "global_rl": GLOBAL, "global_shielded": GLOBAL}
# Who picks the lookahead's first strikes when it simulates fewer than all: a rule on their push
# direction, or the low-level striker (the A* framework's checkpoint).
LOOKAHEAD_PROPOSERS = ("direction", "striker")
