"""Choose a training run's policy on validation scenes in plain MuJoCo (train.py --keep-snapshots).

    python train.py --agent lowlevel --keep-snapshots --out runs/lowlevel
    python select_snapshot.py runs/lowlevel                     # 100 random scenes, seed 2, 2 replicas
    python select_snapshot.py runs/global --replicas 4 --metric collision_free_success
    python select_snapshot.py runs/global --validation 60       # layouts unlike training's
    python select_snapshot.py runs/lowlevel --scene-file my_validation.json --collision-weight 1 --planner-clearance 0

Every snapshot whose training evaluation is within --training-margin of the run's best runs its
framework (A* + low-level RL for the striker, global RL for the global agent) on the validation
scenes, --replicas each; the best by --metric (default: success for the striker, collision-free
success for the global agent), then the other rate, then the lower Average APD, is written to
--out (default RUN/policy_validated.msgpack) with its validation in the file's metadata, and the
table of every candidate to --json (default RUN/selection.json), which is rewritten after every
snapshot. Validate on scenes that no reported figure uses: the README reports the 12 shipped
scenes and `--random 100 --seed 1`, so the default here is `--random 100 --seed 2`. Bad input (a
run without snapshots, a damaged snapshot, an impossible setting, an output that cannot be
written) ends with a one-line message and exit code 2 before any episode runs. Every validated
snapshot is logged beside --json (selection.snapshots.jsonl, removed when the run completes):
Ctrl-C or SIGTERM keeps the snapshots validated so far and exits 130; the same command with
--resume then validates only the others (--restart starts over).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path

from mjx_strike import flags
from mjx_strike.evaluation import arguments
from mjx_strike.termination import command_main

EXIT_USAGE, EXIT_INTERRUPTED = 2, 130
REPORTED_RANDOM_SEED = 1  # the README's random scene set
SNAPSHOTS_KIND = "mjx_strike.evaluation.selection.snapshots"


def build_parser() -> tuple[argparse.ArgumentParser, list]:
    """The parser, and the fields of the flags it generates from ``EvaluationConfig``."""
    parser = flags.Parser(
        prog="select_snapshot.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add = parser.add_argument
    add("run", type=Path, help="a train.py --out directory trained with --keep-snapshots")
    arguments.add_scene_source(parser, shipped=False, random_default=100, seed_default=2,
                               seed_help="; the README reports seed 1")
    add("--metric", choices=("success", "collision_free_success"),
        help="what ranks the snapshots first (default: success for the striker, collision_free_success for global)")
    add("--training-margin", type=float, default=0.05, metavar="M",
        help="validate the snapshots whose training evaluation is within M of the run's best (default 0.05; 1: all)")
    fields = arguments.add_config_flags(parser)
    arguments.add_run_flags(parser, replicas=2, items="snapshots")
    add("--out", type=Path, help="the chosen policy (default RUN/policy_validated.msgpack)")
    add("--json", type=Path, help="the table of every candidate (default RUN/selection.json)")
    return parser, fields


def parse_args(argv=None) -> argparse.Namespace:
    return arguments.parse_with_fields(build_parser, argv)


@dataclasses.dataclass(frozen=True)
class SelectionRun:
    """A checked selection: the candidates, the validation scenes and settings, what a log kept."""

    candidates: list
    scenes: list
    config: object  # EvaluationConfig
    metric: str
    scene_source: str
    log_path: Path
    identity: dict
    finished: dict  # {sha256: SnapshotValidation}
    notes: list[str]


def prepare(args) -> SelectionRun:
    """Everything the selection needs, checked before any episode; ValueError naming the problem."""
    from mjx_strike import work_log
    from mjx_strike.evaluation import frameworks as registry
    from mjx_strike.evaluation import records, runner, selection
    from mjx_strike.evaluation.scene_sets import check_model_fits, scene_set
    from mjx_strike.files import check_outputs

    config = arguments.evaluation_config(args, args.fields)
    random = None if args.scene_file or args.validation or args.edge else args.random
    scenes = scene_set(args.scene_file, random, args.seed, validation=args.validation, edge=args.edge)
    check_model_fits(scenes)
    snapshots = selection.run_snapshots(args.run)
    runner.check_memory(len(scenes), args.replicas, args.workers, [registry.of_agent(snapshots[0].agent).name], config)
    agent = snapshots[0].agent
    metric = args.metric or selection.DEFAULT_RANK_METRIC[agent]
    chosen = selection.candidates(snapshots, args.training_margin)
    notes = [f"{len(chosen)} of {len(snapshots)} {agent} snapshots within {args.training_margin} of the best "
             f"training {snapshots[0].training_metric}"]
    if random is not None and args.seed == REPORTED_RANDOM_SEED:
        notes.append(f"--seed {args.seed} draws the random scenes the README reports: a policy chosen on them "
                     "makes those figures optimistic")
    if args.scene_file:
        source = str(args.scene_file)
    elif args.validation:
        source = f"--validation {args.validation} --seed {args.seed}"
    else:
        source = f"--random {random} --seed {args.seed}"
    identity = {"scenes": [scene.name for scene in scenes], "source": source, "replicas": args.replicas,
                "settings": records.to_json(config)}
    log_path = work_log.log_path(args.json, "snapshots")
    finished = {}
    for item in work_log.finished_items(log_path, SNAPSHOTS_KIND, identity, "snapshots", args.resume, args.restart):
        row = records.from_json(records.SnapshotValidation, item)
        finished[row.sha256] = row
    if finished:
        notes.append(f"--resume: {len(finished)} snapshots already validated in {log_path}")
    check_outputs([args.out, args.json, log_path])
    return SelectionRun(chosen, scenes, config, metric, source, log_path, identity, finished, notes)


def format_row(row) -> str:
    from mjx_strike.evaluation.report import format_interval

    return (f"{row.training_strikes:>9} | {row.training_score:.3f} | {100 * row.success_rate.value:5.1f} % "
            f"{format_interval(row.success_rate, 100, 0)} | {100 * row.collision_free_success_rate.value:5.1f} % | "
            f"{1e3 * row.avg_apd.value:6.2f}")


def run(args) -> int:
    from tqdm import tqdm

    from mjx_strike import provenance, work_log
    from mjx_strike.evaluation import frameworks as registry
    from mjx_strike.evaluation import records, selection

    args.out = args.out or args.run / "policy_validated.msgpack"
    args.json = args.json or args.run / "selection.json"
    try:
        job = prepare(args)
    except (ValueError, work_log.WorkLogError) as error:  # SelectionError, SceneError and OutputError among them
        print(f"select_snapshot.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("select_snapshot.py: interrupted before any snapshot was validated; nothing was written",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    for note in job.notes:
        print(f"note: {note}")
    command = " ".join(["python select_snapshot.py", *map(shlex.quote, args.argv)])
    source = provenance.git_state()  # the code that validates, whatever the checkout becomes
    log = work_log.WorkLog(job.log_path, SNAPSHOTS_KIND, job.identity, keep=bool(job.finished),
                           about=f"{len(job.candidates)} snapshots of {args.run} on {job.scene_source}")
    rows = []

    def table(chosen, partial):
        inputs = [provenance.input_file(f"snapshot {snapshot.strikes}", snapshot.path) for snapshot in job.candidates
                  if any(row.sha256 == snapshot.sha256 for row in rows)]
        return records.SelectionTable(
            run=provenance.shown_path(args.run), framework=registry.of_agent(job.candidates[0].agent).name,
            metric=job.metric, training_margin=args.training_margin, scene_source=job.scene_source,
            scene_names=tuple(scene.name for scene in job.scenes), num_replicas=args.replicas, settings=job.config,
            snapshots=tuple(rows), chosen=chosen, partial=partial, provenance=provenance.stamp(command, inputs, source),
        )

    print(f"\n{'strikes':>9} | training | success [95 % interval] | collision-free | Average APD x 1e-3")
    try:
        for snapshot in tqdm(job.candidates, desc="snapshots", unit="snapshot", disable=args.no_progress):
            row = job.finished.get(snapshot.sha256)
            if row is None:
                row = selection.validate_snapshot(snapshot, job.scenes, job.config, args.replicas, args.workers)
                log(records.to_json(row))
            rows.append(row)
            records.save(args.json, table(None, partial=True))
            tqdm.write(format_row(row))
    except KeyboardInterrupt:
        log.close()
        print(f"\ninterrupted: {len(rows)} of {len(job.candidates)} snapshots validated, kept in {log.path}; "
              "the same command with --resume goes on")
        return EXIT_INTERRUPTED
    best = max(rows, key=lambda row: selection.rank_key(row, job.metric))
    winner = next(snapshot for snapshot in job.candidates if snapshot.sha256 == best.sha256)
    final = table(best.file, partial=False)
    validation = {"scenes": job.scene_source, "replicas": args.replicas, "metric": job.metric,
                  "settings": records.to_json(job.config), **records.to_json(best)}
    selection.write_validated_policy(winner, args.out, validation)
    records.save(args.json, final)
    log.remove()
    print(f"\nchosen: {best.file} ({best.training_strikes} strikes) by {job.metric} on {job.scene_source} x "
          f"{args.replicas}; wrote {args.out}, {args.json}")
    return 0


def main(argv=None) -> int:
    return command_main(parse_args, run, argv)


if __name__ == "__main__":
    sys.exit(main())
