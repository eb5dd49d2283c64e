"""Evaluate A* + low-level RL and global RL in plain MuJoCo with the full UR5 arm (Table I).

    python evaluate.py --scenes 12                      # the shipped scenes, shipped checkpoints
    mjx-strike-evaluate --scenes 12                     # the same, installed as a console script
    python evaluate.py --scenes 12 --replicas 1         # one episode per scene, as written
    python evaluate.py --scene-file my_scenes.json --json runs/mine/results.json
    python evaluate.py --random 20 --seed 3 --save-scenes runs/random20.json
    python evaluate.py --scenes 2 --policy scripted     # A* with a scripted striker, no checkpoint

Every scene runs --replicas times (default 8): replica 0 as written, the others perturbed by at
most 1 mm, 0.01 rad and 2 % in friction and masses (``mjx_strike.scene.replicas``), since one strike's
outcome is chaotic in the contact. Episodes run in --workers processes (default: every CPU) with
the results of one. Prints Table I beside the paper's numbers and further metrics, writes the
results as JSON (with the command, the machine and the package versions) and a PNG grid of
top-down figures next to it (same name, .png), and with ``--video [SCENE]`` renders
that scene's episodes (default: the first scene) where an OpenGL backend exists. Bad input (an
invalid or empty scene file, a missing or wrong checkpoint, an impossible setting, an output that
cannot be written) ends with a one-line message and exit code 2 before any episode runs, and
writes nothing. Every finished episode is logged beside --json (NAME.episodes.jsonl, removed when
the run completes): Ctrl-C writes the partial results of the scenes whose every replica finished,
marked partial, and exits 130; the same command with --resume then runs only what is left.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import math
import os
import re
import shlex
import subprocess
import sys
from importlib import resources
from pathlib import Path

SHIPPED_CHECKPOINTS = resources.files("mjx_strike") / "checkpoints"
# As in mjx_strike.evaluation, which is imported only once the OpenGL backend is chosen.
FRAMEWORKS = ("astar_lowlevel", "global_rl")
DEFAULT_CHECKPOINTS = {
    "astar_lowlevel": Path(SHIPPED_CHECKPOINTS / "lowlevel.msgpack"),
    "global_rl": Path(SHIPPED_CHECKPOINTS / "global.msgpack"),
}
DEFAULT_JSON = Path("runs") / "evaluation" / "results.json"
GL_BACKENDS = ("egl", "osmesa", "glfw")
_GL_PROBE = (
    "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); r = mujoco.Renderer(m, 8, 8);"
    " r.update_scene(mujoco.MjData(m)); r.render(); r.close()"
)


EXIT_INTERRUPTED = 130


class BadInput(Exception):
    """Input the evaluation refuses; the message says what and where."""


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--scenes", type=int, metavar="N", default=None, help="the first N shipped scenes (default 12)"
    )
    source.add_argument("--scene-file", type=Path, metavar="F", help="a scene file of your own")
    source.add_argument("--random", type=int, metavar="N", help="N generated scenes (see --seed)")
    parser.add_argument("--seed", type=int, default=0, help="seed of --random (default 0)")
    parser.add_argument("--save-scenes", type=Path, metavar="F", help="also write the scenes evaluated to F")
    parser.add_argument("--frameworks", nargs="+", choices=FRAMEWORKS, default=list(FRAMEWORKS))
    parser.add_argument("--lowlevel-checkpoint", type=Path, default=DEFAULT_CHECKPOINTS["astar_lowlevel"])
    parser.add_argument("--global-checkpoint", type=Path, default=DEFAULT_CHECKPOINTS["global_rl"])
    parser.add_argument(
        "--policy",
        choices=("checkpoint", "scripted"),
        default="checkpoint",
        help="'scripted' replaces the low-level checkpoint by a striker aimed straight at each "
        "waypoint; global RL, which has no such stand-in, is then skipped",
    )
    parser.add_argument(
        "--collision-weight",
        type=float,
        default=None,
        help="weight of the planner's collision cost against path length (default 10; the "
        "paper's is 1)",
    )
    parser.add_argument(
        "--planner-clearance",
        type=float,
        default=None,
        metavar="METRES",
        help="added to every collision radius of the planner (default 0.015; the paper's is 0)",
    )
    physics = parser.add_argument_group(
        "physics", "set on every scene evaluated, replacing what the scenes give (for example to "
        "test outside the training ranges: friction 0.5 to 1.1, target 0.1 to 0.4 kg)"
    )
    physics.add_argument("--friction", type=float, help="sliding friction of the objects")
    physics.add_argument("--target-mass", type=float, metavar="KG")
    physics.add_argument("--obstacle-mass", type=float, metavar="KG")
    parser.add_argument(
        "--json",
        type=Path,
        default=DEFAULT_JSON,
        help=f"results file (default {DEFAULT_JSON}, under the current directory)",
    )
    parser.add_argument(
        "--video",
        nargs="?",
        const="",
        metavar="SCENE",
        help="render SCENE's episodes (default: the first scene)",
    )
    parser.add_argument(
        "--replicas",
        type=int,
        default=8,
        metavar="K",
        help="episodes per scene and framework: the scene as written, then K - 1 perturbed by at "
        "most 1 mm, 0.01 rad and 2 %% in friction and masses (default 8; 1: the scene alone)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=len(os.sched_getaffinity(0)),
        metavar="N",
        help="processes that run episodes (default: the CPUs this process may use); results do "
        "not depend on it",
    )
    parser.add_argument(
        "--disturbance-threshold",
        type=float,
        default=None,
        metavar="METRES",
        help="an obstacle moved further than this disturbs the scene: the success is then not "
        "collision-free (default 0.01)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on from an interrupted run of the same command: the episodes it finished "
        "(logged beside --json, in NAME.episodes.jsonl) are not run again",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def choose_gl_backend() -> tuple[str | None, list[str]]:
    """The first OpenGL backend MuJoCo can render with (MUJOCO_GL if set, else the first of
    GL_BACKENDS that works), set as MUJOCO_GL, or None; and the backends tried.

    MuJoCo reads MUJOCO_GL once, when it is imported, and a backend that fails may abort the
    process, so each is tried in a fresh process before this one imports MuJoCo.
    """
    candidates = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else list(GL_BACKENDS)
    for backend in candidates:
        try:
            probe = subprocess.run(
                [sys.executable, "-c", _GL_PROBE],
                env={**os.environ, "MUJOCO_GL": backend},
                capture_output=True,
                timeout=120,
            )
        except subprocess.TimeoutExpired:
            continue
        if probe.returncode == 0:
            os.environ["MUJOCO_GL"] = backend
            return backend, candidates
    return None, candidates


def load_scenes(args):
    from mjx_strike import evaluation
    from mjx_strike.scene import io as scene_io

    if args.scene_file is not None:
        try:
            scenes = scene_io.load_scenes(args.scene_file)
        except OSError as error:
            raise BadInput(
                f"scene file {args.scene_file}: cannot be read: {error.strerror or error}"
            ) from error
        if not scenes:
            raise BadInput(f"scene file {args.scene_file}: holds no scenes")
        return scenes
    if args.random is not None:
        if args.random < 1:
            raise BadInput(f"--random needs at least 1 scene, got {args.random}")
        return evaluation.make_scenes(args.random, args.seed)
    count = 12 if args.scenes is None else args.scenes
    shipped = scene_io.load_scenes(evaluation.SCENES_PATH)
    if not 1 <= count <= len(shipped):
        name = evaluation.SCENES_PATH.name
        raise BadInput(f"--scenes must be between 1 and {len(shipped)} (the scenes in {name}), got {count}")
    return shipped[:count]


def with_physics(scenes, args):
    """The scenes with the physics flags given set on each."""
    values = {name: getattr(args, name) for name in ("friction", "target_mass", "obstacle_mass")}
    for name, value in values.items():
        if value is not None and not (math.isfinite(value) and value > 0):
            raise BadInput(f"--{name.replace('_', '-')} must be a finite number > 0, got {value}")
    obstacle_mass = values.pop("obstacle_mass")

    def changed(scene):
        fields = {name: value for name, value in values.items() if value is not None}
        if obstacle_mass is not None:
            fields["obstacles"] = tuple(dataclasses.replace(o, mass=obstacle_mass) for o in scene.obstacles)
        return dataclasses.replace(scene, **fields)

    return [changed(scene) for scene in scenes]


def load_policies(args) -> tuple[dict, list[str]]:
    from mjx_strike import evaluation
    from mjx_strike.agent.checkpoint import CheckpointError
    from mjx_strike.evaluation import policies

    chosen, notes = {}, []
    checkpoints = {"astar_lowlevel": args.lowlevel_checkpoint, "global_rl": args.global_checkpoint}
    for framework in (f for f in FRAMEWORKS if f in args.frameworks):
        if args.policy == "scripted":
            if framework == "astar_lowlevel":
                chosen[framework] = policies.scripted_lowlevel_policy
                notes.append(
                    "A* + low-level RL runs with the scripted striker (--policy scripted), not a trained one"
                )
            else:
                notes.append("global RL skipped: it has no scripted stand-in (--policy scripted)")
            continue
        try:
            chosen[framework] = policies.load_policy(
                checkpoints[framework], evaluation.FRAMEWORK_AGENTS[framework]
            )
        except CheckpointError as error:
            hint = ""
            if not Path(checkpoints[framework]).is_file():
                option = "--lowlevel-checkpoint" if framework == "astar_lowlevel" else "--global-checkpoint"
                hint = f" (train one with train.py or pass {option}; --policy scripted runs A* without one)"
            raise BadInput(f"checkpoint {error}{hint}") from error
    if not chosen:
        raise BadInput("nothing to run: " + "; ".join(notes))
    return chosen, notes


def evaluation_config(evaluation, args):
    """The EvaluationConfig of the command line: its defaults, with the planner and disturbance
    flags given."""
    config = evaluation.EvaluationConfig()
    flags = (
        ("collision_weight", "planner_collision_weight", 0.0),
        ("planner_clearance", "planner_clearance", 0.0),
        ("disturbance_threshold", "disturbance_threshold", None),
    )
    for flag, field, lowest in flags:
        value = getattr(args, flag)
        if value is None:
            continue
        if lowest is None and not (math.isfinite(value) and value > 0):
            raise BadInput(f"--{flag.replace('_', '-')} must be a finite number > 0, got {value}")
        if lowest is not None and not (math.isfinite(value) and value >= lowest):
            raise BadInput(f"--{flag.replace('_', '-')} must be a finite number >= 0, got {value}")
        config = dataclasses.replace(config, **{field: value})
    for flag in ("replicas", "workers"):
        if getattr(args, flag) < 1:
            raise BadInput(f"--{flag} must be at least 1, got {getattr(args, flag)}")
    return config


def safe_file_stem(name: str) -> str:
    """A scene name as part of a file name: letters, digits, '.', '_' and '-' only, no leading dot,
    at most 80 characters; a name that had to change gets a short hash of itself, so two names
    never share a file."""
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".")[:80]
    if stem != name:
        stem = f"{stem}-{hashlib.sha256(name.encode()).hexdigest()[:8]}"
    return stem


def output_paths(args, recorders) -> list[Path]:
    """Every file the run writes at its end, all inside --json's directory but --save-scenes."""
    paths = [args.json, args.json.with_suffix(".png")]
    for name, framework in recorders:
        paths.append(args.json.parent / f"{args.json.stem}_{safe_file_stem(name)}_{framework}.mp4")
    if args.save_scenes is not None:
        paths.append(args.save_scenes)
    return paths


