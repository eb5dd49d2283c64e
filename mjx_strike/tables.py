"""The results tables of the README and of ``docs/``, generated from the files of ``results/``.

Each table stands in its page between ``<!-- table: NAME -->`` and ``<!-- end table -->``;

    python -m mjx_strike.tables            # write every table anew from its files
    python -m mjx_strike.tables --check    # exit 1 naming the first table that differs

A table's rows are read from its results files and nowhere else, each row linking the file it
comes from; ``tests/test_tables.py`` runs the check, so a committed table that its files no longer
give fails the suite. The command-line reference (``docs/cli.md``) is generated the same way, from
the parsers themselves. It works in a checkout of the project (it reads and writes its pages).
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path

from mjx_strike import flags
from mjx_strike.evaluation import frameworks as registry
from mjx_strike.evaluation import records
from mjx_strike.evaluation.records import Estimate, EvaluationResults, FrameworkSummary

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
PAGES = ("README.md", "docs/*.md")
MARKER = re.compile(r"(<!-- table: ([a-z0-9-]+) -->\n)(.*?)(<!-- end table -->)", re.DOTALL)
# The width argparse formats the reference's help to, whatever the terminal.
HELP_COLUMNS = "100"


class TableError(ValueError):
    """A page or a results file a table cannot be made from; the message names it."""


# --------------------------------------------------------------------------------- format
def rate(estimate: Estimate) -> str:
    interval = "" if estimate.low is None else f" [{100 * estimate.low:.0f}, {100 * estimate.high:.0f}]"
    return f"{100 * estimate.value:.1f} %{interval}"


def scaled(estimate: Estimate, scale: float = 1e3, digits: int = 2, interval_digits: int | None = None) -> str:
    """``estimate`` times ``scale`` with its interval, the bounds one digit shorter unless told."""
    if estimate.low is None:
        return f"{scale * estimate.value:.{digits}f}"
    low, high = scale * estimate.low, scale * estimate.high
    bound = digits - 1 if interval_digits is None else interval_digits
    return f"{scale * estimate.value:.{digits}f} [{low:.{bound}f}, {high:.{bound}f}]"


def markdown(header: list[str], rows: list[list[str]], align: str) -> str:
    """A Markdown table; ``align`` holds one of "l" and "r" per column."""
    rule = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(rule) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


@dataclasses.dataclass(frozen=True)
class Source:
    """A results file of the registry, with the page it is linked from."""

    name: str

    @property
    def path(self) -> Path:
        return RESULTS / self.name

    def link(self, page: Path) -> str:
        return f"[{self.name}]({os.path.relpath(self.path, page.parent)})"

    def results(self) -> EvaluationResults:
        if not self.path.is_file():
            raise TableError(f"{_shown(self.path)}: no such results file")
        return records.load_results(self.path)


PAPER12 = Source("paper12.json")
PAPER12_PAPER_BUDGET = Source("paper12_paper_budget.json")
PAPER12_PAPERS_COST = Source("paper12_papers_cost.json")
RANDOM100 = Source("random100.json")
# The A* framework near the table's edge, without and with its edge guard.
EDGE_SOURCES = tuple(Source(name) for name in (
    "edge50.json", "edge50_guard.json", "edge50_lookahead_shield.json", "random7_astar.json",
    "random7_astar_guard.json", "random8_astar.json", "random8_astar_guard.json", "paper12_astar.json",
    "paper12_edge_guard.json"))


def _setting(results: EvaluationResults, framework: registry.Framework) -> str:
    """What a file's command changes from the defaults for ``framework``, in its own flags: the
    planner's and the striker's for the frameworks that plan for the striker, and the settings of
    the framework's own section (the shield's, the lookahead's)."""
    command = results.provenance.command if results.provenance else ""
    names = []
    if registry.LOWLEVEL in framework.may_use:
        names += ["collision-weight", "planner-[a-z-]+", "lowlevel-checkpoint"]
    if framework.config_field:
        names.append(f"{framework.config_field}-[a-z-]+")
    if not names:
        return ""
    keep = re.findall(rf"(--(?:{'|'.join(names)})(?: [^ -][^ ]*)?)", command)
    return " ".join(f"`{flag.replace('checkpoints/', '')}`" for flag in keep)


def _machine(results: EvaluationResults) -> str:
    machine = results.provenance.machine
    return f"{machine.cpu} ({machine.cpu_count} cores)"


