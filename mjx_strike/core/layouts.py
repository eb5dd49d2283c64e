"""Where an obstacle goes to block the straight path: one rule for training's layouts
(``envs.strike_env``) and the evaluation's generated scenes (``evaluation.scene_sets``), so that the
global agent can be trained on tables like the ones it is measured on."""

# A blocking obstacle stands this far along the straight target-to-goal line (fractions of it),
BLOCKING_ALONG = (0.3, 0.7)
# at most this far to either side of the line (metres); a second obstacle that also stands near the
# line (generated scenes only) stands within WEAVING_OFFSET, so that the detour has to weave.
BLOCKING_OFFSET = 0.03
WEAVING_OFFSET = 0.09
# Goals this far from the target's start (metres): every generated scene, and training's blocked layouts.
GOAL_DISTANCE = (0.25, 0.40)
