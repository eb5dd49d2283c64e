"""What an evaluation writes, as typed records: an episode's record, a scene's and a framework's
summary, the results file that holds them, and the table of a snapshot selection.

Every record is a frozen dataclass with one JSON form (:func:`to_json`, :func:`from_json`); a
results file carries its ``kind`` and ``schema_version`` and every reader uses fields, so that a
renamed field fails where the file is read, not somewhere downstream. Intervals are
:class:`Estimate` values (a mean or a rate with its 95 % interval). Files of schema version 1
(untyped dictionaries, written before 0.2.0) load through :func:`upgrade_v1`, also a command:

    python -m mjx_strike.evaluation.records upgrade OLD.json NEW.json
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from mjx_strike import flags, serialization
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.files import write_json
from mjx_strike.provenance import Machine, Provenance
from mjx_strike.scene import io as scene_io
from mjx_strike.scene.schema import Scene
from mjx_strike.serialization import to_json

SCHEMA_VERSION = 3
RESULTS_KIND = "mjx_strike.evaluation.results"
SELECTION_KIND = "mjx_strike.evaluation.selection"


class RecordError(ValueError):
    """A results file that cannot be read; the message names it and why."""


# ------------------------------------------------------------------------------- episodes
@dataclasses.dataclass(frozen=True)
class Physics:
    """The physical parameters an episode ran with."""

    friction: float
    target_mass: float
    obstacle_masses: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class StrikeEntry:
    """One strike of an episode: the action, whether it was executed ("executed", "unreachable",
    "blocked"), the goal it aimed at (a waypoint for A*), where it left the target, its reward."""

    action: int
    status: str
    goal: tuple[float, float, float]
    target: tuple[float, float, float]
    reward: float


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """What the figures draw of an episode: the target's executed path, the planned path (A*'s,
    or the lookahead's guide; empty where none) and every strike."""

    executed_path: tuple[tuple[float, float], ...]
    planned_path: tuple[tuple[float, float], ...]
    strikes: tuple[StrikeEntry, ...]


@dataclasses.dataclass(frozen=True)
class Planning:
    """The A* planning of an episode: its wall-clock time and the path's cost (None: no path)."""

    time_s: float
    cost: float | None


@dataclasses.dataclass(frozen=True)
class Decisions:
    """The decisions of a planner that simulates its strikes before making one: how long one took
    (the median over the episode's: the first includes compiling), and how often the played
    strike's predicted target position came within 1 cm of where the arm put it."""

    time_s: float
    predictions: int
    predictions_within_1cm: int


@dataclasses.dataclass(frozen=True)
class ShieldActivity:
    """How often the shield replaced the agent's favourite strike, and found no candidate clear."""

    vetoes: int
    none_clear: int


@dataclasses.dataclass(frozen=True)
class LookaheadActivity:
    """How many of the lookahead's decisions stalled, and whether (and at which strike) the episode
    switched to the detour."""

    stalled: int
    detoured: bool
    detoured_at_strike: int | None


@dataclasses.dataclass(frozen=True)
class EpisodeRecord:
    """One episode of one framework on one replica of one scene. Lengths in metres, angles in
    radians; ``apd`` and ``aad`` are the scene's positional and angular disturbance (the paper's
    APD and AAD before averaging); ``max_obstacle_displacement`` the largest any obstacle moved.
    The framework-specific parts are None where the framework has none; ``trajectory`` is kept
    for replica 0 (the scene as written), which the figures draw."""

    name: str
    framework: str
    replica: int
    success: bool
    out_of_bounds: bool
    reason: str
    apd: float
    aad: float
    final_position_error: float
    final_yaw_error: float
    strikes: int
    unreachable_strikes: int
    blocked_strikes: int
    fallback_strikes: int
    max_obstacle_displacement: float
    path_length: float
    wall_clock_s: float
    target_start: tuple[float, float, float]
    target_final: tuple[float, float, float]
    goal: tuple[float, float, float]
    obstacles_initial: tuple[tuple[float, float, float], ...]
    obstacles_final: tuple[tuple[float, float, float], ...]
    physics: Physics
    planning: Planning | None = None
    decisions: Decisions | None = None
    shield: ShieldActivity | None = None
    lookahead: LookaheadActivity | None = None
    trajectory: Trajectory | None = None

    def disturbed(self, threshold: float) -> bool:
        """Whether some obstacle moved further than ``threshold``."""
        return self.max_obstacle_displacement > threshold

    def collision_free(self, threshold: float) -> bool:
        """Goal reached with no obstacle moved further than ``threshold``."""
        return self.success and not self.disturbed(threshold)

    @property
    def key(self) -> tuple[str, str, int]:
        """What identifies an episode of an evaluation: framework, scene name, replica."""
        return self.framework, self.name, self.replica


