"""Evaluate A* + low-level RL and global RL in plain MuJoCo with the full UR5 arm (Table I).

    python evaluate.py --scenes 12                      # the shipped scenes, shipped checkpoints
    mjx-strike-evaluate --scenes 12                     # the same, as an installed console script
    python evaluate.py --scenes 12 --replicas 1         # one episode per scene, as written
    python evaluate.py --scene-file my_scenes.json --json runs/mine/results.json
    python evaluate.py --random 20 --seed 3 --save-scenes runs/random20.json
    python evaluate.py --scenes 2 --policy scripted     # A* with a scripted striker, no checkpoint

Every scene runs --replicas times (default 8): replica 0 as written, the others perturbed by at
most 1 mm, 0.01 rad and 2 % in friction and masses (``mjx_strike.scene.replicas``), since one
strike's outcome is chaotic in the contact. Episodes run in --workers processes (default: every
CPU) with the results of one. Prints Table I beside the paper's numbers and further metrics,
writes the results as JSON (with their provenance: the command, the project's commit, the machine,
the package versions and the SHA-256 of every policy and scene file) and a PNG grid of top-down
figures next to it (same name, .png), and with ``--video [SCENE]`` renders that
scene's episodes (default: the first scene) where an OpenGL backend exists. Bad input (an invalid
or empty scene file, a missing or wrong checkpoint, an impossible setting, an output that cannot
be written) ends with a one-line message and exit code 2 before any episode runs, and writes
nothing. Every finished episode is logged beside --json (NAME.episodes.jsonl, removed when the
run completes): Ctrl-C or SIGTERM writes the partial results of the scenes whose every replica
finished, marked partial, and exits 130; the same command with --resume then runs only what is
left (or with --restart starts over).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from importlib import resources
from pathlib import Path

from mjx_strike import flags
from mjx_strike.core.tasks import TASKS
from mjx_strike.evaluation import arguments
from mjx_strike.evaluation import frameworks as registry
from mjx_strike.pictures.gl_backend import choose_gl_backend
from mjx_strike.termination import command_main

SHIPPED = resources.files("mjx_strike") / "checkpoints"
DEFAULT_JSON = Path("runs") / "evaluation" / "results.json"
EXIT_USAGE, EXIT_INTERRUPTED = 2, 130
EPISODES_KIND = "mjx_strike.evaluation.episodes"


def checkpoint_flag(agent: str) -> str:
    return f"--{agent}-checkpoint"


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    """The parser, and the generated flags' fields ({"config": [...], "frameworks": {name: [...]}})."""
    parser = flags.Parser(prog="evaluate.py", description=__doc__.split("\n\n")[0])
    arguments.add_scene_source(parser, shipped=True)
    add = parser.add_argument
    add("--shard", metavar="INDEX/COUNT",
        help="evaluate only the scenes at positions INDEX, INDEX + COUNT, ... of the set (INDEX from 0), to split "
        "it over COUNT machines; python -m mjx_strike.evaluation.merge joins their results files into one")
    add("--save-scenes", type=Path, metavar="F", help="also write the scenes evaluated to F")
    add("--frameworks", nargs="+", choices=registry.NAMES, default=list(registry.DEFAULT_NAMES),
        help=f"default: {' '.join(registry.DEFAULT_NAMES)}")
    for agent in TASKS:
        users = ", ".join(f.label for f in registry.FRAMEWORKS if agent in f.may_use)
        add(checkpoint_flag(agent), type=Path, default=Path(SHIPPED / f"{agent}.msgpack"), metavar="FILE",
            help=f"the {agent} agent's policy file, for {users} (default: the shipped one)")
    add("--policy", choices=("checkpoint", "scripted"), default="checkpoint",
        help="'scripted' replaces the low-level checkpoint by a striker aimed straight at each waypoint; "
        "global RL, which has no such stand-in, is then skipped")
    fields = {"config": arguments.add_config_flags(
        parser, (*arguments.PLANNER_FIELDS, *arguments.PHYSICS_FIELDS, "disturbance_threshold"))}
    fields["frameworks"] = arguments.add_framework_flags(parser)
    physics = parser.add_argument_group("physics", "set on every scene evaluated, replacing what the scenes give "
                                        "(training ranges: friction 0.5 to 1.1, target 0.1 to 0.4 kg)")
    physics.add_argument("--friction", type=float, help="sliding friction of the objects")
    physics.add_argument("--target-mass", type=float, metavar="KG", help="the target's mass")
    physics.add_argument("--obstacle-mass", type=float, metavar="KG", help="every obstacle's mass")
    arguments.add_run_flags(parser, replicas=8, items="episodes")
    add("--json", type=Path, default=DEFAULT_JSON, help=f"results file (default {DEFAULT_JSON})")
    add("--video", nargs="?", const="", metavar="SCENE", help="render SCENE's episodes (default: the first scene)")
    add("--viewer", metavar="SCENE",
        help="afterwards, replay SCENE's episodes (replica 0) of each framework in MuJoCo's viewer (needs a screen)")
    return parser, fields