# --------------------------------------------------------------------------------- tables
def table_i(page: Path, sources=(PAPER12,), with_settings: bool = False) -> str:
    """Table I: ours beside the paper's, one row per framework of each file."""
    header = ["framework", "success", "paper", "collision-free", "Average APD x 1e-3", "paper", "Average AAD (rad)",
              "paper", "scenes x replicas", "file"]
    rows = []
    for source in sources:
        results = source.results()
        for s in results.frameworks:
            framework = registry.get(s.framework)
            paper = framework.paper
            setting = _setting(results, framework) if with_settings else ""
            label = framework.label + (f" {setting}" if setting else "")
            rows.append([
                label, rate(s.success_rate), "-" if paper is None else f"{100 * paper.success_rate:.1f} %",
                rate(s.collision_free_success_rate), scaled(s.avg_apd),
                "-" if paper is None else f"{1e3 * paper.avg_apd:.2f}",
                scaled(s.avg_aad, 1, 2, 2), "-" if paper is None else f"{paper.avg_aad:.2f}",
                f"{s.num_scenes} x {s.num_replicas}", source.link(page),
            ])
    return markdown(header, rows, "lrrrrrrrrl")


def table_i_all(page: Path) -> str:
    return table_i(page, (PAPER12, PAPER12_PAPER_BUDGET, PAPER12_PAPERS_COST), with_settings=True)


def random100(page: Path) -> str:
    return table_i(page, (RANDOM100,))


def edge(page: Path) -> str:
    """Each framework of the edge files: success, collision-free success, APD and the episodes
    whose target left the table, the A* striker's edge guard named where it ran."""
    from mjx_strike.evaluation.scene_sets import SET_PREFIXES

    header = ["scenes", "framework", "success", "collision-free", "Average APD x 1e-3", "off the table", "file"]
    rows = []
    for source in EDGE_SOURCES:
        results = source.results()
        guarded = results.settings.edge_guard.enabled
        for s in results.frameworks:
            label = registry.get(s.framework).label
            if guarded and s.framework == "astar_lowlevel":
                label += " + edge guard"
            episodes = s.episodes()
            off = sum(episode.out_of_bounds for episode in episodes)
            kind = next((kind for kind, prefix in SET_PREFIXES.items() if results.scenes[0].name.startswith(prefix)),
                        "scenes")
            scenes = f"{s.num_scenes} {kind} x {s.num_replicas}"
            rows.append([scenes, label, rate(s.success_rate), rate(s.collision_free_success_rate),
                         scaled(s.avg_apd), f"{off} of {len(episodes)}", source.link(page)])
    return markdown(header, rows, "llrrrrl")


def further_metrics(page: Path, source: Source = PAPER12) -> str:
    """The further metrics of one file: errors, strikes, times, disturbed episodes."""
    results = source.results()
    threshold = 100 * results.settings.disturbance_threshold
    header = ["framework", "position error (cm)", "yaw error (rad)", "strikes", "target path (m)",
              "plan or decision time (s)", "episode (s)", f"moved > {threshold:g} cm", "not executed"]
    rows = []
    for s in results.frameworks:
        thinking = s.decision_time_s if s.decision_time_s is not None else s.planning_time_s
        rows.append([
            registry.get(s.framework).label, scaled(s.final_position_error, 100, 2), scaled(s.final_yaw_error, 1, 2),
            scaled(s.strikes, 1, 1), scaled(s.path_length, 1, 3), "-" if thinking is None else f"{thinking.value:.3f}",
            f"{s.wall_clock_s.value:.2f}", rate(s.disturbed_fraction),
            f"{s.unreachable_strikes.value + s.blocked_strikes.value:.2f}",
        ])
    return markdown(header, rows, "lrrrrrrrr")


def per_scene(page: Path, source: Source = PAPER12) -> str:
    """Every scene's success, collision-free success and mean APD for each framework of a file."""
    results = source.results()
    summaries: list[FrameworkSummary] = list(results.frameworks)
    header = ["scene"] + [registry.get(s.framework).label for s in summaries]
    rows = []
    for index, scene in enumerate(results.scenes):
        cells = [scene.name]
        for s in summaries:
            one = s.per_scene[index]
            count = one.num_replicas
            cells.append(f"{round(count * one.success_rate)}/{count}, {round(count * one.collision_free_success_rate)}"
                         f"/{count} free, APD {1e3 * one.apd:.1f}")
        rows.append(cells)
    return markdown(header, rows, "l" + "r" * len(summaries))


