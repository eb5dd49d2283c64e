"""The command-line arguments that the commands running evaluations share (``evaluate.py``,
``select_snapshot.py``): where the scenes come from, the settings of ``EvaluationConfig`` (their
flags generated from its fields), the frameworks' own settings, and how the run goes (replicas,
workers, resuming).

This module imports neither MuJoCo nor JAX.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mjx_strike import flags
from mjx_strike.evaluation import frameworks as registry
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.provenance import usable_cpus

# The A* pipeline's settings: every command that runs it takes them.
PLANNER_FIELDS = ("planner.collision_weight", "planner.clearance", "planner.margin", "waypoint_threshold")
# How the episodes' physics is modelled: every command that runs episodes takes them.
PHYSICS_FIELDS = ("cylinders",)


def parse_with_fields(build_parser, argv=None) -> argparse.Namespace:
    """``argv`` parsed by the parser that ``build_parser()`` gives with its config fields, those
    fields kept on the namespace (``args.fields``) for building the config from the flags."""
    parser, fields = build_parser()
    args = parser.parse_args(argv)
    args.fields = fields
    return args


def add_scene_source(parser: argparse.ArgumentParser, shipped: bool, random_default: int | None = None,
                     seed_default: int = 0, seed_help: str = "") -> None:
    """--scene-file, --random and --validation with their --seed, and with ``shipped`` --scenes
    (the first N shipped scenes); at most one source."""
    source = parser.add_mutually_exclusive_group()
    if shipped:
        source.add_argument("--scenes", type=int, metavar="N", help="the first N shipped scenes (default 12)")
    source.add_argument("--scene-file", type=Path, metavar="F", help="a scene file of your own")
    shown = "" if random_default is None else f" (default {random_default})"
    source.add_argument("--random", type=int, default=random_default, metavar="N",
                        help=f"N generated scenes (see --seed){shown}")
    source.add_argument("--validation", type=int, metavar="N",
                        help="N generated validation scenes, built unlike training's layouts (an obstacle just "
                        "beside the straight path, a goal near the edge, obstacles touching; see --seed): for "
                        "choosing among policies, never for reporting")
    source.add_argument("--edge", type=int, metavar="N",
                        help="N generated edge scenes (the target starting near a corner, the goal near an edge "
                        "or a corner, an obstacle between; see --seed): where the target can be lost off the table")
    parser.add_argument("--seed", type=int, default=seed_default,
                        help=f"seed of --random (default {seed_default}{seed_help})")


def parse_shard(text: str) -> tuple[int, int]:
    """``--shard INDEX/COUNT`` as (index, count); ValueError naming what is wrong."""
    index, slash, count = text.partition("/")
    if not slash or not index.isdigit() or not count.isdigit() or int(count) < 1:
        raise ValueError(f"--shard must be INDEX/COUNT with 0 <= INDEX < COUNT (for example 0/4), got {text!r}")
    if int(index) >= int(count):
        raise ValueError(f"--shard {text}: INDEX must be below COUNT (0 to {int(count) - 1})")
    return int(index), int(count)


def add_config_flags(parser: argparse.ArgumentParser, only=PLANNER_FIELDS + PHYSICS_FIELDS) -> list[flags.FlagField]:
    """The flags of ``EvaluationConfig``'s fields whose paths ``only`` holds."""
    return flags.add_flags(parser, EvaluationConfig, only=only)


def add_framework_flags(parser: argparse.ArgumentParser) -> dict[str, list[flags.FlagField]]:
    """A group of flags for every framework with settings of its own ({framework name: fields})."""
    added = {}
    for framework in registry.FRAMEWORKS:
        if framework.config_field is None:
            continue
        group = parser.add_argument_group(framework.name, framework.description)
        prefix = f"{framework.config_field}."
        paths = [f.path for f in flags.flag_fields(EvaluationConfig) if f.path.startswith(prefix)]
        added[framework.name] = flags.add_flags(group, EvaluationConfig, only=paths)
    return added


def add_run_flags(parser: argparse.ArgumentParser, replicas: int, items: str) -> None:
    """--replicas, --workers, --resume, --restart and --no-progress."""
    add = parser.add_argument
    add("--replicas", type=int, default=replicas, metavar="K",
        help=f"episodes per scene and framework: the scene as written, then K - 1 perturbed by at most 1 mm, "
        f"0.01 rad and 2 %% in friction and masses (default {replicas}; 1: the scene alone)")
    add("--workers", type=int, default=usable_cpus(), metavar="N",
        help="processes that run episodes (default: the CPUs this process may use); results do not depend on it")
    add("--resume", action="store_true",
        help=f"go on from an interrupted run of the same command: the {items} it finished are not run again")
    add("--restart", action="store_true",
        help=f"start over, dropping the {items} an interrupted run of the same command finished")
    add("--no-progress", action="store_true", help="no progress bar")


def evaluation_config(args: argparse.Namespace, fields, framework_fields: dict | None = None,
                      chosen=()) -> EvaluationConfig:
    """The ``EvaluationConfig`` of the flags ``fields`` (and of the frameworks in ``chosen`` among
    ``framework_fields``); ValueError naming a flag whose value is impossible, a framework's flag
    given without its framework, or --replicas or --workers below 1."""
    if args.replicas < 1 or args.workers < 1:
        flag = "--replicas" if args.replicas < 1 else "--workers"
        raise ValueError(f"{flag} must be at least 1, got {getattr(args, flag[2:])}")
    every = list(fields)
    for name, own in (framework_fields or {}).items():
        given = flags.given(args, own)
        if given and name not in chosen:
            flag = next(f"--{field.flag}" for field in own if field.path in given)
            raise ValueError(f"{flag} sets {name}, which is not among the frameworks run (--frameworks)")
        every += own
    config = flags.set_from(args, EvaluationConfig(), every)
    config.validate()
    return config
