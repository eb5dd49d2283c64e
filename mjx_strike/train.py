"""Train the low-level or the global striker with jitted double DQN on MJX.

    python train.py --agent lowlevel --num-envs 2048 --out runs/lowlevel
    python train.py --agent global --out runs/global
    python train.py --out runs/lowlevel --resume --total-strikes 300000

Writes into --out (default runs/AGENT):
  metrics.jsonl         one JSON record per chunk (strikes, wall-clock, loss, epsilon, evaluation)
  learning_curve.png    evaluation success against strikes and against wall-clock
  checkpoint.msgpack    the whole training state, after every chunk and on Ctrl-C (for --resume)
  policy.msgpack        the best evaluated network so far, small enough to ship
  config.json           the training settings
  throughput.json       with --measure-rollout: training against rollout-only strikes/s

Evaluation runs every chunk, on a fixed set of --eval-episodes episodes, greedy, first episode of
each environment only. On --resume, settings not given on the command line come from the
checkpoint. Impossible settings (a --seed outside [0, 2^32), an --out that cannot be written or
that another run holds, a damaged or non-finite checkpoint, a state too large for the memory) end
with a one-line message and exit code 2 before anything is written; so does a run that runs out
of memory before its first checkpoint, and one whose loss or network goes non-finite stops with
exit code 2, keeping the last finite checkpoint. One run at a time holds --out (a lock file there,
released when the run ends or dies).

--devices N (default: all local devices) splits the environments, the replay buffer and every
batch over N devices and averages the gradients over them; --num-envs, --eval-episodes,
--buffer-size and --batch-size must be divisible by N. A run resumes on as many devices as it was
started on.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import jax

from mjx_strike import files
from mjx_strike.agent import checkpoint as checkpoint_lib
from mjx_strike.agent import training_log
from mjx_strike.agent.networks import AGENTS
from mjx_strike.agent.train import PAPER_BUDGET_STRIKES, TrainConfig, default_config, make_train

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
# Seeds are 32-bit: jax.random.PRNGKey folds larger ones onto these.
SEED_LIMIT = 2**32
LOCK_NAME = "train.lock"

# (flag, TrainConfig field or "dqn.<DQNConfig field>", type, help)
SETTINGS = (
    ("--num-envs", "num_envs", int, "training environments stepped in one batch"),
    ("--total-strikes", "total_strikes", int, "training strikes over all environments, rounded up to whole chunks"),
    ("--gradient-steps", "gradient_steps", int, "gradient steps after each iteration"),
    ("--strikes-per-iteration", "strikes_per_iteration", int, "strikes of every environment between updates"),
    ("--chunk-iterations", "iterations_per_chunk", int, "iterations per jitted chunk (one evaluation each)"),
    ("--buffer-size", "buffer_size", int, "replay buffer capacity in transitions"),
    ("--learning-starts", "learning_starts", int, "training strikes before the first update"),
    ("--eval-episodes", "eval_episodes", int, "fixed evaluation episodes"),
    ("--max-strikes", "max_strikes", int, "strike limit of an episode"),
    (
        "--collision-penalty",
        "collision_penalty",
        float,
        "global agent: reward lost per metre the obstacles move in a strike",
    ),
    ("--learning-rate", "dqn.learning_rate", float, "Adam learning rate"),
    ("--discount", "dqn.discount", float, "discount factor; the paper used 0.9 and mentions 0"),
    ("--tau", "dqn.tau", float, "soft target update rate, the paper's"),
    ("--batch-size", "dqn.batch_size", int, "transitions per gradient step"),
    ("--huber-delta", "dqn.huber_delta", float, "Huber loss threshold"),
    ("--max-grad-norm", "dqn.max_grad_norm", float, "global gradient-norm clip"),
    ("--epsilon-start", "dqn.epsilon_start", float, "exploration rate at the start"),
    ("--epsilon-end", "dqn.epsilon_end", float, "exploration rate after the decay"),
    ("--epsilon-decay-strikes", "dqn.epsilon_decay_steps", int, "training strikes of the linear epsilon decay"),
    (
        "--network-matmul-precision",
        "network_matmul_precision",
        str,
        "matrix-product precision of the networks; the physics always runs at 'highest'",
    ),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="train.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--agent", choices=AGENTS, help="which striker to train")
    parser.add_argument("--seed", type=int, default=None, help="training seed (default 0; on --resume, the checkpoint's)")
    parser.add_argument("--out", help="output directory")
    parser.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.msgpack")
    parser.add_argument(
        "--measure-rollout",
        action="store_true",
        help="after training, time rollout-only chunks at the same batch size (throughput.json)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (one line per chunk instead)")
    parser.add_argument(
        "--devices",
        type=int,
        default=None,
        help="devices to split environments, replay buffer and batches over (default: all local devices; "
        "on --resume, the checkpoint's)",
    )
    defaults = {agent: default_config(agent) for agent in AGENTS}
    for flag, field, kind, text in SETTINGS:
        values = {agent: setting(config, field) for agent, config in defaults.items()}
        if len(set(values.values())) == 1:
            shown = f"default {values['lowlevel']}"
        else:
            shown = "default " + ", ".join(f"{agent} {value}" for agent, value in values.items())
        parser.add_argument(flag, type=kind, default=None, help=f"{text} ({shown})")
    return parser


def setting(config: TrainConfig, field: str):
    if field.startswith("dqn."):
        return getattr(config.dqn, field[4:])
    return getattr(config, field)


class UsageError(Exception):
    """An impossible setting: reported with exit code 2, and nothing is written."""


class TrainingStopped(Exception):
    """Training cannot go on (it diverged, or ran out of memory): reported in one line with exit
    code 2; what was checkpointed before stays."""


def resolve_config(args, base: TrainConfig) -> TrainConfig:
    """``base`` with the settings given on the command line."""
    top, learner = {}, {}
    for flag, field, _, _ in SETTINGS:
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is None:
            continue
        if field.startswith("dqn."):
            learner[field[4:]] = value
        else:
            top[field] = value
    if args.devices is not None:
        top["devices"] = args.devices
    config = dataclasses.replace(base, **top, dqn=dataclasses.replace(base.dqn, **learner))
    try:
        config.validate()
    except ValueError as error:
        raise UsageError(str(error)) from None
    available = jax.local_device_count()
    if config.devices > available:
        raise UsageError(f"--devices {config.devices}: only {available} local devices are available")
    return config


def claim_output(out: Path, run_scope: contextlib.ExitStack) -> None:
    """Create ``out`` if missing and lock it against other runs until ``run_scope`` closes; the
    directories created here are removed again then if the run left nothing in them."""
    created = [directory for directory in (out, *out.parents) if not directory.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        run_scope.callback(remove_empty_directories, created)
        run_scope.enter_context(files.exclusive_lock(out / LOCK_NAME))
    except files.LockHeld as held:
        raise UsageError(
            f"--out {out} is in use by another training run (process {held.pid if held.pid is not None else 'unknown'})"
        ) from None
    except OSError as error:
        raise UsageError(f"--out {out} cannot be written: {error.strerror}") from None


def remove_empty_directories(directories) -> None:
    for directory in directories:  # deepest first
        with contextlib.suppress(OSError):
            directory.rmdir()


def prepare(args, run_scope: contextlib.ExitStack):
    """Everything checked before training starts, with --out locked for the run: (config,
    checkpoint or None, paths, trainer)."""
    agent = args.agent
    out = Path(args.out) if args.out else Path("runs") / (agent or "lowlevel")
    paths = {
        "out": out,
        "checkpoint": out / "checkpoint.msgpack",
        "policy": out / "policy.msgpack",
        "metrics": out / "metrics.jsonl",
        "curve": out / "learning_curve.png",
        "config": out / "config.json",
        "throughput": out / "throughput.json",
    }
    if args.seed is not None and not 0 <= args.seed < SEED_LIMIT:
        raise UsageError(f"--seed must be in [0, {SEED_LIMIT - 1}], got {args.seed}")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    # Locked before the checkpoint is read: another run may be writing it.
    claim_output(out, run_scope)
    resumed = None
    if args.resume:
        try:
            resumed = checkpoint_lib.load_checkpoint(paths["checkpoint"])
        except checkpoint_lib.CheckpointError as error:
            raise UsageError(f"cannot resume: {error}") from None
        if args.seed is not None and args.seed != resumed.metadata.get("seed"):
            raise UsageError(
                f"cannot resume: {paths['checkpoint']} was trained with seed {resumed.metadata.get('seed')}, "
                f"not --seed {args.seed}"
            )
        if agent is not None and agent != resumed.agent:
            raise UsageError(
                f"cannot resume: {paths['checkpoint']} is a checkpoint of the {resumed.agent!r} agent, "
                f"not of {agent!r}"
            )
        try:
            base = TrainConfig.from_dict(resumed.config)
        except (TypeError, KeyError, ValueError) as error:
            raise UsageError(f"cannot resume: {paths['checkpoint']}: unreadable config ({error})") from None
        # The replay shards are laid out per device: another count would mix them up.
        if args.devices is not None and args.devices != base.devices:
            raise UsageError(
                f"cannot resume: {paths['checkpoint']} was trained on {base.devices} devices, not --devices {args.devices}"
            )
    else:
        if paths["checkpoint"].exists():
            raise UsageError(
                f"{out} already holds a training run ({paths['checkpoint'].name}): pass --resume to continue "
                "it, or choose another --out"
            )
        base = dataclasses.replace(default_config(agent or "lowlevel"), devices=jax.local_device_count())
    config = resolve_config(args, base)
    trainer = make_train(config)
    shapes = trainer.state_shapes()
    if resumed is not None:
        check_fits(trainer, shapes, resumed)
    check_state_fits_memory(config, shapes)
    return config, resumed, paths, trainer


def check_fits(trainer, shapes, resumed) -> None:
    differences = checkpoint_lib.shape_differences(resumed.arrays, trainer.checkpoint_tree(shapes))
    if differences:
        raise UsageError(
            f"cannot resume: {resumed.path} does not fit these settings (another --num-envs or "
            f"--buffer-size?): {checkpoint_lib.describe_differences(differences)}"
        )


def host_available_bytes() -> int:
    """Memory the host can give new allocations without swapping (MemAvailable where the kernel
    reports it, else the free pages)."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def available_memory(devices) -> tuple[int, str] | None:
    """(bytes free for new arrays, where) on ``devices``: the host's available memory for CPU
    devices, which share it; the allocators' headroom summed over accelerators; None where an
    accelerator does not report it."""
    if devices[0].platform == "cpu":
        return host_available_bytes(), "the host"
    free = 0
    for device in devices:
        stats = device.memory_stats() or {}
        if "bytes_limit" not in stats:
            return None
        free += stats["bytes_limit"] - stats.get("bytes_in_use", 0)
    return free, f"{len(devices)} x {devices[0].device_kind}"