def check_outputs(paths) -> None:
    """BadInput naming the first of ``paths`` that cannot be written; then no directory made for
    the others is left either."""
    from mjx_strike.files import check_writable, remove_directories

    made = []
    for path in paths:
        try:
            made = check_writable(path) + made
        except OSError as error:
            remove_directories(made)
            raise BadInput(f"{path}: cannot be written: {error.strerror or error}") from error


def run_identity(scenes, config, chosen, args) -> dict:
    """What an episode log must match to be resumed: scenes, settings, replicas and policies
    (each checkpoint by its content)."""
    from mjx_strike.scene.io import scenes_to_json

    policies = {}
    for framework in chosen:
        path = args.lowlevel_checkpoint if framework == "astar_lowlevel" else args.global_checkpoint
        if args.policy == "scripted":
            policies[framework] = "scripted"
        else:
            policies[framework] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return {
        "scenes": scenes_to_json(scenes)["scenes"],
        "settings": dataclasses.asdict(config),
        "replicas": args.replicas,
        "policies": policies,
    }


def finish(evaluation, args, results, scenes, recorders, partial=False) -> list[Path]:
    """Write the results (and, for a whole run, the figure, videos and scenes) under a lock on the
    results' directory, so that two runs writing the same --json leave one run's files."""
    from mjx_strike.files import directory_lock

    results["command"] = " ".join(["python evaluate.py", *map(shlex.quote, args.argv)])
    results["machine"] = evaluation.machine_description()
    paths = output_paths(args, recorders)
    with directory_lock(args.json.parent):
        evaluation.write_json(args.json, results)
        if partial:
            return [args.json]
        evaluation.draw_grid(paths[1], scenes, results)
        written = paths[:2]
        for recorder, path in zip(recorders.values(), paths[2:]):
            written.append(recorder.save(path))
    if args.save_scenes is not None:
        from mjx_strike.scene.io import save_scenes

        save_scenes(args.save_scenes, scenes)
        written.append(args.save_scenes)
    return written


