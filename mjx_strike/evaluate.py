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
writes the results as JSON (with the command, the machine and the package versions) and a PNG
grid of top-down figures next to it (same name, .png), and with ``--video [SCENE]`` renders that
scene's episodes (default: the first scene) where an OpenGL backend exists. Bad input (an invalid
or empty scene file, a missing or wrong checkpoint, an impossible setting, an output that cannot
be written) ends with a one-line message and exit code 2 before any episode runs, and writes
nothing. Every finished episode is logged beside --json (NAME.episodes.jsonl, removed when the
run completes): Ctrl-C or SIGTERM writes the partial results of the scenes whose every replica
finished, marked partial, and exits 130; the same command with --resume then runs only what is
left.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from importlib import resources
from pathlib import Path

from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.evaluation.frameworks import DEFAULT_FRAMEWORKS, FRAMEWORKS, LOOKAHEAD_PROPOSERS
from mjx_strike.sim.gl_backend import choose_gl_backend
from mjx_strike.termination import sigterm_as_interrupt

SHIPPED = resources.files("mjx_strike") / "checkpoints"
DEFAULT_JSON = Path("runs") / "evaluation" / "results.json"
EXIT_USAGE, EXIT_INTERRUPTED = 2, 130


def usable_cpus() -> int:
    """The CPUs this process may run on (all of them where the platform cannot say, as on macOS)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """The A* pipeline's settings, shared by every command that runs it."""
    add = parser.add_argument
    add("--collision-weight", type=float, help="planner's collision cost against path length (default 10; paper 1)")
    add("--planner-clearance", type=float, metavar="METRES",
        help="added to every collision radius of the planner (default 0.015; the paper's is 0)")
    add("--planner-margin", type=float, metavar="METRES",
        help="how far inside the table edge the planned path stays (default 0.04)")
    add("--waypoint-threshold", type=float, metavar="METRES",
        help="how close the target must come to an intermediate waypoint before the striker aims at the next "
        "(default: the 0.05 goal threshold, as the authors did)")