def gigabytes(size: int) -> str:
    return f"{size / 1e9:.2f} GB"


def check_state_fits_memory(config: TrainConfig, shapes) -> None:
    """Refuse a training state that cannot fit: a chunk holds its input and its output state at
    once (nothing is donated), so twice the state is a lower bound of what training needs."""
    available = available_memory(jax.devices()[: config.devices])
    if available is None:
        return
    free, where = available
    state_bytes = sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(shapes))
    if 2 * state_bytes > free:
        raise UsageError(
            f"--num-envs {config.num_envs} with --buffer-size {config.buffer_size} needs at least "
            f"{gigabytes(2 * state_bytes)} (the training state, {gigabytes(state_bytes)}, twice while a chunk runs), "
            f"but {where} has {gigabytes(free)} available: lower --num-envs or --buffer-size"
        )


def check_chunk_fits_memory(config: TrainConfig, trainer) -> None:
    """Refuse, before it runs, a compiled chunk whose working memory cannot fit beside the state
    already allocated."""
    available = available_memory(jax.devices()[: config.devices])
    if available is None:
        return
    free, where = available
    needed = trainer.chunk_memory_bytes() * config.devices
    if needed > free:
        raise UsageError(
            f"a training chunk of --num-envs {config.num_envs} needs {gigabytes(needed)} beyond its input state "
            f"(XLA's estimate), but {where} has {gigabytes(free)} left: lower --num-envs"
        )