def run(args) -> int:
    video_backend, tried = choose_gl_backend() if args.video is not None else (None, [])
    from mjx_strike import evaluation
    from mjx_strike.evaluation import episode_log
    from mjx_strike.scene.schema import SceneError

    log_path = episode_log.log_path(args.json)
    try:
        config = evaluation_config(evaluation, args)
        scenes = with_physics(load_scenes(args), args)
        evaluation.check_scenes(scenes)
        chosen, notes = load_policies(args)
        video_scene = None
        if args.video is not None:
            names = [scene.name for scene in scenes]
            video_scene = args.video or names[0]
            if video_scene not in names:
                raise BadInput(f"--video: no scene named {video_scene!r} (scenes: {', '.join(names)})")
        recorders = {}
        if video_scene is not None:
            if video_backend is None:
                tried_text = ", ".join(f"MUJOCO_GL={backend}" for backend in tried)
                notes.append(f"--video: no OpenGL backend works here (tried {tried_text}); no video written")
            else:
                recorders = {(video_scene, framework): evaluation.VideoRecorder() for framework in chosen}
        identity = run_identity(scenes, config, chosen, args)
        finished = []
        if args.resume and log_path.exists():
            finished = episode_log.read(log_path, identity)
            notes.append(f"--resume: {len(finished)} finished episodes taken from {log_path}")
        check_outputs([*output_paths(args, recorders), log_path])
    except (SceneError, BadInput, episode_log.EpisodeLogError) as error:
        print(f"evaluate.py: error: {error}", file=sys.stderr)
        return 2
    for note in notes:
        print(f"note: {note}")

    log = episode_log.EpisodeLog(log_path, identity, resume=bool(finished))
    try:
        results = evaluation.evaluate(
            scenes,
            chosen,
            config,
            progress=not args.no_progress,
            frame_hooks=recorders,
            replicas=args.replicas,
            workers=args.workers,
            finished=finished,
            on_episode=log,
        )
    except evaluation.EvaluationInterrupted as interrupted:
        log.close()
        results = interrupted.results
        results["notes"] = notes
        print("\n" + evaluation.format_table(results))
        written = finish(evaluation, args, results, scenes, {}, partial=True)
        print(
            f"\ninterrupted after {len(interrupted.records)} episodes; wrote the partial results to "
            f"{written[0]}; the finished episodes stay in {log_path}: run the same command with "
            "--resume to go on"
        )
        return EXIT_INTERRUPTED
    results["notes"] = notes
    print()
    print(evaluation.format_table(results))
    written = finish(evaluation, args, results, scenes, recorders)
    log.remove()
    print(
        f"\nevaluated {len(scenes)} scenes x {args.replicas} replicas in "
        f"{results['wall_clock_s']:.1f} s ({results['processes']} processes); wrote "
        + ", ".join(map(str, written))
    )
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