def inputs(page: Path) -> str:
    """Where every results file came from: its command, commit, machine and inputs."""
    header = ["file", "command", "commit", "machine", "inputs (SHA-256, first 12)"]
    rows = []
    for path in sorted(RESULTS.glob("*.json")):
        source = Source(path.name)
        data = records.read_json(path)
        if path.name.startswith("bench_"):
            data = {"provenance": data.get("provenance")}
        provenance = data.get("provenance") or {}
        commit = (provenance.get("commit") or "-")[:10] + (" (dirty)" if provenance.get("dirty") else "")
        machine = provenance.get("machine") or {}
        devices = ", ".join(sorted(set(machine.get("devices") or [])))
        files = "; ".join(f"{item['path']} {item['sha256'][:12]}" for item in provenance.get("inputs") or [])
        rows.append([source.link(page), f"`{provenance.get('command', '')}`", commit,
                     f"{machine.get('cpu', '')}, {devices}", files or "-"])
    return markdown(header, rows, "lllll")


QUICKSTART_SHIPPED = Source("quickstart_shipped.json")
QUICKSTART_MINE = Source("quickstart_mine.json")
QUICKSTART_TRAINING = RESULTS / "quickstart_lowlevel"


def _figures(summary: FrameworkSummary) -> str:
    return (f"{registry.get(summary.framework).label}: {rate(summary.success_rate)} success, "
            f"{rate(summary.collision_free_success_rate)} collision-free, APD {scaled(summary.avg_apd)} x 1e-3")


def quickstart(page: Path) -> str:
    """The README's quick start as it ran: each command's wall-clock and what it gave."""
    import json

    from mjx_strike.agent.training_log import read_records

    header = ["step", "command", "wall-clock", "result", "file"]
    rows = []
    for step, source in ((1, QUICKSTART_SHIPPED), (3, QUICKSTART_MINE)):
        results = source.results()
        rows.append([str(step), f"`{results.provenance.command}`", f"{results.wall_clock_s:.0f} s of episodes",
                     "; ".join(_figures(s) for s in results.frameworks), source.link(page)])
    config = json.loads((QUICKSTART_TRAINING / "config.json").read_text())
    chunks = read_records(QUICKSTART_TRAINING / "metrics.jsonl")
    best = max(chunks, key=lambda r: r["eval_success"])
    link = f"[quickstart_lowlevel/]({os.path.relpath(QUICKSTART_TRAINING, page.parent)})"
    rows.insert(1, ["2", f"`{config['provenance']['command']}`", f"{chunks[-1]['wall_s']:.0f} s in all",
                    f"{chunks[-1]['strikes']:,} strikes; best evaluation {100 * best['eval_success']:.1f} % of its "
                    f"held-aside goals (the policy after {best['eval_policy_strikes']:,} strikes)", link])
    return markdown(header, rows, "llrll")


CASE_LABELS = {"lowlevel": "low-level", "global-nomap": "global, no height map", "global": "global, height map",
               "arm-lowlevel": "low-level, whole arm", "arm-global": "global, whole arm"}


def _millions(value: float | None) -> str:
    return "-" if value is None else f"{value / 1e6:.2f} M"


def _benchmarks():
    """(path, content) of the benchmark files of ``results/`` (``bench_*.json``), by name."""
    import json

    return [(path, json.loads(path.read_text())) for path in sorted(RESULTS.glob("bench_*.json"))]


def _gpu_benchmarks():
    """The benchmark files measured on a GPU: the throughput tables' figures."""
    return [(path, data) for path, data in _benchmarks() if data["platform"] == "gpu"]