def strike_budget_note(config: TrainConfig) -> str | None:
    """A note when whole chunks take more than twice the strikes asked for."""
    planned = config.num_chunks * config.strikes_per_chunk
    if planned <= 2 * config.total_strikes:
        return None
    return (
        f"note: --total-strikes {config.total_strikes} rounds up to {config.num_chunks} chunk(s) of "
        f"{config.strikes_per_chunk} strikes ({config.num_envs} environments x {config.strikes_per_iteration} "
        f"x {config.iterations_per_chunk} iterations): {planned} strikes"
    )


def diverged(metrics) -> bool:
    """Whether a chunk left NaN or infinity in the networks or the optimiser, or made updates with
    a non-finite loss (a chunk without updates reports a NaN loss by design)."""
    return not metrics["learner_finite"] or (metrics["learning_iterations"] > 0 and not math.isfinite(metrics["loss"]))


def chunk_record(metrics, **extra) -> dict:
    record = {name: training_log.json_number(value.item()) for name, value in metrics.items()}
    record.update(extra)
    return record


def progress_text(record) -> dict:
    loss = record["loss"]
    return {
        "strikes/s": f"{record['strikes_per_s']:.0f}",
        "loss": "-" if loss is None else f"{loss:.3g}",
        "eps": f"{record['epsilon']:.2f}",
        "eval": f"{100 * record['eval_success']:.1f}%",
    }


