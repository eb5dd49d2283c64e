"""The frameworks an evaluation compares: one object each, the one place that says what it is.

A :class:`Framework` has its name and label, the paper's Table I figures where the paper has the
framework, the agents whose policy files it loads, the field of ``EvaluationConfig`` holding its
own settings, how its decision maker is built, how one of its episodes runs, and what the report
adds for it. The command lines' choices and defaults, the report's rows and lines, the figures'
labels and the checkpoint loading all come from :data:`FRAMEWORKS`; a new framework is one more
class and one more row of it here (and its tests).

This module imports neither MuJoCo nor JAX: the heavy parts are imported where a framework is
built or run, so that a command line can read the registry before choosing MuJoCo's OpenGL
backend.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from mjx_strike.core.tasks import GLOBAL, LOWLEVEL
from mjx_strike.evaluation.config import EvaluationConfig, FrameHook


@dataclasses.dataclass(frozen=True)
class PaperFigures:
    """The paper's Table I for a framework, on its own 12 scenes (APD in metres, AAD in radians)."""

    success_rate: float
    avg_apd: float
    avg_aad: float


@dataclasses.dataclass(frozen=True)
class Built:
    """A framework made ready to run: its decision maker (None where it cannot run as asked, with
    a note saying why), the notes to print, and its identity for resuming (what its decisions
    depend on: settings and policy files' SHA-256)."""

    decider: Any
    notes: tuple[str, ...]
    identity: str


@dataclasses.dataclass(frozen=True)
class Framework:
    """One framework (see the module docstring): what it is, as data, and how it works, in the
    methods its class fills in. ``paper``: the paper's Table I figures, where the paper has the
    framework; ``default``: run unless told otherwise (the paper's own frameworks); ``may_use``:
    the agents whose policy files it may load (``agents`` says which under given settings);
    ``config_field``: the field of ``EvaluationConfig`` holding its own settings, which a command
    line's group of flags describes as ``description``."""

    name: str
    label: str
    paper: PaperFigures | None = None
    default: bool = False
    may_use: tuple[str, ...] = ()
    config_field: str | None = None
    description: str = ""

    def agents(self, config: EvaluationConfig) -> tuple[str, ...]:
        """The agents whose policy files this framework loads under ``config``."""
        return self.may_use

    def build(self, config: EvaluationConfig, policies: dict, digests: dict[str, str], scripted: bool) -> Built:
        """The framework ready to run under ``config`` with the loaded ``policies`` ({agent:
        QPolicy}) whose files have the SHA-256 ``digests``; ``scripted`` stands a scripted striker
        in for the low-level policy."""
        raise NotImplementedError

    def run_episode(self, scene, decider, config: EvaluationConfig, replica: int, frame_hook: FrameHook | None = None):
        """One episode's :class:`~mjx_strike.evaluation.records.EpisodeRecord`."""
        raise NotImplementedError

    def report_lines(self, summary) -> list[str]:
        """Lines the report adds for this framework's :class:`FrameworkSummary`."""
        return []

    def simulated_per_decision(self, config: EvaluationConfig) -> int:
        """The strikes it simulates in one batched MJX rollout before each strike it makes."""
        return 0


def _decision_time(summary) -> str:
    return f"{summary.decision_time_s.value:.2f} s per decision (episodes' medians)"


def _predictions(summary) -> str:
    """How often a planner's prediction of the strike it made came true, as the report words it."""
    within = 100 * summary.prediction_accuracy
    return f"put the target within 1 cm of where the arm's did in {within:.0f}% of strikes"