def vector_api(page: Path) -> str:
    """Every benchmark row timed with ``--vector-api``: the batch stepped one strike a call through
    the Gymnasium vector API against the same batch's jitted rollout, in the same run."""
    header = ["task", "envs", "engine", "device", "rollout strikes/s", "vector API strikes/s", "ratio", "file"]
    rows = []
    for path, data in _benchmarks():
        for r in sorted(data["results"], key=lambda r: (list(CASE_LABELS).index(r["case"]), r["num_envs"])):
            if r.get("vector_api_strikes_per_s") is None:
                continue
            engine = "MJX-JAX" if r["impl"] == "jax" else f"MuJoCo Warp ({r['warp_graph_mode']})"
            rows.append([CASE_LABELS[r["case"]], f"{r['num_envs']}", engine, r["device"], f"{r['strikes_per_s']:,.0f}",
                         f"{r['vector_api_strikes_per_s']:,.0f}", f"{r['vector_api_ratio_to_rollout']:.2f}",
                         Source(path.name).link(page)])
    return markdown(header, rows, "lrllrrrl")


def throughput(page: Path) -> str:
    """Every row of the GPU benchmark files of ``results/`` (``bench_*.json``), MJX-JAX and MuJoCo
    Warp side by side, with the ratios to the raw step of the same model in the same run."""
    header = ["task", "envs", "engine", "GPU", "compile s", "strikes/s", "physics steps/s", "raw, same motion",
              "ratio", "raw, at rest", "ms per batched step", "vs MJX-JAX", "file"]
    rows = []
    for path, data in _gpu_benchmarks():
        source = Source(path.name)
        jax_rate = {(r["case"], r["num_envs"]): r["strikes_per_s"] for r in data["results"] if r["impl"] == "jax"}
        for r in sorted(data["results"], key=lambda r: (list(CASE_LABELS).index(r["case"]), r["num_envs"],
                                                        r["impl"] != "jax")):
            base = jax_rate.get((r["case"], r["num_envs"]))
            engine = "MJX-JAX" if r["impl"] == "jax" else f"MuJoCo Warp ({r['warp_graph_mode']})"
            rows.append([
                CASE_LABELS[r["case"]], f"{r['num_envs']}", engine, r["device"], f"{r['compile_s']:.1f}",
                f"{r['strikes_per_s']:,.0f}", _millions(r["physics_steps_per_s"]),
                _millions(r["raw_physics_steps_per_s"]), f"{r['ratio_to_raw']:.2f}",
                _millions(r["raw_at_rest_physics_steps_per_s"]), f"{r['ms_per_batched_physics_step']:.2f}",
                f"{r['strikes_per_s'] / base:.1f}x" if base and r["impl"] != "jax" else "-", source.link(page),
            ])
    return markdown(header, rows, "lrllrrrrrrrrl")


def throughput_summary(page: Path) -> str:
    """The README's throughput: strikes and physics steps a second at each batch, and the ratio to
    the raw step of the same model in the same run."""
    header = ["task", "envs", "engine", "GPU", "strikes/s", "physics steps/s", "ratio to the raw step", "file"]
    rows = []
    for path, data in _gpu_benchmarks():
        for r in sorted(data["results"], key=lambda r: (list(CASE_LABELS).index(r["case"]), r["impl"] != "jax",
                                                        r["num_envs"])):
            engine = "MJX-JAX" if r["impl"] == "jax" else f"MuJoCo Warp ({r['warp_graph_mode']})"
            rows.append([CASE_LABELS[r["case"]], f"{r['num_envs']}", engine, r["device"], f"{r['strikes_per_s']:,.0f}",
                         _millions(r["physics_steps_per_s"]), f"{r['ratio_to_raw']:.2f}", Source(path.name).link(page)])
    return markdown(header, rows, "lrllrrrl")