def parse_args(argv=None) -> argparse.Namespace:
    return arguments.parse_with_fields(build_parser, argv)


@dataclasses.dataclass(frozen=True)
class EvaluationRun:
    """Everything a run needs, checked before any episode."""

    config: object  # EvaluationConfig
    scenes: list
    prepared: registry.Prepared
    notes: list[str]
    recorders: dict
    files: object  # outputs.ResultFiles
    log_path: Path
    identity: dict
    finished: list
    inputs: tuple
    shard: object  # records.Shard, or None for the whole set


def prepare(args, video_backend, tried) -> EvaluationRun:
    """Everything a run needs, checked before any episode; ValueError (SceneError, OutputError and
    WorkLogError among them) naming what is wrong."""
    from mjx_strike import provenance, work_log
    from mjx_strike.evaluation import records, runner
    from mjx_strike.evaluation.scene_sets import SCENES_PATH, check_model_fits, scene_set, with_physics
    from mjx_strike.files import check_outputs
    from mjx_strike.outputs import ResultFiles
    from mjx_strike.pictures.video import VideoRecorder
    from mjx_strike.scene.io import scenes_to_json

    config = arguments.evaluation_config(args, args.fields["config"], args.fields["frameworks"], args.frameworks)
    # Validated as read or drawn.
    scenes = scene_set(args.scene_file, args.random, args.seed, args.scenes, args.validation, args.edge)
    scenes = with_physics(scenes, args.friction, args.target_mass, args.obstacle_mass)
    shard = None
    if args.shard is not None:
        index, count = arguments.parse_shard(args.shard)
        shard = records.Shard(index=index, count=count, set_size=len(scenes))
        scenes = [scenes[position] for position in shard.positions()]
        if not scenes:
            raise ValueError(f"--shard {args.shard}: the set has {shard.set_size} scenes, none at position {index}")
    check_model_fits(scenes)
    runner.check_memory(len(scenes), args.replicas, args.workers, args.frameworks, config)
    checkpoints = {agent: getattr(args, f"{agent}_checkpoint") for agent in TASKS}
    try:
        prepared = registry.prepare(args.frameworks, config, checkpoints, args.policy == "scripted")
    except registry.MissingPolicy as error:
        flag = checkpoint_flag(error.agent)
        fallback = "; --policy scripted runs A* without one" if error.agent == "lowlevel" else ""
        hint = f" (train one with train.py or pass {flag}{fallback})" if not checkpoints[error.agent].is_file() else ""
        raise ValueError(f"checkpoint {error}{hint}") from error
    notes = list(prepared.notes)
    names = [scene.name for scene in scenes]
    if args.viewer is not None and args.viewer not in names:
        raise ValueError(f"--viewer: no scene named {args.viewer!r} (scenes: {', '.join(names)})")
    if args.viewer is not None and args.video is not None:
        raise ValueError("--viewer and --video cannot be combined: run them one after the other")
    recorders = {}
    if args.video is not None:
        if (args.video or names[0]) not in names:
            raise ValueError(f"--video: no scene named {args.video!r} (scenes: {', '.join(names)})")
        if video_backend is None:
            tried_text = ", ".join(f"MUJOCO_GL={backend}" for backend in tried)
            notes.append(f"--video: no OpenGL backend works here (tried {tried_text}); no video written")
        else:
            recorders = {(args.video or names[0], framework): VideoRecorder() for framework in prepared.deciders}
    files = ResultFiles.beside(args.json, recorders, args.save_scenes)
    identity = {
        "scenes": scenes_to_json(scenes)["scenes"],
        "settings": records.to_json(config),
        "replicas": args.replicas,
        "frameworks": prepared.identities,
    }
    log_path = work_log.log_path(args.json, "episodes")
    finished = [records.from_json(records.EpisodeRecord, item) for item in
                work_log.finished_items(log_path, EPISODES_KIND, identity, "episodes", args.resume, args.restart)]
    if finished:
        notes.append(f"--resume: {len(finished)} finished episodes taken from {log_path}")
    check_outputs([*files.all(), log_path])
    generated = args.random or args.validation or args.edge
    scene_file = args.scene_file if args.scene_file else (None if generated else Path(SCENES_PATH))
    inputs = prepared.inputs + ((provenance.input_file("scenes", scene_file),) if scene_file else ())
    return EvaluationRun(config, scenes, prepared, notes, recorders, files, log_path, identity, finished, inputs,
                         shard)