class AstarLowlevel(Framework):
    """The disentangled framework: A* plans the target's path around the obstacles, and the
    low-level striker, which never sees them, strikes towards each waypoint in turn."""


    def build(self, config, policies, digests, scripted):
        guard = config.edge_guard
        if scripted:
            from mjx_strike.decision.policies import scripted_lowlevel_policy

            note = f"{self.label} runs with the scripted striker (--policy scripted), not a trained one"
            if guard.enabled:
                raise ValueError("--edge-guard needs the striker's ranking of its strikes, which the scripted one "
                                 "(--policy scripted) has not")
            return Built(scripted_lowlevel_policy, (note,), "scripted")
        if not guard.enabled:
            return Built(policies[LOWLEVEL], (), digests[LOWLEVEL])
        from mjx_strike.decision.shield import EdgeGuard

        note = (f"{self.label}: within {100 * guard.distance:g} cm of the table's edge the striker's "
                f"{guard.candidates} best strikes simulated under {guard.physics_samples} physics "
                f"draw{'s' * (guard.physics_samples > 1)} each, those leaving the target's centre within "
                f"{100 * guard.edge_margin:g} cm of the edge put last, then those moving an obstacle more than "
                f"{1000 * guard.threshold:g} mm from its start")
        decider = EdgeGuard(policies[LOWLEVEL], guard, config.goal_threshold, config.defaults)
        return Built(decider, (note,), f"{guard!r} {digests[LOWLEVEL]}")

    def run_episode(self, scene, decider, config, replica, frame_hook=None):
        from mjx_strike.decision import astar
        from mjx_strike.decision.planner import plan_path
        from mjx_strike.decision.shield import EdgeGuard, GuardedStriker
        from mjx_strike.evaluation.episodes import Episode, strike_towards_waypoints
        from mjx_strike.evaluation.records import Planning, ShieldActivity

        episode = Episode(scene, LOWLEVEL, config, frame_hook)
        try:
            plan = plan_path(scene, config.planner)
        except astar.NoPathError as error:
            return episode.record(self.name, f"no path: {error}", replica, planning=Planning(0.0, None))
        striker = GuardedStriker(decider, episode) if isinstance(decider, EdgeGuard) else decider
        reason = strike_towards_waypoints(episode, striker, plan.waypoints)
        guarded = {}
        if isinstance(striker, GuardedStriker):
            guarded["shield"] = ShieldActivity(vetoes=striker.vetoes, none_clear=striker.none_clear)
        return episode.record(self.name, reason, replica, planned_path=plan.path,
                              planning=Planning(plan.planning_time_s, float(plan.cost)), **guarded)

    def report_lines(self, summary) -> list[str]:
        if summary.shield_vetoes is None:
            return []
        return [f"{self.label}: the edge guard replaced {summary.shield_vetoes.value:.2f} of the striker's favourite "
                "strikes per episode"]

    def simulated_per_decision(self, config):
        guard = config.edge_guard
        return guard.candidates * guard.physics_samples if guard.enabled else 0


class GlobalRL(Framework):
    """The scene-aware global agent strikes towards the goal on its own."""


    def build(self, config, policies, digests, scripted):
        if scripted:
            return Built(None, (f"{self.label} skipped: it has no scripted stand-in (--policy scripted)",), "")
        return Built(policies[GLOBAL], (), digests[GLOBAL])

    def run_episode(self, scene, decider, config, replica, frame_hook=None):
        from mjx_strike.evaluation.episodes import Episode, strike_for_goal

        episode = Episode(scene, GLOBAL, config, frame_hook)
        return episode.record(self.name, strike_for_goal(episode, decider), replica)