def training_runs(page: Path) -> str:
    """Training runs kept in ``results/`` (``train_NAME.config.json``, its ``train_NAME.metrics.jsonl``
    and, with ``--measure-rollout``, ``train_NAME.throughput.json``): the learner, the GPU, the
    median training strikes/s against the rollout-only rate of the same run, the first chunk's
    wall-clock (compile, and on a bare machine Warp's kernel build) and the best training
    evaluation."""
    import json
    import statistics

    from mjx_strike.agent.config import TrainConfig
    from mjx_strike.agent.training_log import read_records

    header = ["run", "learner", "learning rate, ε decay", "GPU", "envs", "strikes", "training strikes/s",
              "rollout-only strikes/s", "ratio", "first chunk ends at", "best evaluation (collision-free)", "file"]
    rows = []
    for path in sorted(RESULTS.glob("train_*.config.json")):
        name = path.name.removesuffix(".config.json")
        content = json.loads(path.read_text())
        config = TrainConfig.from_dict(content["config"])
        chunks = read_records(RESULTS / f"{name}.metrics.jsonl")
        throughput_path = RESULTS / f"{name}.throughput.json"
        rollout, ratio = "-", "-"
        training_rate = statistics.median(r["strikes_per_s"] for r in chunks)
        if throughput_path.is_file():
            throughput = json.loads(throughput_path.read_text())
            training_rate = throughput["training_strikes_per_s"]
            rollout, ratio = f"{throughput['rollout_only_strikes_per_s']:,.0f}", f"{throughput['ratio']:.2f}"
        best = max(chunks, key=lambda r: (r["eval_collision_free_success"], r["eval_success"]))
        learner = (f"{config.algorithm.upper()}, {config.updates_per_iteration} x {config.samples_per_update} "
                   f"per {config.strikes_per_iteration} strike(s)")
        evaluation = (f"{100 * best['eval_success']:.1f} % ({100 * best['eval_collision_free_success']:.1f} %)"
                      f" at {best['eval_policy_strikes']:,}")
        rows.append([
            f"{config.agent}: {name.removeprefix('train_')}", learner,
            f"{config.dqn.learning_rate:g}, {config.dqn.epsilon_decay_steps:,}",
            content["provenance"]["machine"]["devices"][0],
            f"{config.num_envs}", f"{chunks[-1]['strikes']:,}", f"{training_rate:,.0f}", rollout, ratio,
            f"{chunks[0]['wall_s']:.0f} s", evaluation, f"[{path.name}]({os.path.relpath(path, page.parent)})",
        ])
    return markdown(header, rows, "llllrrrrrrrl")


SHIPPED_POLICIES = ("lowlevel", "lowlevel_paper_budget", "lowlevel_paper_budget_earlier", "global")
TRAINING_LOGS = ROOT / "docs" / "training"


def recipe(config) -> str:
    """The ``train.py`` flags that give ``config`` from its agent's defaults."""
    from mjx_strike import flags
    from mjx_strike.agent.config import default_config

    base = default_config(config.agent)
    parts = [f"--agent {config.agent}"]
    for field in flags.flag_fields(type(config)):
        value = flags.value_at(config, field.path)
        if value != flags.value_at(base, field.path):
            parts.append(f"--{field.flag} {value:g}" if isinstance(value, float) else f"--{field.flag} {value}")
    return " ".join(parts)


def training(page: Path) -> str:
    """Each shipped policy: its recipe (from the training config the file stores), the strikes it
    had trained, its training evaluation and, where its run's log is kept, the wall-clock to it."""
    from mjx_strike.agent import checkpoint
    from mjx_strike.agent.config import TrainConfig
    from mjx_strike.agent.training_log import read_records

    header = ["policy", "recipe (`python train.py ...`)", "strikes trained", "training evaluation",
              "wall-clock to it", "run's log"]
    rows = []
    for name in SHIPPED_POLICIES:
        path = ROOT / "mjx_strike" / "checkpoints" / f"{name}.msgpack"
        content = checkpoint.read_policy(path)
        config = TrainConfig.from_dict(content["config"])
        metadata = content["metadata"]
        score = f"{100 * metadata['eval_success']:.1f} %"
        if "eval_collision_free_success" in metadata:
            score += f", collision-free {100 * metadata['eval_collision_free_success']:.1f} %"
        log = TRAINING_LOGS / f"{name}.metrics.jsonl"
        wall, link = "-", "-"
        if log.is_file():
            chunks = read_records(log)
            match = [r for r in chunks if r.get("eval_policy_strikes") == metadata["strikes"]]
            wall = f"{match[0]['eval_policy_wall_s']:.0f} s of {chunks[-1]['wall_s']:.0f} s" if match else "-"
            link = f"[{log.name}]({os.path.relpath(log, page.parent)})"
        rows.append([f"`{name}.msgpack`", f"`{recipe(config)}`", f"{metadata['strikes']:,}", score, wall, link])
    return markdown(header, rows, "llrrrl")


