"""Choose a training run's policy on validation scenes in plain MuJoCo (train.py --keep-snapshots).

    python train.py --agent lowlevel --keep-snapshots --out runs/lowlevel
    python select_snapshot.py runs/lowlevel                     # 100 random scenes, seed 2, 2 replicas
    python select_snapshot.py runs/global --replicas 4 --metric collision_free_success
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
written) ends with a one-line message and exit code 2 before any episode runs. Ctrl-C or SIGTERM
keeps the snapshots validated so far in --json and exits 130; --resume then validates only the
others.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from pathlib import Path

from mjx_strike.termination import sigterm_as_interrupt

EXIT_USAGE, EXIT_INTERRUPTED = 2, 130
REPORTED_RANDOM_SEED = 1  # the README's random scene set


def parse_args(argv=None) -> argparse.Namespace:
    from mjx_strike.evaluate import add_planner_arguments, usable_cpus

    parser = argparse.ArgumentParser(
        prog="select_snapshot.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add = parser.add_argument
    add("run", type=Path, help="a train.py --out directory trained with --keep-snapshots")
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--random", type=int, default=100, metavar="N", help="N generated validation scenes (default 100)"
    )
    source.add_argument("--scene-file", type=Path, metavar="F", help="validation scenes of your own")
    add("--seed", type=int, default=2, help="seed of --random (default 2; the README reports seed 1)")
    add("--replicas", type=int, default=2, metavar="K", help="episodes per scene (default 2)")
    add("--metric", choices=("success", "collision_free_success"),
        help="what ranks the snapshots first (default: success for the striker, collision_free_success for global)")
    add("--training-margin", type=float, default=0.05, metavar="M",
        help="validate the snapshots whose training evaluation is within M of the run's best (default 0.05; 1: all)")
    add_planner_arguments(parser)
    add("--workers", type=int, default=usable_cpus(), metavar="N", help="processes that run episodes")
    add("--out", type=Path, help="the chosen policy (default RUN/policy_validated.msgpack)")
    add("--json", type=Path, help="the table of every candidate (default RUN/selection.json)")
    add("--resume", action="store_true", help="keep the snapshots already validated in --json under the same settings")
    add("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def prepare(args):
    """(candidates, scenes, config, validation settings, finished rows, notes), checked before any episode."""
    from mjx_strike.evaluate import evaluation_config
    from mjx_strike.evaluation import selection
    from mjx_strike.evaluation.outputs import check_outputs
    from mjx_strike.evaluation.scene_sets import check_model_fits, scene_set

    config = evaluation_config(args)
    random = None if args.scene_file else args.random
    scenes = scene_set(args.scene_file, random, args.seed)
    check_model_fits(scenes)
    snapshots = selection.run_snapshots(args.run)
    agent = snapshots[0].agent
    metric = args.metric or selection.DEFAULT_RANK_METRIC[agent]
    chosen = selection.candidates(snapshots, args.training_margin)
    notes = [f"{len(chosen)} of {len(snapshots)} {agent} snapshots within {args.training_margin} of the best "
             f"training {snapshots[0].training_metric}"]
    if random is not None and args.seed == REPORTED_RANDOM_SEED:
        notes.append(f"--seed {args.seed} draws the random scenes the README reports: a policy chosen on them "
                     "makes those figures optimistic")
    settings = {
        "scenes": str(args.scene_file) if args.scene_file else f"--random {random} --seed {args.seed}",
        "replicas": args.replicas,
        "evaluation": json.loads(json.dumps(dataclasses.asdict(config))),
    }
    finished = {}
    if args.resume and args.json.is_file():
        try:
            earlier = json.loads(args.json.read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise ValueError(f"--resume: {args.json} cannot be read: {error}") from None
        if earlier.get("settings") != settings:
            raise ValueError(f"--resume: {args.json} was written with other scenes, replicas or planner settings")
        finished = {row["sha256"]: row for row in earlier.get("snapshots", [])}
        notes.append(f"--resume: {len(finished)} snapshots already validated in {args.json}")
    check_outputs([args.out, args.json])
    return chosen, scenes, config, metric, settings, finished, notes


def format_row(row: dict) -> str:
    from mjx_strike.evaluation.report import format_interval

    return (f"{row['strikes']:>9} | {row['training_score']:.3f} | {100 * row['success_rate']:5.1f} % "
            f"{format_interval(row, 'success_rate', 100, 0)} | {100 * row['collision_free_success_rate']:5.1f} % | "
            f"{1e3 * row['avg_apd']:6.2f}")


def run(args) -> int:
    from tqdm import tqdm

    from mjx_strike.evaluation import report, selection

    args.out = args.out or args.run / "policy_validated.msgpack"
    args.json = args.json or args.run / "selection.json"
    try:
        candidates, scenes, config, metric, settings, finished, notes = prepare(args)
    except ValueError as error:  # SelectionError, SceneError and OutputError among them
        print(f"select_snapshot.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    for note in notes:
        print(f"note: {note}")
    table = {
        "command": " ".join(["python select_snapshot.py", *map(shlex.quote, args.argv)]),
        "machine": report.machine_description(),
        "run": str(args.run),
        "settings": settings,
        "framework": selection.AGENT_FRAMEWORKS[candidates[0].agent],
        "metric": metric,
        "training_margin": args.training_margin,
        "scenes": [scene.name for scene in scenes],
        "snapshots": [],
        "partial": True,
    }
    rows = table["snapshots"]
    print(f"\n{'strikes':>9} | training | success [95 % interval] | collision-free | Average APD x 1e-3")
    try:
        for snapshot in tqdm(candidates, desc="snapshots", unit="snapshot", disable=args.no_progress):
            row = finished.get(snapshot.sha256)
            if row is None:
                figures = selection.validate_snapshot(snapshot, scenes, config, args.replicas, args.workers)
                row = {"file": snapshot.path.name, "strikes": snapshot.strikes, "sha256": snapshot.sha256,
                       "training_score": snapshot.training_score, **figures}
            rows.append(row)
            report.write_json(args.json, table)
            tqdm.write(format_row(row))
    except KeyboardInterrupt:
        print(f"\ninterrupted: {len(rows)} of {len(candidates)} snapshots validated, kept in {args.json}; "
              "the same command with --resume goes on")
        return EXIT_INTERRUPTED
    best = max(rows, key=lambda row: selection.rank_key(row, metric))
    winner = next(snapshot for snapshot in candidates if snapshot.sha256 == best["sha256"])
    table.update(chosen=best["file"], partial=False)
    selection.write_validated_policy(winner, args.out, {key: table[key] for key in ("settings", "metric")} | best)
    report.write_json(args.json, table)
    print(f"\nchosen: {best['file']} ({best['strikes']} strikes) by {metric} on {settings['scenes']} x "
          f"{args.replicas}; wrote {args.out}, {args.json}")
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    with sigterm_as_interrupt():
        return run(args)


if __name__ == "__main__":
    sys.exit(main())