class GlobalShielded(GlobalRL):
    """The global agent behind a shield that simulates its favourite strikes in batched MJX before
    each strike and vetoes those predicted to disturb an obstacle or near the edge
    (``decision.shield``)."""


    def build(self, config, policies, digests, scripted):
        if scripted:
            return Built(None, (f"{self.label} skipped: it has no scripted stand-in (--policy scripted)",), "")
        from mjx_strike.decision.shield import Shield

        shield = config.shield
        note = (
            f"{self.label}: the agent's {shield.candidates} best strikes simulated under {shield.physics_samples} "
            f"physics draw{'s' * (shield.physics_samples > 1)} each, vetoed where one leaves an obstacle more than "
            f"{100 * shield.threshold:g} cm from its start or the target's centre within "
            f"{100 * shield.edge_margin:g} cm of the table's edge"
        )
        decider = Shield(policies[GLOBAL], shield, config.goal_threshold, config.defaults)
        return Built(decider, (note,), f"{shield!r} {digests[GLOBAL]}")

    def run_episode(self, scene, decider, config, replica, frame_hook=None):
        from mjx_strike.evaluation.episodes import Episode, play_simulated_decisions
        from mjx_strike.evaluation.records import ShieldActivity

        episode = Episode(scene, GLOBAL, config, frame_hook)
        vetoes = none_clear = 0

        def decide(number, target, obstacles):
            nonlocal vetoes, none_clear
            decision = decider.decide(scene, episode.env.observe(), target, obstacles, episode.start_obstacles, number)
            vetoes += decision.vetoed
            none_clear += decision.clear == 0
            return decision

        reason, decisions = play_simulated_decisions(episode, decide)
        return episode.record(self.name, reason, replica, decisions=decisions,
                              shield=ShieldActivity(vetoes=vetoes, none_clear=none_clear))

    def simulated_per_decision(self, config):
        return config.shield.candidates * config.shield.physics_samples

    def report_lines(self, summary):
        return [
            "",
            f"{self.label}: {_decision_time(summary)}; {summary.shield_vetoes.value:.1f} of the agent's favourite "
            f"strikes vetoed per episode, {summary.shield_none_clear.value:.1f} decisions with no candidate clear; "
            f"the played strike's prediction {_predictions(summary)}",
        ]


class MjxLookahead(Framework):
    """Before every strike, every candidate sequence of strikes is simulated in batched MJX and the
    best one's first strike is made (``decision.lookahead``); it learns nothing."""


    def agents(self, config):
        return (LOWLEVEL,) if config.lookahead.proposer == "striker" else ()

    def build(self, config, policies, digests, scripted):
        from mjx_strike.decision.lookahead import Lookahead, decision_budget_note

        settings = config.lookahead
        striker = None
        identity = repr(settings)
        if settings.proposer == "striker":
            if scripted:
                raise ValueError("--lookahead-proposer striker needs the learned striker; --policy scripted has none")
            striker = policies[LOWLEVEL]
            identity = f"{identity} striker {digests[LOWLEVEL]}"
        decider = Lookahead(settings, config.planner, config.goal_threshold, config.striker_aim, config.defaults,
                            striker)
        return Built(decider, (f"{self.label}: {decision_budget_note(settings)}",), identity)

    def run_episode(self, scene, decider, config, replica, frame_hook=None):
        import dataclasses as dc

        from mjx_strike.evaluation.episodes import Episode, play_simulated_decisions
        from mjx_strike.evaluation.records import LookaheadActivity

        episode = Episode(scene, GLOBAL, config, frame_hook)
        guide = decider.guide(scene)
        stalled, detoured_at = 0, None

        def decide(number, target, obstacles):
            nonlocal guide, stalled, detoured_at
            decision = decider.decide(scene, guide, target, obstacles, number)
            stalled += decision.stalled
            if decision.stalled and decider.config.detour_when_stalled and detoured_at is None:
                detoured_at = number
                guide = decider.detour(scene, target, obstacles)
                spent = decision.seconds
                decision = decider.decide(scene, guide, target, obstacles, number)
                decision = dc.replace(decision, seconds=spent + decision.seconds)
            return decision

        reason, decisions = play_simulated_decisions(episode, decide)
        activity = LookaheadActivity(stalled=stalled, detoured=detoured_at is not None, detoured_at_strike=detoured_at)
        return episode.record(self.name, reason, replica, planned_path=guide, decisions=decisions, lookahead=activity)

    def simulated_per_decision(self, config):
        return config.lookahead.sequences * config.lookahead.physics_samples

    def report_lines(self, summary):
        lines = ["", f"{self.label}: {_decision_time(summary)}; the best sequence's predicted first strike "
                 f"{_predictions(summary)}"]
        lines.append(
            f"{summary.lookahead_stalled.value:.1f} decisions per episode stalled: no candidate sequence scored above "
            "zero (--lookahead-stalled-weight sets what they charge for disturbance)"
        )
        if summary.lookahead_detoured.value:
            lines.append(f"{100 * summary.lookahead_detoured.value:.0f}% of episodes switched to the detour "
                         "(--lookahead-detour)")
        return lines


