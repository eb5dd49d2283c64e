"""Train the low-level or the global striker with jitted double DQN (or PQN) on MJX.

    python train.py --agent lowlevel --num-envs 2048 --out runs/lowlevel
    python train.py --agent global --out runs/global
    python train.py --out runs/lowlevel --resume --total-strikes 300000

Writes into --out (default runs/AGENT):
  metrics.jsonl         one JSON record per chunk (strikes, wall-clock, loss, epsilon, evaluation)
  learning_curve.png    evaluation success against strikes and against wall-clock
  checkpoint/           the whole training state, after every chunk and on Ctrl-C or SIGTERM (--resume)
  policy.msgpack        the network of the chunk with the best --select-metric so far, to ship
  snapshots/            with --keep-snapshots, every evaluated network (strikes_N.msgpack, N the
                        strikes it had trained), to choose among on validation scenes
                        (select_snapshot.py)
  config.json           the training settings
  throughput.json       with --measure-rollout: training against rollout-only strikes/s

With --tensorboard DIR the per-chunk metrics (evaluation success, loss, epsilon, strikes/s,
wall-clock) are also written as TensorBoard event files into DIR, against strikes.

Evaluation runs every chunk, on a fixed set of --eval-episodes episodes, greedy, first episode of
each environment only. On --resume, settings not given on the command line come from the
checkpoint. Impossible settings (a --seed outside [0, 2^32), an --out that cannot be written or
that another run holds, a damaged or non-finite checkpoint, a state too large for the memory) end
with a one-line message and exit code 2 before anything is written; so does a run that runs out
of memory before its first checkpoint, and one whose loss or network goes non-finite stops with
exit code 2, keeping the last finite checkpoint. One run at a time holds --out (a lock file there,
released when the run ends or dies).

--devices N (default: all devices) splits the environments, the replay buffer and every batch
over N devices and averages the gradients over them; --num-envs, --eval-episodes, --buffer-size
and --batch-size must be divisible by N. A run resumes on as many devices as it was started on.

Several hosts: the same command on each, with --coordinator HOST:PORT --num-processes P
--process-id I (or the variables of JAX or SLURM), and an --out on a filesystem they share; the
run trains on the devices of all, process 0 writes its files and every process its shards of the
checkpoint (docs/distributed.md).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path

import jax

from mjx_strike import flags, xla_setup
from mjx_strike.agent import driver, processes
from mjx_strike.agent.config import TrainConfig, default_config
from mjx_strike.agent.networks import AGENTS
from mjx_strike.files import check_writable
from mjx_strike.termination import sigterm_as_interrupt

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
# The process's matrix-product precision: MJX runs in float32, and TF32 products on GPUs break its
# physics.
MATMUL_PRECISION = "highest"


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How ``train.py`` runs, beside the training settings (``TrainConfig``); None: decided at the
    start (the agent's defaults, or on --resume the checkpoint's)."""

    agent: str | None = flags.option(None, "which striker to train (default lowlevel; on --resume, the checkpoint's)",
                                     choices=AGENTS)
    seed: int | None = flags.option(None, "training seed (default 0; on --resume, the checkpoint's)")
    out: str | None = flags.option(None, "output directory (default runs/AGENT)")
    resume: bool = flags.option(False, "continue from --out/checkpoint", switch=True)
    measure_rollout: bool = flags.option(
        False, "after training, time rollout-only chunks at the same batch size (throughput.json)", switch=True
    )
    keep_snapshots: bool = flags.option(
        False, "also write every evaluated network to snapshots/strikes_N.msgpack (N: strikes trained), to choose "
        "among them afterwards (select_snapshot.py)", switch=True,
    )
    no_progress: bool = flags.option(False, "no progress bar (one line per chunk instead)", switch=True)
    tensorboard: str | None = flags.option(
        None, "also write the per-chunk metrics as TensorBoard event files into DIR (the tensorboard extra)",
        metavar="DIR",
    )
    devices: int | None = flags.option(
        None, "devices to split environments, replay buffer and batches over (default: all devices, those of every "
        "process; on --resume, the checkpoint's)", check=flags.optional(flags.positive_integer),
    )
    coordinator: str | None = flags.option(
        None, "with several processes: the HOST:PORT where process 0 serves the others (default: "
        "JAX_COORDINATOR_ADDRESS, or inside a SLURM job step its first node)", metavar="HOST:PORT",
    )
    num_processes: int | None = flags.option(
        None, "processes (one per host) that train this run together (default: JAX_NUM_PROCESSES or "
        "SLURM_NTASKS, else 1)",
    )
    process_id: int | None = flags.option(
        None, "this process's index among --num-processes, 0 being the one that writes the run's files "
        "(default: JAX_PROCESS_ID or SLURM_PROCID)",
    )
    process_timeout: int | None = flags.option(
        None, "with several processes: seconds to wait for all to join, and after which one that stops answering "
        "ends the others (default: JAX's)", check=flags.optional(flags.positive_integer), metavar="SECONDS",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = flags.Parser(
        prog="train.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    options = flags.add_flags(parser, RunOptions)
    settings = parser.add_argument_group("settings", "TrainConfig's (on --resume, the checkpoint's unless given)")
    fields = flags.add_flags(settings, TrainConfig, {agent: default_config(agent) for agent in AGENTS})
    parser.set_defaults(option_fields=options, fields=fields)
    return parser


# Per-chunk metrics sent to TensorBoard, by the names they are shown under.
TENSORBOARD_SCALARS = {
    "eval/success": "eval_success",
    "eval/collision_free_success": "eval_collision_free_success",
    "eval/obstacle_displacement": "eval_obstacle_displacement",
    "train/loss": "loss",
    "train/epsilon": "epsilon",
    "speed/strikes_per_s": "strikes_per_s",
    "time/wall_s": "wall_s",
}


def tensorboard_writer(directory: str):
    """A TensorBoard event writer into ``directory``; UsageError where tensorboardX is missing or
    the directory cannot be written."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        raise driver.UsageError(
            '--tensorboard needs tensorboardX, which is not installed; install it with: pip install -e ".[tensorboard]"'
        ) from None
    try:
        check_writable(Path(directory) / "events")
    except OSError as error:
        raise driver.UsageError(f"--tensorboard {directory} cannot be written: {error}") from None
    return SummaryWriter(directory)


def progress_reporter(run: driver.TrainingRun, no_progress: bool, tensorboard=None):
    """A progress bar (or, with --no-progress, one JSON line per chunk) as a ``progress_fn``, and
    the function that closes it; with ``tensorboard`` (a writer) each chunk's metrics also go there,
    at its strike count."""
    from tqdm import tqdm

    config = run.config
    total = config.num_chunks * config.strikes_per_chunk
    bar = tqdm(total=total, unit="strike", unit_scale=True, disable=no_progress, file=sys.stderr)

    def close() -> None:
        bar.close()
        if tensorboard is not None:
            tensorboard.close()

    def report(strikes: int, record: dict) -> None:
        if tensorboard is not None:
            for tag, name in TENSORBOARD_SCALARS.items():
                if record.get(name) is not None:
                    tensorboard.add_scalar(tag, record[name], strikes)
            tensorboard.flush()
        bar.n = min(strikes, total)
        loss = record["loss"]
        bar.set_postfix(
            {
                "strikes/s": f"{record['strikes_per_s']:.0f}",
                "loss": "-" if loss is None else f"{loss:.3g}",
                "eps": f"{record['epsilon']:.2f}",
                "eval": f"{100 * record['eval_success']:.1f}%",
                "free": f"{100 * record['eval_collision_free_success']:.1f}%",
            }
        )
        if no_progress:
            shown = ("chunk", "strikes", "wall_s", "eval_success", "eval_collision_free_success")
            print(json.dumps({k: record[k] for k in shown}), file=sys.stderr)

    return report, close


def steps_warp(impl_flag: str | None, out: Path, resume: bool) -> bool:
    """Whether the run will step MuJoCo Warp: --impl warp, or a resumed run's own config (read
    before JAX starts, which a checkpoint read would do)."""
    if impl_flag is not None or not resume:
        return impl_flag == "warp"
    try:
        return json.loads((out / driver.OUTPUT_NAMES["config"]).read_text())["config"]["env"]["impl"] == "warp"
    except (OSError, ValueError, KeyError, TypeError):
        return False


def main(argv=None) -> int:
    started_at = time.perf_counter()
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_request:
        return exit_request.code
    try:
        options = flags.set_from(args, RunOptions(), args.option_fields)
    except ValueError as error:
        print(f"train.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    jax.config.update("jax_default_matmul_precision", MATMUL_PRECISION)
    settings = flags.given(args, args.fields)
    out = Path(options.out) if options.out else Path("runs") / (options.agent or "lowlevel")
    if steps_warp(settings.get("env.impl"), out, options.resume):
        xla_setup.allocate_gpu_memory_on_demand()
    try:
        group = processes.resolve_group(options.coordinator, options.num_processes, options.process_id,
                                        options.process_timeout)
    except processes.GroupError as error:
        print(f"train.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    if group is not None:
        processes.initialize(group)
    main_process = processes.is_main_process()
    with contextlib.ExitStack() as run_scope:
        run_scope.enter_context(sigterm_as_interrupt())
        try:
            run = driver.prepare_run(
                out,
                run_scope,
                agent=options.agent,
                seed=options.seed,
                resume=options.resume,
                devices=options.devices,
                settings=settings,
            )
            # The other processes of a run of several stay quiet: process 0 reports for all.
            tensorboard = tensorboard_writer(options.tensorboard) if options.tensorboard and main_process else None
            report = None
            if main_process:
                report, close = progress_reporter(run, options.no_progress, tensorboard)
                run_scope.callback(close)
            command = " ".join(["python train.py", *map(shlex.quote, sys.argv[1:] if argv is None else argv)])
            result = driver.run_training(run, report, options.measure_rollout, started_at, options.keep_snapshots,
                                         command)
        except (driver.UsageError, driver.TrainingStopped) as error:
            print(f"train.py: error: {error}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt:  # before the first chunk began: run_training keeps what it trained
            print("train.py: interrupted before training began; nothing was written", file=sys.stderr)
            return EXIT_INTERRUPTED
    if result.interrupted:
        return EXIT_INTERRUPTED
    if main_process:
        print(json.dumps(result.summary), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