# ------------------------------------------------------------------------------ summaries
@dataclasses.dataclass(frozen=True)
class Estimate:
    """A mean or a rate with its 95 % interval [low, high]; the interval is None where one scene
    cannot give one."""

    value: float
    low: float | None
    high: float | None


@dataclasses.dataclass(frozen=True)
class SceneSummary:
    """One scene's figures over its replicas: rates and means of the episodes, the smallest and
    largest APD, and the episodes themselves."""

    name: str
    num_replicas: int
    success_rate: float
    collision_free_success_rate: float
    disturbed_fraction: float
    apd: float
    apd_min: float
    apd_max: float
    aad: float
    final_position_error: float
    final_yaw_error: float
    strikes: float
    max_obstacle_displacement: float
    episodes: tuple[EpisodeRecord, ...]


@dataclasses.dataclass(frozen=True)
class FrameworkSummary:
    """One framework's figures over scenes x replicas (``metrics.summarize``): the rates with
    Wilson intervals over the effective trials, the means over scenes of the per-scene means with
    Student's t intervals. Failed episodes count in every mean. The means of the framework-specific
    parts of the episodes (``planning``, ``decisions``, ``shield``, ``lookahead``; per episode, and
    for ``lookahead_detoured`` the fraction of episodes) are None where its episodes have none."""

    framework: str
    num_scenes: int
    num_replicas: int
    num_episodes: int
    success_rate: Estimate
    collision_free_success_rate: Estimate
    disturbed_fraction: Estimate
    avg_apd: Estimate
    avg_aad: Estimate
    final_position_error: Estimate
    final_yaw_error: Estimate
    strikes: Estimate
    path_length: Estimate
    wall_clock_s: Estimate
    unreachable_strikes: Estimate
    blocked_strikes: Estimate
    fallback_strikes: Estimate
    per_scene: tuple[SceneSummary, ...]
    planning_time_s: Estimate | None = None
    decision_time_s: Estimate | None = None
    predictions: Estimate | None = None
    predictions_within_1cm: Estimate | None = None
    shield_vetoes: Estimate | None = None
    shield_none_clear: Estimate | None = None
    lookahead_stalled: Estimate | None = None
    lookahead_detoured: Estimate | None = None

    @property
    def prediction_accuracy(self) -> float:
        """The fraction of played strikes whose predicted target position came true within 1 cm."""
        return self.predictions_within_1cm.value / max(self.predictions.value, 1e-12)

    def episodes(self) -> list[EpisodeRecord]:
        return [episode for scene in self.per_scene for episode in scene.episodes]


@dataclasses.dataclass(frozen=True)
class Shard:
    """Which part of a scene set a run evaluated (``evaluate.py --shard INDEX/COUNT``): the scenes
    at positions INDEX, INDEX + COUNT, ... of the ``set_size`` scenes, so that COUNT runs on as
    many machines cover the set and ``mjx_strike.evaluation.merge`` joins them."""

    index: int
    count: int
    set_size: int

    def positions(self) -> range:
        return range(self.index, self.set_size, self.count)


@dataclasses.dataclass(frozen=True)
class EvaluationResults:
    """A results file of ``evaluate.py``: every framework's summary (in the registry's order),
    the scenes, the settings, and where it came from. ``partial``: interrupted, summarising the
    scenes whose every replica finished; ``shard``: the part of a scene set it holds (None: the
    whole set)."""

    frameworks: tuple[FrameworkSummary, ...]
    partial: bool
    scenes: tuple[Scene, ...]
    settings: EvaluationConfig
    num_replicas: int
    processes: int
    wall_clock_s: float
    notes: tuple[str, ...] = ()
    provenance: Provenance | None = None
    shard: Shard | None = None
    kind: str = RESULTS_KIND
    schema_version: int = SCHEMA_VERSION

    def summary(self, framework: str) -> FrameworkSummary | None:
        return next((summary for summary in self.frameworks if summary.framework == framework), None)

    def episodes(self) -> list[EpisodeRecord]:
        return [episode for summary in self.frameworks for episode in summary.episodes()]