def evaluation_config(args, **more):
    """The ``EvaluationConfig`` of ``add_planner_arguments``' flags and ``more`` settings (None:
    the default), after checking that --replicas and --workers are at least 1; ValueError naming
    the flag that is not."""
    from mjx_strike.evaluation.config import EvaluationConfig

    if args.replicas < 1 or args.workers < 1:
        flag = "--replicas" if args.replicas < 1 else "--workers"
        raise ValueError(f"{flag} must be at least 1, got {getattr(args, flag[2:])}")
    return EvaluationConfig().with_flags(
        planner_collision_weight=args.collision_weight,
        planner_clearance=args.planner_clearance,
        planner_margin=args.planner_margin,
        waypoint_threshold=args.waypoint_threshold,
        **more,
    )


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--scenes", type=int, metavar="N", help="the first N shipped scenes (default 12)")
    source.add_argument("--scene-file", type=Path, metavar="F", help="a scene file of your own")
    source.add_argument("--random", type=int, metavar="N", help="N generated scenes (see --seed)")
    add = parser.add_argument
    add("--seed", type=int, default=0, help="seed of --random (default 0)")
    add("--save-scenes", type=Path, metavar="F", help="also write the scenes evaluated to F")
    add("--frameworks", nargs="+", choices=FRAMEWORKS, default=list(DEFAULT_FRAMEWORKS),
        help=f"default: {' '.join(DEFAULT_FRAMEWORKS)}")
    add("--lowlevel-checkpoint", type=Path, default=Path(SHIPPED / "lowlevel.msgpack"))
    add("--global-checkpoint", type=Path, default=Path(SHIPPED / "global.msgpack"))
    add("--policy", choices=("checkpoint", "scripted"), default="checkpoint",
        help="'scripted' replaces the low-level checkpoint by a striker aimed straight at each waypoint; "
        "global RL, which has no such stand-in, is then skipped")
    add_planner_arguments(parser)
    lookahead = parser.add_argument_group("mjx_lookahead", "the planner that simulates its candidate strikes in MJX")
    lookahead.add_argument("--lookahead-depth", type=int, default=1, choices=(1, 2),
                           help="strikes per candidate sequence: 16 or 256 sequences (default 1)")
    lookahead.add_argument("--lookahead-candidates", type=int, default=16, metavar="C",
                           help="first strikes simulated: all 16, or C proposed by --lookahead-proposer")
    lookahead.add_argument("--lookahead-proposer", choices=LOOKAHEAD_PROPOSERS, default="direction",
                           help="who proposes fewer than 16 first strikes: 'direction', those pushing closest along "
                           "the A* path (default); 'striker', the low-level striker's (--lowlevel-checkpoint) "
                           "top-ranked towards the path ahead")
    lookahead.add_argument("--lookahead-samples", type=int, default=1, metavar="K",
                           help="physics draws (friction, masses) each sequence runs under (default 1)")
    lookahead.add_argument("--lookahead-seed", type=int, default=0, help="seed of those draws (default 0)")
    lookahead.add_argument("--lookahead-stalled-weight", type=float, default=1.0, metavar="W",
                           help="where no sequence scores above zero, charge obstacle disturbance at W of its cost "
                           "(default 1: never relax; 0: follow the A* path through the obstacle)")
    lookahead.add_argument("--lookahead-detour", action="store_true",
                           help="at an episode's first stalled decision, follow for the rest of it an A* path from the "
                           "poses of that moment under the default planner cost, which keeps clear of the obstacles")
    shield = parser.add_argument_group("global_shielded", "the global agent with a shield that simulates its "
                                       "favourite strikes in MJX and vetoes those predicted to disturb an obstacle")
    shield.add_argument("--shield-candidates", type=int, default=4, metavar="C",
                        help="the agent's best strikes simulated before each strike (default 4)")
    shield.add_argument("--shield-threshold", type=float, default=0.005, metavar="METRES",
                        help="a strike predicted to leave an obstacle further than this from where it stood at the "
                        "episode's start is vetoed (default 0.005)")
    shield.add_argument("--shield-edge-margin", type=float, default=0.03, metavar="METRES",
                        help="a strike predicted to leave the target's centre closer than this to the table's edge is "
                        "vetoed (default 0.03)")
    shield.add_argument("--shield-samples", type=int, default=1, metavar="K",
                        help="physics draws (friction, masses) each strike is simulated under; the worst counts "
                        "(default 1)")
    shield.add_argument("--shield-seed", type=int, default=0, help="seed of those draws (default 0)")
    physics = parser.add_argument_group("physics", "set on every scene evaluated, replacing what the scenes give "
                                        "(training ranges: friction 0.5 to 1.1, target 0.1 to 0.4 kg)")
    physics.add_argument("--friction", type=float, help="sliding friction of the objects")
    physics.add_argument("--target-mass", type=float, metavar="KG")
    physics.add_argument("--obstacle-mass", type=float, metavar="KG")
    add("--replicas", type=int, default=8, metavar="K",
        help="episodes per scene and framework: the scene as written, then K - 1 perturbed by at most 1 mm, "
        "0.01 rad and 2 %% in friction and masses (default 8; 1: the scene alone)")
    add("--workers", type=int, default=usable_cpus(), metavar="N",
        help="processes that run episodes (default: the CPUs this process may use); results do not depend on it")
    add("--disturbance-threshold", type=float, metavar="METRES",
        help="an obstacle moved further than this makes a success not collision-free "
        f"(default {COLLISION_FREE_THRESHOLD})")
    add("--json", type=Path, default=DEFAULT_JSON, help=f"results file (default {DEFAULT_JSON})")
    add("--video", nargs="?", const="", metavar="SCENE", help="render SCENE's episodes (default: the first scene)")
    add("--viewer", metavar="SCENE",
        help="afterwards, replay SCENE's episodes (replica 0) of each framework in MuJoCo's viewer (needs a screen)")
    add("--resume", action="store_true",
        help="go on from an interrupted run of the same command: the episodes it finished are not run again")
    add("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def lookahead_planner(args, config):
    """The ``mjx_lookahead`` planner of the flags; with ``--lookahead-proposer striker`` it loads the
    low-level checkpoint (``checkpoint.CheckpointError`` where that fails)."""
    from mjx_strike.evaluation.lookahead import Lookahead, LookaheadConfig
    from mjx_strike.evaluation.policies import load_policy

    lookahead_config = LookaheadConfig(
        depth=args.lookahead_depth, physics_samples=args.lookahead_samples, candidates=args.lookahead_candidates,
        proposer=args.lookahead_proposer, seed=args.lookahead_seed,
        stalled_disturbance_weight=args.lookahead_stalled_weight, detour_when_stalled=args.lookahead_detour,
    )
    lookahead_config.validate()
    striker = None
    if lookahead_config.proposer == "striker":
        if args.policy == "scripted":
            raise ValueError("--lookahead-proposer striker needs the learned striker; --policy scripted has none")
        striker = load_policy(args.lowlevel_checkpoint, "lowlevel")
    return Lookahead(lookahead_config, config, striker)


def shield_config(args):
    """The ``global_shielded`` shield's settings of the flags; ValueError naming an impossible one."""
    from mjx_strike.evaluation.shield import ShieldConfig

    config = ShieldConfig(candidates=args.shield_candidates, physics_samples=args.shield_samples,
                          threshold=args.shield_threshold, edge_margin=args.shield_edge_margin,
                          seed=args.shield_seed)
    config.validate()
    return config


def prepare(args, video_backend, tried):
    """Everything a run needs, checked before any episode: (config, scenes, policies, notes,
    recorders, output files, episode log identity, finished episodes)."""
    from mjx_strike.agent.checkpoint import CheckpointError
    from mjx_strike.evaluation import episode_log, policies
    from mjx_strike.evaluation.outputs import ResultFiles, check_outputs
    from mjx_strike.evaluation.scene_sets import check_model_fits, scene_set, with_physics
    from mjx_strike.evaluation.video import VideoRecorder

    config = evaluation_config(args, disturbance_threshold=args.disturbance_threshold)
    scenes = scene_set(args.scene_file, args.random, args.seed, args.scenes)  # validated as read or drawn
    scenes = with_physics(scenes, args.friction, args.target_mass, args.obstacle_mass)
    check_model_fits(scenes)
    checkpoints = {"astar_lowlevel": args.lowlevel_checkpoint, "global_rl": args.global_checkpoint,
                   "global_shielded": args.global_checkpoint}
    flags = {"astar_lowlevel": "--lowlevel-checkpoint", "global_rl": "--global-checkpoint",
             "global_shielded": "--global-checkpoint"}
    shield = shield_config(args)
    try:
        planner = None
        if "mjx_lookahead" in args.frameworks:
            planner = lookahead_planner(args, config)
        chosen, notes = policies.framework_policies(
            args.frameworks, checkpoints, args.policy == "scripted", planner, shield, config)
    except CheckpointError as error:
        proposer_failed = planner is None and "mjx_lookahead" in args.frameworks  # the striker did not load
        needed = ["astar_lowlevel"] if proposer_failed else [f for f in FRAMEWORKS if f in args.frameworks]
        missing = [flags[f] for f in needed if f in checkpoints and not Path(checkpoints[f]).is_file()]
        # --policy scripted has no striker to propose the lookahead's strikes.
        fallback = "" if proposer_failed else "; --policy scripted runs A* without one"
        hint = "".join(f" (train one with train.py or pass {flag}{fallback})" for flag in missing[:1])
        raise ValueError(f"checkpoint {error}{hint}") from error
    if args.viewer is not None and args.viewer not in [scene.name for scene in scenes]:
        raise ValueError(f"--viewer: no scene named {args.viewer!r} (scenes: {', '.join(s.name for s in scenes)})")
    if args.viewer is not None and args.video is not None:
        raise ValueError("--viewer and --video cannot be combined: run them one after the other")
    recorders = {}
    if args.video is not None:
        names = [scene.name for scene in scenes]
        if (args.video or names[0]) not in names:
            raise ValueError(f"--video: no scene named {args.video!r} (scenes: {', '.join(names)})")
        if video_backend is None:
            tried_text = ", ".join(f"MUJOCO_GL={backend}" for backend in tried)
            notes.append(f"--video: no OpenGL backend works here (tried {tried_text}); no video written")
        else:
            recorders = {(args.video or names[0], framework): VideoRecorder() for framework in chosen}
    files = ResultFiles.beside(args.json, recorders, args.save_scenes)
    identity = episode_log.run_identity(
        scenes, config, args.replicas,
        {f: policies.policy_identity(f, checkpoints, args.policy == "scripted", planner, shield) for f in chosen})
    log_path = episode_log.log_path(args.json)
    finished = episode_log.read(log_path, identity) if args.resume and log_path.exists() else []
    if finished:
        notes.append(f"--resume: {len(finished)} finished episodes taken from {log_path}")
    check_outputs([*files.all(), log_path])
    return config, scenes, chosen, notes, recorders, files, identity, finished


def run(args) -> int:
    if args.viewer is not None:
        from mjx_strike.evaluation.viewer import display_problem

        problem = display_problem()
        if problem:
            print(f"evaluate.py: error: --viewer: {problem}; use --video for a recording instead", file=sys.stderr)
            return EXIT_USAGE
    video_backend, tried = choose_gl_backend() if args.video is not None else (None, [])
    from mjx_strike.evaluation import episode_log, report, runner
    from mjx_strike.evaluation.outputs import write_results

    try:
        config, scenes, chosen, notes, recorders, files, identity, finished = prepare(args, video_backend, tried)
    except (ValueError, episode_log.EpisodeLogError) as error:  # SceneError and OutputError among them
        print(f"evaluate.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    for note in notes:
        print(f"note: {note}")
    log = episode_log.EpisodeLog(episode_log.log_path(args.json), identity, resume=bool(finished))
    stamp = {"command": " ".join(["python evaluate.py", *map(shlex.quote, args.argv)]),
             "machine": report.machine_description()}
    replays = {}
    if args.viewer is not None:
        from mjx_strike.evaluation.viewer import ReplayRecorder

        replays = {(args.viewer, framework): ReplayRecorder() for framework in chosen}
    try:
        results = runner.evaluate(scenes, chosen, config, progress=not args.no_progress,
                                  frame_hooks={**recorders, **replays},
                                  replicas=args.replicas, workers=args.workers, finished=finished, on_episode=log)
    except runner.EvaluationInterrupted as interrupted:
        log.close()
        results = {**interrupted.results, "notes": notes, **stamp}
        print("\n" + report.format_table(results))
        written = write_results(files, results, scenes, partial=True)
        print(f"\ninterrupted after {len(interrupted.records)} episodes; wrote the partial results to {written[0]}; "
              f"the finished episodes stay in {log.path}: run the same command with --resume to go on")
        return EXIT_INTERRUPTED
    results = {**results, "notes": notes, **stamp}
    print("\n" + report.format_table(results))
    written = write_results(files, results, scenes, recorders)
    log.remove()
    print(f"\nevaluated {len(scenes)} scenes x {args.replicas} replicas in {results['wall_clock_s']:.1f} s "
          f"({results['processes']} processes); wrote " + ", ".join(map(str, written)))
    if replays:
        from mjx_strike.evaluation.frameworks import FRAMEWORK_LABELS
        from mjx_strike.evaluation.viewer import replay

        paths = {(record["name"], framework): record.get("planned_path") or []
                 for framework, summary in results["frameworks"].items()
                 for scene in summary["per_scene"] for record in scene["replicas"] if record["replica"] == 0}
        replay({FRAMEWORK_LABELS[f]: (recorder, paths.get((name, f), [])) for (name, f), recorder in replays.items()})
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    with sigterm_as_interrupt():
        return run(args)


if __name__ == "__main__":
    sys.exit(main())