# Every framework, in the order the report and the figures show them.
FRAMEWORKS: tuple[Framework, ...] = (
    AstarLowlevel("astar_lowlevel", "A* + low-level RL", paper=PaperFigures(success_rate=1.0, avg_apd=6.06e-3,
                                                                          avg_aad=0.49),
                  default=True, may_use=(LOWLEVEL,), config_field="edge_guard",
                  description="its striker, with --edge-guard, checked in MJX near the table's edge"),
    GlobalRL("global_rl", "Global RL", paper=PaperFigures(success_rate=0.625, avg_apd=53.07e-3, avg_aad=0.53),
             default=True, may_use=(GLOBAL,)),
    GlobalShielded("global_shielded", "Global RL + shield", may_use=(GLOBAL,), config_field="shield",
                   description="the global agent with a shield that simulates its favourite strikes in MJX and vetoes "
                   "those predicted to disturb an obstacle"),
    MjxLookahead("mjx_lookahead", "MJX lookahead", may_use=(LOWLEVEL,), config_field="lookahead",
                 description="the planner that simulates its candidate strikes in MJX"),
)
BY_NAME = {framework.name: framework for framework in FRAMEWORKS}
NAMES = tuple(BY_NAME)
DEFAULT_NAMES = tuple(framework.name for framework in FRAMEWORKS if framework.default)


def get(name: str) -> Framework:
    """The framework called ``name``; ValueError naming the known ones for another."""
    if name not in BY_NAME:
        raise ValueError(f"unknown framework {name!r}; expected one of {', '.join(NAMES)}")
    return BY_NAME[name]


def in_order(names) -> list[Framework]:
    """The frameworks of ``names`` in the registry's order."""
    chosen = set(names)
    for name in chosen:
        get(name)
    return [framework for framework in FRAMEWORKS if framework.name in chosen]


def of_agent(agent: str) -> Framework:
    """The framework whose decisions are ``agent``'s policy alone (what a snapshot of that agent is
    validated with): the paper's framework that uses it."""
    return next(framework for framework in FRAMEWORKS if framework.default and agent in framework.may_use)


@dataclasses.dataclass(frozen=True)
class Prepared:
    """Frameworks ready to run: ``deciders`` ({name: decision maker}, in the registry's order),
    the notes to print, the input files (policies, with their SHA-256) and each framework's
    identity for resuming."""

    deciders: dict
    notes: tuple[str, ...]
    inputs: tuple
    identities: dict[str, str]


class MissingPolicy(ValueError):
    """A policy file that cannot be loaded; ``agent`` names whose (for the command line's flag)."""

    def __init__(self, agent: str, message: str):
        super().__init__(message)
        self.agent = agent


def prepare(names, config: EvaluationConfig, checkpoints: dict[str, Path], scripted: bool = False) -> Prepared:
    """The frameworks of ``names`` built under ``config`` with the policy files ``checkpoints``
    ({agent: path}; each loaded once, whatever uses it), or with ``scripted`` none. MissingPolicy
    for a file that is missing or does not fit, ValueError for a setting the frameworks refuse or
    when nothing is left to run."""
    from mjx_strike.agent.checkpoint import CheckpointError
    from mjx_strike.decision.policies import load_policy
    from mjx_strike.provenance import policy_input

    config.validate()
    frameworks = in_order(names)
    # A scripted run loads no policy: the A* framework's striker is scripted, the others skip.
    agents = [] if scripted else sorted({agent for framework in frameworks for agent in framework.agents(config)})
    policies, digests, inputs = {}, {}, []
    for agent in agents:
        path = Path(checkpoints[agent])
        try:
            policies[agent] = load_policy(path, agent)
            record = policy_input(f"{agent} policy", path)
        except CheckpointError as error:
            raise MissingPolicy(agent, str(error)) from error
        digests[agent] = record.sha256
        inputs.append(record)
    deciders, notes, identities = {}, [], {}
    for framework in frameworks:
        built = framework.build(config, policies, digests, scripted)
        notes.extend(built.notes)
        if built.decider is not None:
            deciders[framework.name] = built.decider
            identities[framework.name] = built.identity
    if not deciders:
        raise ValueError("nothing to run: " + "; ".join(notes))
    return Prepared(deciders, tuple(notes), tuple(inputs), identities)