@dataclasses.dataclass(frozen=True)
class SnapshotValidation:
    """One training snapshot run on the validation scenes (``select_snapshot.py``)."""

    file: str
    training_strikes: int
    sha256: str
    training_score: float
    success_rate: Estimate
    collision_free_success_rate: Estimate
    avg_apd: Estimate
    strikes: Estimate


@dataclasses.dataclass(frozen=True)
class SelectionTable:
    """The table of a snapshot selection: every candidate validated, which was chosen and by
    what, on which scenes (``scene_source`` and their names) and settings."""

    run: str
    framework: str
    metric: str
    training_margin: float
    scene_source: str
    scene_names: tuple[str, ...]
    num_replicas: int
    settings: EvaluationConfig
    snapshots: tuple[SnapshotValidation, ...]
    chosen: str | None
    partial: bool
    provenance: Provenance | None = None
    kind: str = SELECTION_KIND
    schema_version: int = SCHEMA_VERSION


# ---------------------------------------------------------------------------------- JSON
def from_json(cls, data):
    """The record of type ``cls`` from its JSON form; RecordError naming the field that does not
    fit (missing, unknown, or of another type)."""
    try:
        return serialization.from_json(cls, data)
    except serialization.DecodeError as error:
        raise RecordError(str(error)) from None


def save(path, record) -> None:
    """Write a results file or selection table (compact JSON, atomically)."""
    write_json(path, to_json(record), compact=True)


def read_json(path) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise RecordError(f"{path}: cannot be read: {error.strerror or error}") from None
    except ValueError as error:
        raise RecordError(f"{path}: not JSON ({error})") from None
    if not isinstance(data, dict):
        raise RecordError(f"{path}: not a results file of mjx_strike")
    return data


def load_results(path) -> EvaluationResults:
    """An ``evaluate.py`` results file; one of schema version 1 is upgraded (:func:`upgrade_v1`)."""
    data = read_json(path)
    if "kind" not in data and "frameworks" in data and isinstance(data["frameworks"], dict):
        return upgrade_v1(data)
    return _checked(path, data, RESULTS_KIND, EvaluationResults)


def load_selection(path) -> SelectionTable:
    return _checked(path, read_json(path), SELECTION_KIND, SelectionTable)


def _checked(path, data: dict, kind: str, cls):
    if data.get("kind") != kind:
        raise RecordError(f"{path}: not a {kind} file (kind {data.get('kind')!r})")
    if data.get("schema_version") == 2:
        data = upgrade_v2(data)
    if data.get("schema_version") != SCHEMA_VERSION:
        raise RecordError(f"{path}: schema version {data.get('schema_version')!r}, this code reads {SCHEMA_VERSION}")
    try:
        return from_json(cls, data)
    except RecordError as error:
        raise RecordError(f"{path}: {error}") from None


# ------------------------------------------------------------------------ schema version 2
# Schema 2 files were all scored with the cylinders as 16-sided prisms.
V2_CYLINDERS = "prism"
V2_NOTE = "upgraded from schema version 2, whose twin modelled every cylindrical obstacle as a 16-sided prism"


def upgrade_v2(data: dict) -> dict:
    """A results or selection file of schema version 2 in this schema's JSON form: its settings
    name the prisms its cylinders were (a field schema 2 did not have), and a results file notes
    the upgrade. Everything else is kept as it was."""
    settings = {"cylinders": V2_CYLINDERS, **data.get("settings", {})}
    upgraded = {**data, "settings": settings, "schema_version": SCHEMA_VERSION}
    if data.get("kind") == RESULTS_KIND:
        upgraded["notes"] = [*data.get("notes", ()), V2_NOTE]
    return upgraded


# ------------------------------------------------------------------------ schema version 1
# Schema 1's flat planner settings, by the PlannerConfig field each became.
_V1_PLANNER = {"planner_step": "step", "planner_margin": "margin", "planner_collision_weight": "collision_weight",
               "planner_clearance": "clearance"}
_V1_TRAJECTORY = ("executed_path", "planned_path", "strike_log")