def _help(module: str) -> Callable[[Path], str]:
    """The ``--help`` of a command line, as its parser formats it."""

    def generate(page: Path) -> str:
        previous = os.environ.get("COLUMNS")
        os.environ["COLUMNS"] = HELP_COLUMNS
        try:
            if module == "bench":
                sys.path.insert(0, str(ROOT / "benchmarks"))
                import bench

                parser = bench.build_parser()
            elif module == "train":
                from mjx_strike import train

                parser = train.build_parser()
            elif module == "evaluate":
                from mjx_strike import evaluate

                parser = evaluate.build_parser()[0]
            else:
                from mjx_strike import select_snapshot

                parser = select_snapshot.build_parser()[0]
            text = parser.format_help()
        finally:
            if previous is None:
                os.environ.pop("COLUMNS", None)
            else:
                os.environ["COLUMNS"] = previous
        return "```text\n" + text.rstrip() + "\n```\n"

    return generate


@dataclasses.dataclass(frozen=True)
class Table:
    """A table of the pages: what makes it from a page's place, and the results files it reads."""

    make: Callable[[Path], str]
    sources: tuple[Source, ...] = ()
    pattern: str | None = None  # files of results/ it reads besides ``sources``

    def reads(self) -> set[str]:
        found = {source.name for source in self.sources}
        return found | ({path.name for path in RESULTS.glob(self.pattern)} if self.pattern else set())


TABLES: dict[str, Table] = {
    "table-i": Table(table_i, (PAPER12,)),
    "table-i-all": Table(table_i_all, (PAPER12, PAPER12_PAPER_BUDGET, PAPER12_PAPERS_COST)),
    "random100": Table(random100, (RANDOM100,)),
    "edge": Table(edge, EDGE_SOURCES),
    "further-metrics": Table(further_metrics, (PAPER12,)),
    "per-scene": Table(per_scene, (PAPER12,)),
    "random100-further-metrics": Table(lambda page: further_metrics(page, RANDOM100), (RANDOM100,)),
    "inputs": Table(inputs),
    "training": Table(training),
    "training-runs": Table(training_runs, pattern="train_*.json"),
    "throughput": Table(throughput, pattern="bench_*.json"),
    "throughput-summary": Table(throughput_summary, pattern="bench_*.json"),
    "vector-api": Table(vector_api, pattern="bench_*.json"),
    "quickstart": Table(quickstart, (QUICKSTART_SHIPPED, QUICKSTART_MINE)),
    "help-train": Table(_help("train")),
    "help-evaluate": Table(_help("evaluate")),
    "help-select-snapshot": Table(_help("select_snapshot")),
    "help-bench": Table(_help("bench")),
}


# ---------------------------------------------------------------------------------- pages
def pages() -> list[Path]:
    found = []
    for pattern in PAGES:
        found += sorted(ROOT.glob(pattern))
    return found


def _shown(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def regenerated(page: Path) -> str:
    """``page``'s text with every table made anew; TableError naming an unknown table."""
    text = page.read_text(encoding="utf-8")

    def replace(match: re.Match) -> str:
        name = match.group(2)
        if name not in TABLES:
            raise TableError(f"{_shown(page)}: unknown table {name!r} (known: {', '.join(TABLES)})")
        return match.group(1) + TABLES[name].make(page) + match.group(4)

    return MARKER.sub(replace, text)


def cited() -> set[str]:
    """The results files the pages' tables read."""
    names = set()
    for page in pages():
        for match in MARKER.finditer(page.read_text(encoding="utf-8")):
            table = TABLES.get(match.group(2))
            names |= table.reads() if table else set()
    return names


def main(argv=None) -> int:
    parser = flags.Parser(prog="python -m mjx_strike.tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 naming the first table that differs")
    args = parser.parse_args(argv)
    if not (ROOT / "README.md").is_file() or not RESULTS.is_dir():
        print("tables: error: run it in a checkout of the project (README.md and results/ beside the package)",
              file=sys.stderr)
        return 2
    try:
        changed = []
        for page in pages():
            text = regenerated(page)
            if text != page.read_text(encoding="utf-8"):
                changed.append(page)
                if not args.check:
                    from mjx_strike.files import atomic_path

                    with atomic_path(page) as temporary:
                        temporary.write_text(text, encoding="utf-8")
    except (TableError, records.RecordError) as error:
        print(f"tables: error: {error}", file=sys.stderr)
        return 2
    if args.check and changed:
        print(f"tables: {_shown(changed[0])} differs from what results/ gives: run python -m "
              "mjx_strike.tables", file=sys.stderr)
        return 1
    print(f"tables: {'checked' if args.check else 'wrote'} {len(pages())} pages, {len(changed)} changed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