def measure_rollout(trainer, state, training_rates, path) -> dict:
    """Time rollout-only chunks (acting and physics, no learning, no evaluation environments) at
    the training batch size, and compare with the training chunks' strikes/s."""
    compiled = jax.jit(trainer.rollout_chunk).lower(state).compile()
    jax.block_until_ready(compiled(state))  # the first run also warms the device
    config = trainer.config
    strikes = config.num_envs * config.iterations_per_chunk * config.strikes_per_iteration
    start = time.perf_counter()
    jax.block_until_ready(compiled(state))
    rollout_rate = strikes / (time.perf_counter() - start)
    training_rate = statistics.median(training_rates)
    result = {
        "device": jax.devices()[0].device_kind,
        "agent": config.agent,
        "num_envs": config.num_envs,
        "gradient_steps_per_iteration": config.gradient_steps,
        "training_strikes_per_s": training_rate,
        "rollout_only_strikes_per_s": rollout_rate,
        "ratio": training_rate / rollout_rate,
    }
    write_json(path, result)
    return result


def write_json(path: Path, value) -> None:
    with files.atomic_path(path) as temporary:
        temporary.write_text(json.dumps(value, indent=1) + "\n")


def main(argv=None) -> int:
    process_start = time.perf_counter()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_request:
        return exit_request.code
    # MJX runs in float32; TF32 matrix products on GPUs break its physics.
    jax.config.update("jax_default_matmul_precision", "highest")
    with contextlib.ExitStack() as run_scope:
        try:
            config, resumed, paths, trainer = prepare(args, run_scope)
            return train(args, config, resumed, paths, trainer, process_start)
        except (UsageError, TrainingStopped) as error:
            print(f"train.py: error: {error}", file=sys.stderr)
            return EXIT_USAGE