def _v1_episode(raw: dict) -> EpisodeRecord:
    """A schema-1 episode record (an untyped dict) as an EpisodeRecord."""
    raw = dict(raw)
    groups: dict[str, Any] = {}
    if "planning_time_s" in raw:
        groups["planning"] = Planning(float(raw.pop("planning_time_s")), raw.pop("plan_cost", None))
    if "decision_time_s" in raw:
        groups["decisions"] = Decisions(float(raw.pop("decision_time_s")), int(raw.pop("predictions")),
                                        int(raw.pop("predictions_within_1cm")))
    if "shield_vetoes" in raw:
        groups["shield"] = ShieldActivity(int(raw.pop("shield_vetoes")), int(raw.pop("shield_none_clear")))
    if "stalled_strikes" in raw:
        groups["lookahead"] = LookaheadActivity(int(raw.pop("stalled_strikes")), bool(raw.pop("detoured")),
                                                raw.pop("detoured_at_strike", None))
    if "executed_path" in raw:
        groups["trajectory"] = {
            "executed_path": raw["executed_path"],
            "planned_path": raw.get("planned_path") or [],
            "strikes": raw["strike_log"],
        }
    for name in _V1_TRAJECTORY:
        raw.pop(name, None)
    fields = {**raw, **{name: to_json(group) for name, group in groups.items()}}
    return from_json(EpisodeRecord, fields)


def _v1_settings(raw: dict) -> EvaluationConfig:
    planner = {field: raw[key] for key, field in _V1_PLANNER.items() if key in raw}
    settings = {key: value for key, value in raw.items() if key not in _V1_PLANNER}
    defaults = {**to_json(EvaluationConfig()), "cylinders": V2_CYLINDERS}  # schema 1 had prisms too
    return from_json(EvaluationConfig, {**defaults, **settings, "planner": {**defaults["planner"], **planner}})


def upgrade_v1(data: dict) -> EvaluationResults:
    """A results file of schema version 1 as :class:`EvaluationResults`: its episodes typed, every
    summary computed again from them (never carried over), its command and machine kept. Schema 1
    did not record the lookahead's and the shield's settings nor any input file's SHA-256: the
    settings read as the defaults, and a note says so."""
    from mjx_strike.evaluation import metrics

    try:
        settings = _v1_settings(data["settings"])
        summaries = []
        for name, summary in data["frameworks"].items():
            episodes = [_v1_episode(record) for scene in summary["per_scene"] for record in scene["replicas"]]
            summaries.append(metrics.summarize(episodes, name, settings.disturbance_threshold))
        machine = data.get("machine") or {}
        provenance = None
        if "command" in data:
            provenance = Provenance(
                command=data["command"], commit=None, dirty=None,
                machine=Machine(cpu=machine.get("cpu", ""), cpu_count=machine.get("cpu_count", 0),
                                platform=machine.get("platform", ""), python=machine.get("python", ""),
                                jax_backend=machine.get("jax_backend", ""), devices=(),
                                versions=machine.get("versions", {})),
            )
        return EvaluationResults(
            frameworks=tuple(summaries),
            partial=bool(data.get("partial", False)),
            scenes=tuple(scene_io.scenes_from_json({"scenes": data["scenes"]})),
            settings=settings,
            num_replicas=int(data["num_replicas"]),
            processes=int(data.get("processes", 1)),
            wall_clock_s=float(data.get("wall_clock_s", 0.0)),
            notes=(*data.get("notes", ()), "upgraded from schema version 1, which recorded neither the lookahead's "
                   "and the shield's settings (shown as the defaults) nor the SHA-256 of its checkpoints"),
            provenance=provenance,
        )
    except (KeyError, TypeError, AttributeError) as error:
        raise RecordError(f"not a results file of schema version 1: {error!r}") from None


def main(argv=None) -> int:
    parser = flags.Parser(prog="python -m mjx_strike.evaluation.records",
                                     description="Upgrade an evaluate.py results file of schema version 1.")
    commands = parser.add_subparsers(dest="command", required=True)
    upgrade = commands.add_parser("upgrade", help="write OLD (schema 1) as NEW (this schema)")
    upgrade.add_argument("old", type=Path)
    upgrade.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    try:
        data = read_json(args.old)
        if "kind" in data:
            raise RecordError(f"{args.old}: already of schema version {data.get('schema_version')}")
        results = upgrade_v1(data)
        save(args.new, results)
    except (RecordError, OSError) as error:
        print(f"records: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {args.new}: {len(results.episodes())} episodes of {len(results.frameworks)} frameworks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
