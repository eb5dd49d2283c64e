"""``global_shielded``: the global agent with a shield that simulates its favourite strikes in MJX
and vetoes those predicted to disturb an obstacle or to bring the target near the table's edge.

At every strike the global agent ranks its 16 strikes by Q-value, as in ``global_rl``. Its
``candidates`` best run from the current poses of the target and the obstacles in one batched MJX
rollout of the global task's tip model, each under ``physics_samples`` draws of friction and
masses from the training ranges (sizes and poses are known, the physics is not:
``lookahead.drawn_physics``). A strike is *clear* where, under every draw, it can be made (in
reach, not onto an obstacle, physics that does not blow up), leaves the target's centre at least
``edge_margin`` inside the table's edge (the prediction errs by about a centimetre, and a target
predicted to stop at the rim falls off it often enough), and leaves every obstacle within
``threshold`` of where it stood when the episode began: the budget is the episode's, since
strikes that each nudge an obstacle a few millimetres add up to a collision. The agent's best
clear strike is played; the goal-seeking stays the agent's own, the shield only says no. Where
no candidate is clear (an obstacle already moved beyond the budget, or every candidate disturbs
or nears the edge), the playable candidates that keep the target inside the margin go first,
each group least disturbing first (the largest predicted obstacle move in this strike under any
draw), and the strikes not simulated follow in the agent's order for the evaluation's
executable fallback.

Unlike ``mjx_lookahead`` the shield follows no A* path and scores no progress: it changes the
agent's choice only where a collision or the edge is predicted. Its predictions are the tip model's, so they
err by the MJX-to-arm gap and by the drawn physics (README, parity); each decision records the
played strike's predicted target position, which the episode compares with the arm's.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_strike.core import rules
from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.core.shapes import TABLE_HALF_EXTENT
from mjx_strike.core.strike import NUM_ACTIONS
from mjx_strike.core.tasks import GLOBAL
from mjx_strike.envs.strike_env import EnvConfig, StrikeTask
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.evaluation.lookahead import drawn_physics, obstacle_slots
from mjx_strike.scene.schema import Scene


@dataclasses.dataclass(frozen=True)
class ShieldConfig:
    """How the shield checks the agent's strikes: its ``candidates`` best each under
    ``physics_samples`` draws (``seed`` makes them repeat); a strike predicted, under any draw,
    to leave an obstacle further than ``threshold`` (metres) from its pose at the episode's start
    or the target's centre within ``edge_margin`` (metres) of the table's edge is vetoed. The
    default threshold is half the distance that makes a success not collision-free, room for the
    prediction's error; the default margin keeps every goal of the shipped and generated scenes
    (at most 0.17 m from the table's centre) reachable."""

    candidates: int = 4
    physics_samples: int = 1
    threshold: float = COLLISION_FREE_THRESHOLD / 2
    edge_margin: float = 0.03
    seed: int = 0

    def validate(self) -> None:
        if not 1 <= self.candidates <= NUM_ACTIONS:
            raise ValueError(f"shield candidates must be in [1, {NUM_ACTIONS}], got {self.candidates}")
        if self.physics_samples < 1:
            raise ValueError(f"shield physics_samples must be >= 1, got {self.physics_samples}")
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise ValueError(f"shield threshold must be a finite number > 0 (metres), got {self.threshold}")
        if not 0 <= self.edge_margin < TABLE_HALF_EXTENT:
            raise ValueError(
                f"shield edge_margin must be in [0, {TABLE_HALF_EXTENT}) metres (the table's half-width), "
                f"got {self.edge_margin}"
            )


@dataclasses.dataclass(frozen=True)
class ShieldDecision:
    ranked: list[int]  # every strike, the one to play first
    vetoed: bool  # the agent's favourite was not ranked first
    clear: int  # candidates predicted clear
    predicted_xy: np.ndarray  # [2] where the first-ranked strike was predicted to leave the target
    seconds: float


class Shield:
    """The shield of one evaluation process around ``agent`` (a global policy that ranks its
    strikes, ``policies.QPolicy``): its MJX task and jitted prediction, built once and reused for
    every scene (sizes, poses and goals are inputs)."""

    def __init__(self, agent, config: ShieldConfig = ShieldConfig(), evaluation: EvaluationConfig = EvaluationConfig()):
        config.validate()
        if getattr(agent, "ranked_actions", None) is None:
            raise ValueError("the shield needs a global agent that ranks its strikes")
        self.agent = agent
        self.config = config
        self.evaluation = evaluation
        self.env_config = EnvConfig(task=GLOBAL, goal_threshold=evaluation.goal_threshold, render_heightmap=False)
        self.task = StrikeTask(self.env_config)
        self._predict = jax.jit(self._predicted_strikes)

    def __getstate__(self) -> dict:
        # For worker processes: the agent and the settings travel, the task and the jitted
        # prediction are rebuilt.
        return {"agent": self.agent, "config": self.config, "evaluation": self.evaluation}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["agent"], state["config"], state["evaluation"])

    def _predicted_strikes(self, actions, params, target, obstacles, start_obstacles, goal):
        """For the strikes ``actions`` [C] under the draws ``params`` (leading axis [K]): whether
        each can be made under every draw [C], its largest obstacle move under any draw [C], the
        largest distance it leaves an obstacle from ``start_obstacles`` [M, 3] under any draw [C],
        whether it keeps the target's centre ``edge_margin`` inside the table's edge under every
        draw [C], and the target's position after it averaged over the draws [C, 2]."""
        task = self.task

        def one(params, action):
            data = task.place(params, target, obstacles)
            before_target, before_obstacles = task.object_poses(data)
            data, plan, blocked = task.run_strike(params, data, action)
            after_target, after_obstacles = task.object_poses(data)
            outcome = rules.strike_outcome(
                self.env_config, before_target, after_target, data.qpos[task.index.target_qpos + 2],
                before_obstacles, after_obstacles, goal,
            )
            present = params.obstacle_present
            moved = jnp.max(jnp.where(present, outcome["obstacle_moved"], 0.0))
            from_start = jnp.linalg.norm(after_obstacles[:, :2] - start_obstacles[:, :2], axis=-1)
            from_start = jnp.max(jnp.where(present, from_start, 0.0))
            playable = plan.reachable & ~blocked & ~task.diverged(data)
            inside = jnp.all(jnp.abs(after_target[:2]) <= TABLE_HALF_EXTENT - self.config.edge_margin)
            inside = inside & ~outcome["out_of_bounds"]
            return playable, moved, from_start, inside, after_target[:2]

        per_draw = jax.vmap(lambda p: jax.vmap(lambda a: one(p, a))(actions))
        playable, moved, from_start, inside, xy = per_draw(params)  # [K, C] each, xy [K, C, 2]
        return (jnp.all(playable, 0), jnp.max(moved, 0), jnp.max(from_start, 0), jnp.all(inside, 0),
                jnp.mean(xy, 0))

    def decide(self, scene: Scene, obs, target, obstacles, start_obstacles, strike_number: int) -> ShieldDecision:
        """The strikes to play, best first, from the agent's observation ``obs``, the current
        poses (target [3], the scene's obstacles [K, 3]) and the obstacles' poses when the
        episode began [K, 3]."""
        began = time.perf_counter()
        ranked = list(self.agent.ranked_actions(obs))
        candidates = ranked[: self.config.candidates]
        playable, moved, from_start, inside, xy = (
            np.asarray(v)
            for v in self._predict(
                jnp.asarray(candidates, jnp.int32),
                drawn_physics(scene, self.evaluation, self.env_config, self.config.physics_samples,
                              self.config.seed, strike_number),
                jnp.asarray(target, jnp.float32),
                jnp.asarray(obstacle_slots(obstacles)),
                jnp.asarray(obstacle_slots(start_obstacles)),
                jnp.asarray(scene.goal, jnp.float32),
            )
        )
        clear = playable & inside & (from_start <= self.config.threshold)
        order = [i for i in range(len(candidates)) if clear[i]]
        # The rest: playable ones first, those that keep the target inside the margin first among
        # them, each group least disturbing first, ties in the agent's order.
        rest = sorted((i for i in range(len(candidates)) if not clear[i]),
                      key=lambda i: (not playable[i], not inside[i], float(moved[i]) if playable[i] else 0.0, i))
        order += rest
        played = [candidates[i] for i in order] + ranked[len(candidates):]
        return ShieldDecision(
            ranked=played,
            vetoed=played[0] != ranked[0],
            clear=int(clear.sum()),
            predicted_xy=np.asarray(xy[order[0]], float),
            seconds=time.perf_counter() - began,
        )


def shield_note(config: ShieldConfig) -> str:
    return (
        f"global RL + shield: the agent's {config.candidates} best strikes simulated under "
        f"{config.physics_samples} physics draw{'s' * (config.physics_samples > 1)} each, vetoed where one "
        f"leaves an obstacle more than {100 * config.threshold:g} cm from its start or the target's centre "
        f"within {100 * config.edge_margin:g} cm of the table's edge"
    )