def run(args) -> int:
    if args.viewer is not None:
        from mjx_strike.pictures.viewer import display_problem

        problem = display_problem()
        if problem:
            print(f"evaluate.py: error: --viewer: {problem}; use --video for a recording instead", file=sys.stderr)
            return EXIT_USAGE
    video_backend, tried = choose_gl_backend() if args.video is not None else (None, [])
    from mjx_strike import provenance, work_log
    from mjx_strike.evaluation import report, runner
    from mjx_strike.outputs import write_results

    try:
        job = prepare(args, video_backend, tried)
    except (ValueError, work_log.WorkLogError) as error:  # SceneError and OutputError among them
        print(f"evaluate.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("evaluate.py: interrupted before any episode ran; nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    for note in job.notes:
        print(f"note: {note}")
    log = work_log.WorkLog(job.log_path, EPISODES_KIND, job.identity, keep=bool(job.finished),
                           about=f"{len(job.scenes)} scenes x {args.replicas} replicas of "
                           + ", ".join(job.prepared.deciders))
    from mjx_strike.evaluation.records import to_json

    command = " ".join(["python evaluate.py", *map(shlex.quote, args.argv)])
    source = provenance.git_state()  # the code that runs the episodes, whatever the checkout becomes
    replays = {}
    if args.viewer is not None:
        from mjx_strike.pictures.viewer import ReplayRecorder

        replays = {(args.viewer, framework): ReplayRecorder() for framework in job.prepared.deciders}

    def finish(results, partial: bool):
        results = dataclasses.replace(results, notes=tuple(job.notes), shard=job.shard,
                                      provenance=provenance.stamp(command, job.inputs, source))
        print("\n" + report.format_table(results))
        return results, write_results(job.files, results, None if partial else job.recorders)

    try:
        results = runner.evaluate(job.scenes, job.prepared.deciders, job.config, progress=not args.no_progress,
                                  frame_hooks={**job.recorders, **replays}, replicas=args.replicas,
                                  workers=args.workers, finished=job.finished,
                                  on_episode=lambda record: log(to_json(record)))
    except runner.EvaluationInterrupted as interrupted:
        log.close()
        _, written = finish(interrupted.results, partial=True)
        print(f"\ninterrupted after {len(interrupted.records)} episodes; wrote the partial results to {written[0]}; "
              f"the finished episodes stay in {log.path}: run the same command with --resume to go on")
        return EXIT_INTERRUPTED
    results, written = finish(results, partial=False)
    log.remove()
    print(f"\nevaluated {report.plural(len(job.scenes), 'scene')} x {report.plural(args.replicas, 'replica')} in "
          f"{results.wall_clock_s:.1f} s ({report.plural(results.processes, 'process', 'processes')}); wrote "
          + ", ".join(map(str, written)))
    if replays:
        from mjx_strike.pictures.viewer import replay

        paths = {(episode.name, episode.framework): episode.trajectory.planned_path
                 for episode in results.episodes() if episode.replica == 0}
        replay({registry.get(f).label: (recorder, paths.get((name, f), ())) for (name, f), recorder in replays.items()})
    return 0


def main(argv=None) -> int:
    return command_main(parse_args, run, argv)


if __name__ == "__main__":
    sys.exit(main())