def train(args, config: TrainConfig, resumed, paths: dict, trainer, process_start: float) -> int:
    """The training loop of ``main``, with --out held; returns the exit code."""
    from tqdm import tqdm

    agent = config.agent
    metadata = dict(resumed.metadata) if resumed else {"seed": 0 if args.seed is None else args.seed}
    wall_offset = metadata.get("wall_s", 0.0)

    def wall() -> float:
        return wall_offset + time.perf_counter() - process_start

    records = training_log.read_records(paths["metrics"]) if resumed else []
    print(
        f"{agent} agent on {config.devices} x {jax.devices()[0].device_kind}: {config.num_envs} environments, "
        f"{config.strikes_per_chunk} strikes per chunk, up to {config.total_strikes} strikes -> {paths['out']}",
        file=sys.stderr,
    )
    note = strike_budget_note(config)
    if note:
        print(note, file=sys.stderr)

    state = None
    output_begun = False

    def begin_output() -> None:
        # config.json and a fresh run's metrics file wait for the first chunk or checkpoint, so
        # that a run failing at its start leaves nothing behind.
        nonlocal output_begun
        if output_begun:
            return
        write_json(paths["config"], {"agent": agent, "seed": metadata["seed"], **config.to_dict()})
        if resumed is None:
            with files.atomic_path(paths["metrics"]) as temporary:
                temporary.write_text("")
        output_begun = True

    def save(current_state) -> None:
        begin_output()
        metadata["wall_s"] = wall()
        checkpoint_lib.save_checkpoint(
            paths["checkpoint"], agent, config.to_dict(), trainer.checkpoint_tree(current_state), metadata
        )

    try:
        started = time.perf_counter()
        state = trainer.init(jax.random.PRNGKey(metadata["seed"]))
        if resumed is not None:
            state = trainer.restore(state, resumed)
        jax.block_until_ready(state)
        init_s = time.perf_counter() - started
        compile_s = trainer.compile_chunk(state)
        check_chunk_fits_memory(config, trainer)
        strikes_done = int(state.strikes)
        best = metadata.get("best_eval_success", -1.0)
        total = config.num_chunks * config.strikes_per_chunk
        progress = tqdm(
            total=total,
            initial=min(strikes_done, total),
            unit="strike",
            unit_scale=True,
            disable=args.no_progress,
            file=sys.stderr,
        )
        training_rates = []
        first = True
        chunk_start_wall = wall()
        pending = trainer.run_chunk(state) if strikes_done < config.total_strikes else None
        while pending is not None:
            new_state, metrics = pending
            metrics = jax.device_get(metrics)
            chunk_end_wall = wall()
            if diverged(metrics):
                kept = (
                    f"{paths['checkpoint']} holds the last finite state ({int(state.strikes)} strikes)"
                    if paths["checkpoint"].exists()
                    else "no checkpoint was written"
                )
                raise TrainingStopped(
                    f"training diverged in chunk {int(metrics['chunk'])}: the loss or the network went non-finite "
                    f"(NaN or infinity); nothing of that chunk was saved and {kept}; a lower --learning-rate may help"
                )
            # Dispatch the next chunk before the host work, so that the device stays busy.
            pending = trainer.run_chunk(new_state) if metrics["strikes"] < config.total_strikes else None
            begin_output()
            chunk_s = chunk_end_wall - chunk_start_wall
            record = chunk_record(
                metrics,
                wall_s=chunk_end_wall,
                chunk_s=chunk_s,
                strikes_per_s=config.strikes_per_chunk / chunk_s,
                eval_policy_strikes=int(state.strikes),
                eval_policy_wall_s=chunk_start_wall,
            )
            if first:
                record.update(init_s=init_s, compile_s=compile_s)
                first = False
            training_rates.append(record["strikes_per_s"])
            if record["eval_success"] > best:
                best = record["eval_success"]
                metadata["best_eval_success"] = best
                checkpoint_lib.save_policy(
                    paths["policy"],
                    agent,
                    trainer.policy_variables(state),
                    config.to_dict(),
                    {"eval_success": best, "strikes": record["eval_policy_strikes"], "seed": metadata["seed"]},
                )
            state = new_state
            save(state)
            training_log.append_record(paths["metrics"], record)
            records.append(record)
            training_log.plot_learning_curve(records, paths["curve"], agent, PAPER_BUDGET_STRIKES[agent])
            progress.update(config.strikes_per_chunk)
            progress.set_postfix(progress_text(record))
            if args.no_progress:
                print(json.dumps({k: record[k] for k in ("chunk", "strikes", "wall_s", "eval_success")}), file=sys.stderr)
            chunk_start_wall = chunk_end_wall
        progress.close()
    except jax.errors.JaxRuntimeError as error:
        if "RESOURCE_EXHAUSTED" not in str(error):
            raise
        raise TrainingStopped(
            f"out of memory: {str(error).splitlines()[0]}; a smaller --num-envs or --buffer-size needs less"
        ) from None
    except KeyboardInterrupt:
        if state is not None:
            save(state)
            print(f"\ninterrupted: checkpoint of {int(state.strikes)} strikes in {paths['checkpoint']}", file=sys.stderr)
        return EXIT_INTERRUPTED

    summary = {
        "agent": agent,
        "strikes": int(state.strikes),
        "wall_s": round(wall(), 1),
        "best_eval_success": metadata.get("best_eval_success"),
        "last_eval_success": records[-1]["eval_success"] if records else None,
    }
    if training_rates:
        summary["training_strikes_per_s"] = round(statistics.median(training_rates), 1)
    if args.measure_rollout and training_rates:
        summary["throughput"] = measure_rollout(trainer, state, training_rates, paths["throughput"])
    print(json.dumps(summary), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
