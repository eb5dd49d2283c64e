"""The host loop of a training run: everything around the pure training functions of
``mjx_strike.agent.train``.

:func:`prepare_run` checks a run before anything is written (settings, seed, the output directory,
which it locks against other runs, the checkpoint to resume, the memory) and raises
:class:`UsageError` for an impossible one. :func:`run_training` then runs the chunks, dispatching
each before the host work of the last one, tracks the best evaluated policy, writes a checkpoint
after every chunk and on Ctrl-C, the metrics file, the learning curve and the config, and calls
``progress_fn(strikes, record)`` after every chunk; it raises :class:`TrainingStopped` when the run
diverges or runs out of memory.

Files of a run, in its output directory:

  metrics.jsonl         one JSON record per chunk (strikes, wall-clock, loss, epsilon, evaluation)
  learning_curve.png    evaluation success against strikes and against wall-clock
  checkpoint/           the whole training state (orbax), after every chunk and on Ctrl-C
  policy.msgpack        the network of the chunk with the best ``select_metric`` so far (ties go to
                        the better success), small enough to ship
  snapshots/            with ``keep_snapshots``, every evaluated network (``snapshot_path``)
  config.json           the training settings
  throughput.json       with ``measure_rollout``: training against rollout-only strikes/s
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax

from mjx_strike import files, flags, serialization
from mjx_strike.agent import checkpoint as checkpoint_lib
from mjx_strike.agent import processes, training_log
from mjx_strike.agent.config import DQN, PAPER_BUDGET_STRIKES, TrainConfig, default_config
from mjx_strike.agent.train import TrainerState, TrainFunctions, checkpoint_tree, make_train, policy_variables
from mjx_strike.resources import gigabytes, host_available_bytes

# Seeds are 32-bit: jax.random.PRNGKey folds larger ones onto these.
SEED_LIMIT = 2**32
LOCK_NAME = "train.lock"
OUTPUT_NAMES = {
    "checkpoint": "checkpoint",
    "policy": "policy.msgpack",
    "metrics": "metrics.jsonl",
    "curve": "learning_curve.png",
    "config": "config.json",
    "throughput": "throughput.json",
    "snapshots": "snapshots",
}


class UsageError(Exception):
    """An impossible setting: nothing is written."""


class TrainingStopped(Exception):
    """Training cannot go on (it diverged, or ran out of memory); what was checkpointed before
    stays."""


@dataclasses.dataclass(frozen=True)
class TrainingRun:
    """A checked training run, with its output directory locked (see :func:`prepare_run`)."""

    config: TrainConfig
    seed: int
    paths: dict  # {name of OUTPUT_NAMES or "out": Path}
    resumed: checkpoint_lib.Checkpoint | None
    fns: TrainFunctions


@dataclasses.dataclass(frozen=True)
class TrainingResult:
    state: TrainerState | None  # None when interrupted before the first state existed
    records: list  # every chunk record of the run, earlier runs of a resumed one included
    summary: dict
    interrupted: bool  # stopped by Ctrl-C, checkpointed


def output_paths(out: Path) -> dict:
    return {"out": out, **{name: out / file_name for name, file_name in OUTPUT_NAMES.items()}}


def snapshot_path(directory: Path, strikes: int) -> Path:
    """Where ``keep_snapshots`` writes the network evaluated after ``strikes`` training strikes
    (``directory`` is created if missing)."""
    directory.mkdir(exist_ok=True)
    return directory / f"strikes_{strikes:09d}.msgpack"


def claim_output(out: Path, run_scope: contextlib.ExitStack) -> None:
    """Create ``out`` if missing and lock it against other runs until ``run_scope`` closes; the
    directories created here are removed again then if the run left nothing in them."""
    created = [directory for directory in (out, *out.parents) if not directory.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        run_scope.callback(files.remove_directories, created)
        run_scope.enter_context(files.exclusive_lock(out / LOCK_NAME))
    except files.LockHeld as held:
        raise UsageError(
            f"--out {out} is in use by another training run (process {held.pid if held.pid is not None else 'unknown'})"
        ) from None
    except OSError as error:
        raise UsageError(f"--out {out} cannot be written: {error.strerror}") from None


def prepare_run(
    out,
    run_scope: contextlib.ExitStack,
    *,
    agent: str | None = None,
    seed: int | None = None,
    resume: bool = False,
    devices: int | None = None,
    settings: dict | None = None,
) -> TrainingRun:
    """Everything checked before training starts, with ``out`` locked until ``run_scope`` closes.
    ``settings`` ({field path of ``TrainConfig``, dotted through the configs it holds: value})
    change the defaults of ``agent`` or, on ``resume``, the checkpoint's config; a resumed run
    notes in ``notes`` the settings it changes. UsageError naming the first problem."""
    out = Path(out)
    paths = output_paths(out)
    if seed is not None and not 0 <= seed < SEED_LIMIT:
        raise UsageError(f"--seed must be in [0, {SEED_LIMIT - 1}], got {seed}")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    # Locked before the checkpoint is read: another run may be writing it. The other processes of
    # a run of several write only their shards of the checkpoint, into the directory process 0 holds.
    if processes.is_main_process():
        claim_output(out, run_scope)
    resumed = None
    if resume:
        try:
            resumed = checkpoint_lib.read_checkpoint(paths["checkpoint"])
        except checkpoint_lib.CheckpointError as error:
            raise UsageError(f"cannot resume: {error}") from None
        where = paths["checkpoint"]
        if seed is not None and seed != resumed.metadata.get("seed"):
            raise UsageError(
                f"cannot resume: {where} was trained with seed {resumed.metadata.get('seed')}, not --seed {seed}"
            )
        if agent is not None and agent != resumed.agent:
            raise UsageError(f"cannot resume: {where} is a checkpoint of the {resumed.agent!r} agent, not of {agent!r}")
        try:
            base = TrainConfig.from_dict(resumed.config)
        except serialization.DecodeError as error:
            raise UsageError(f"cannot resume: {where}: unreadable config ({error})") from None
        # The replay shards are laid out per device: another count would mix them up.
        if devices is not None and devices != base.devices:
            raise UsageError(f"cannot resume: {where} was trained on {base.devices} devices, not --devices {devices}")
        if (settings or {}).get("algorithm", base.algorithm) != base.algorithm:
            raise UsageError(
                f"cannot resume: {where} was trained by {base.algorithm}, not --algorithm {settings['algorithm']}"
            )
        seed = resumed.metadata.get("seed", 0)
    else:
        earlier = (paths["checkpoint"], checkpoint_lib.legacy_checkpoint(paths["checkpoint"]))
        existing = [path for path in earlier if path.exists()]
        if existing:
            raise UsageError(
                f"{out} already holds a training run ({existing[0].name}): pass --resume to continue "
                "it, or choose another --out"
            )
        algorithm = (settings or {}).get("algorithm", DQN)
        base = dataclasses.replace(default_config(agent or "lowlevel", algorithm), devices=jax.device_count())
        seed = 0 if seed is None else seed
    values = dict(settings or {})
    if devices is not None:
        values["devices"] = devices
    config = flags.replaced(base, values)
    try:
        flags.check(config, by_flag=True)
        config.validate()
    except ValueError as error:
        raise UsageError(str(error)) from None
    # The strikes the checkpoint holds are counted in its own chunks, whatever the new settings.
    trained = None if resumed is None else resumed.step * base.strikes_per_chunk
    if trained is not None and trained >= config.total_strikes:
        changed = [flags.flag_of(TrainConfig, path) for path in values if path not in ("total_strikes", "devices")]
        if changed:
            raise UsageError(
                f"cannot resume: {resumed.path} has trained all its {trained} strikes "
                f"(--total-strikes {config.total_strikes}), so {', '.join(changed)} would change nothing: pass a "
                "larger --total-strikes to train on"
            )
    available = jax.device_count()
    if config.devices > available:
        raise UsageError(
            f"--devices {config.devices}: only {available} {'device is' if available == 1 else 'devices are'} available"
        )
    if jax.process_count() > 1 and config.devices != available:
        raise UsageError(
            f"--devices {config.devices}: a run of {jax.process_count()} processes trains on all their {available} "
            "devices"
        )
    fns = make_train(config)
    if resumed is not None:
        differences = checkpoint_lib.shape_differences(resumed.shapes, checkpoint_tree(fns.state_shapes))
        if differences:
            raise UsageError(
                f"cannot resume: {resumed.path} does not fit these settings (another --num-envs or "
                f"--buffer-size?): {checkpoint_lib.describe_differences(differences)}"
            )
    check_state_fits_memory(config, fns.state_shapes)
    return TrainingRun(config=config, seed=seed, paths=paths, resumed=resumed, fns=fns)


def restore_state(state: TrainerState, checkpoint: checkpoint_lib.Checkpoint) -> TrainerState:
    """``state`` (from ``init``) with the checkpointed fields read from ``checkpoint``, laid out
    as ``state``'s; CheckpointError naming the directory when they do not fit or are damaged."""
    return state.replace(**checkpoint_lib.restore_checkpoint(checkpoint, checkpoint_tree(state)))


def available_memory(devices) -> tuple[int, str] | None:
    """(bytes free for new arrays, where) on ``devices``: the host's available memory for CPU
    devices, which share it; the allocators' headroom summed over accelerators; None where an
    accelerator does not report it."""
    if devices[0].platform == "cpu":
        available = host_available_bytes()
        return None if available is None else (available, "the host")
    free = 0
    for device in devices:
        stats = device.memory_stats() or {}
        if "bytes_limit" not in stats:
            return None
        free += stats["bytes_limit"] - stats.get("bytes_in_use", 0)
    return free, f"{len(devices)} x {devices[0].device_kind}"


def local_training_devices(config: TrainConfig) -> list:
    """The devices of this process among the ``config.devices`` the run trains on."""
    return [device for device in jax.devices()[: config.devices] if device.process_index == jax.process_index()]


def check_state_fits_memory(config: TrainConfig, shapes) -> None:
    """Refuse a training state that cannot fit: a chunk holds its input and its output state at
    once (nothing is donated), so twice the state is a lower bound of what training needs."""
    local = local_training_devices(config)
    available = available_memory(local)
    if available is None:
        return
    free, where = available
    # This process holds its devices' share (the environments and replay shards are split evenly).
    whole_state = sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(shapes))
    state_bytes = whole_state * len(local) // config.devices
    if 2 * state_bytes > free:
        raise UsageError(
            f"--num-envs {config.num_envs} with --buffer-size {config.buffer_size} needs at least "
            f"{gigabytes(2 * state_bytes)} (the training state, {gigabytes(state_bytes)}, twice while a chunk runs), "
            f"but {where} has {gigabytes(free)} available: lower --num-envs or --buffer-size"
        )


def check_chunk_fits_memory(config: TrainConfig, compiled_chunk) -> None:
    """Refuse, before it runs, a compiled chunk whose working memory (its output state and XLA's
    temporary buffers, on each device) cannot fit beside the state already allocated."""
    local = local_training_devices(config)
    available = available_memory(local)
    if available is None:
        return
    free, where = available
    analysis = compiled_chunk.memory_analysis()
    per_device = analysis.output_size_in_bytes + analysis.temp_size_in_bytes - analysis.alias_size_in_bytes
    needed = per_device * len(local)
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


# The rates of the CPU estimate: seconds of MJX-JAX training on a 2-core x86-64 CPU per strike of
# one environment, acting included, and per gradient step of a 256-transition batch (the global
# agent's CNN reads 224 x 224 height maps, hence its slow steps).
CPU_SECONDS_PER_ENV_STRIKE = {"lowlevel": 4.6e-3, "global": 0.08}
CPU_SECONDS_PER_GRADIENT_STEP = {"lowlevel": 2e-3, "global": 9.8}
# A CPU run estimated to take longer than this is announced at its start.
LONG_CPU_RUN_S = 1800.0


def cpu_seconds_estimate(config: TrainConfig, strikes_done: int = 0) -> float:
    """Roughly how long the rest of ``config``'s run takes on a 2-core CPU (see the constants
    above; a faster CPU takes less): its environment strikes, the evaluation episodes stepped
    beside them, and its gradient steps."""
    chunks = max(0, config.num_chunks - strikes_done // config.strikes_per_chunk)
    iterations = chunks * config.iterations_per_chunk
    env_strikes = iterations * config.strikes_per_iteration * (config.num_envs + config.eval_episodes)
    gradient_steps = iterations * config.updates_per_iteration * config.samples_per_update / 256
    return (
        env_strikes * CPU_SECONDS_PER_ENV_STRIKE[config.agent]
        + gradient_steps * CPU_SECONDS_PER_GRADIENT_STEP[config.agent]
    ) / config.devices


def hours_and_minutes(seconds: float) -> str:
    minutes = round(seconds / 60)
    return f"{minutes // 60} h {minutes % 60:02d} min" if minutes >= 60 else f"{minutes} min"


def cpu_time_note(config: TrainConfig, strikes_done: int = 0) -> str | None:
    """A warning, on a CPU, for a run estimated to take more than half an hour."""
    if jax.devices()[0].platform != "cpu":
        return None
    estimate = cpu_seconds_estimate(config, strikes_done)
    if estimate <= LONG_CPU_RUN_S:
        return None
    return (
        f"note: this runs on the CPU and will take about {hours_and_minutes(estimate)} on 2 cores "
        f"({config.num_envs} environments, {config.total_strikes} strikes); a GPU trains it in minutes, "
        "and fewer environments or strikes shorten it (the README's quick start trains the paper's "
        "low-level budget in minutes)"
    )


def integrator_note(config: TrainConfig) -> str | None:
    """A note for MuJoCo Warp under implicitfast, where struck boxes can blow up: Euler all but
    removes that and learns as well (docs/experiments.md)."""
    if config.env.impl != "warp" or config.env.integrator != "implicitfast":
        return None
    return (
        "note: under --impl warp with the twin's implicitfast integrator a few struck boxes in a thousand blow up "
        "(left out of training); --integrator euler all but removes that and learns as well (docs/gpu.md)"
    )


def diverged(metrics) -> bool:
    """Whether a chunk left NaN or infinity in the networks or the optimiser, or made updates with
    a non-finite loss (a chunk without updates reports a NaN loss by design)."""
    return not metrics["learner_finite"] or (metrics["learning_iterations"] > 0 and not math.isfinite(metrics["loss"]))


def chunk_record(metrics, **extra) -> dict:
    record = {name: training_log.json_number(value.item()) for name, value in metrics.items()}
    record.update(extra)
    return record


def measure_rollout(fns: TrainFunctions, state: TrainerState, training_rates, path, provenance=None) -> dict:
    """Time rollout-only chunks (acting and physics, no learning, no evaluation environments) at
    the training batch size, compare with the training chunks' strikes/s and write the result to
    ``path``."""
    compiled = jax.jit(fns.rollout_chunk).lower(state).compile()
    jax.block_until_ready(compiled(state))  # the first run also warms the device
    config = fns.config
    strikes = config.num_envs * config.iterations_per_chunk * config.strikes_per_iteration
    start = time.perf_counter()
    jax.block_until_ready(compiled(state))
    rollout_rate = strikes / (time.perf_counter() - start)
    training_rate = statistics.median(training_rates)
    result = {
        "device": jax.devices()[0].device_kind,
        "agent": config.agent,
        "num_envs": config.num_envs,
        "algorithm": config.algorithm,
        "gradient_steps_per_iteration": config.updates_per_iteration,
        "samples_per_gradient_step": config.samples_per_update,
        "training_strikes_per_s": training_rate,
        "rollout_only_strikes_per_s": rollout_rate,
        "ratio": training_rate / rollout_rate,
        "provenance": provenance,
    }
    if processes.is_main_process():
        files.write_json(path, result)
    return result


def log(message: str) -> None:
    """A line on standard error, from process 0 alone where several train together."""
    if processes.is_main_process():
        print(message, file=sys.stderr)


class RunOutputs:
    """The files of a training run (module docstring), written as its chunks finish. ``config.json``
    and a fresh run's metrics file wait for the first chunk or checkpoint, so that a run failing at
    its start leaves nothing behind. Every policy file's metadata holds the run's provenance. Where
    several processes train together, process 0 writes every file and the others only their shards
    of the checkpoint."""

    def __init__(self, run: TrainingRun, metadata: dict, provenance: dict, keep_snapshots: bool, wall):
        self.run, self.metadata, self.provenance, self.keep_snapshots, self.wall = (
            run, metadata, provenance, keep_snapshots, wall)
        self.paths = run.paths
        self.writes_files = processes.is_main_process()
        self.begun = False
        # Checkpoints from before select_metric kept only the best success.
        self.best = tuple(metadata.get("best_score", (metadata.get("best_eval_success", -1.0),) * 2))

    def begin(self) -> None:
        if self.begun or not self.writes_files:
            return
        run = self.run
        files.write_json(self.paths["config"], {"agent": run.config.agent, "seed": self.metadata["seed"],
                                                "config": run.config.to_dict(), "processes": jax.process_count(),
                                                "provenance": self.provenance})
        if run.resumed is None:
            with files.atomic_path(self.paths["metrics"]) as temporary:
                temporary.write_text("")
        self.begun = True

    def checkpoint(self, state: TrainerState) -> None:
        self.begin()
        self.metadata["wall_s"] = self.wall()
        config = self.run.config
        checkpoint_lib.save_checkpoint(self.paths["checkpoint"], int(state.chunk), config.agent, config.to_dict(),
                                       checkpoint_tree(state), self.metadata)

    def chunk(self, record: dict, evaluated: TrainerState, records: list) -> None:
        """A chunk's record (``records`` holds every one so far) and the network it evaluated
        (``evaluated``'s, the state the chunk started from): the snapshot where kept, the policy
        file where it is the best so far, the metrics file and the curve. Every process keeps the
        best score, which the checkpoint's metadata holds."""
        config = self.run.config
        metric = config.select_metric
        score = (record[metric], record["eval_success"])
        best_so_far = score > self.best
        if best_so_far:
            self.best = score
            self.metadata["best_score"] = list(score)
            self.metadata["best_eval_success"] = record["eval_success"]
        if not self.writes_files:
            return
        self.begin()
        metadata = {metric: record[metric], "select_metric": metric, "eval_success": record["eval_success"],
                    "strikes": record["eval_policy_strikes"], "seed": self.metadata["seed"],
                    "provenance": self.provenance}
        variables = policy_variables(evaluated)
        if self.keep_snapshots:
            path = snapshot_path(self.paths["snapshots"], record["eval_policy_strikes"])
            checkpoint_lib.save_policy(path, config.agent, variables, config.to_dict(), metadata)
        if best_so_far:
            checkpoint_lib.save_policy(self.paths["policy"], config.agent, variables, config.to_dict(), metadata)
        training_log.write_records(self.paths["metrics"], records)
        training_log.plot_learning_curve(records, self.paths["curve"], config.agent, PAPER_BUDGET_STRIKES[config.agent])


def _stop_diverged(metrics, state: TrainerState, paths) -> TrainingStopped:
    kept = (
        f"{paths['checkpoint']} holds the last finite state ({int(state.strikes)} strikes)"
        if paths["checkpoint"].exists()
        else "no checkpoint was written"
    )
    return TrainingStopped(
        f"training diverged in chunk {int(metrics['chunk'])}: the loss or the network went non-finite "
        f"(NaN or infinity); nothing of that chunk was saved and {kept}; a lower --learning-rate may help"
    )


def run_training(
    run: TrainingRun,
    progress_fn: Callable[[int, dict], None] | None = None,
    measure_rollout_after: bool = False,
    started_at: float | None = None,
    keep_snapshots: bool = False,
    command: str = "",
) -> TrainingResult:
    """Train ``run`` to its strike budget (see the module docstring); ``started_at`` is the
    ``time.perf_counter()`` that wall-clock counts from (default now); ``keep_snapshots`` writes
    every evaluated network, not only the best; ``command`` is recorded in the outputs'
    provenance. Ctrl-C checkpoints the last finished chunk and returns with ``interrupted`` set."""
    from mjx_strike import provenance as provenance_lib

    config, paths, fns, resumed = run.config, run.paths, run.fns, run.resumed
    process_start = time.perf_counter() if started_at is None else started_at
    metadata = dict(resumed.metadata) if resumed else {"seed": run.seed}
    wall_offset = metadata.get("wall_s", 0.0)

    def wall() -> float:
        return wall_offset + time.perf_counter() - process_start

    provenance = serialization.to_json(provenance_lib.stamp(command))
    outputs = RunOutputs(run, metadata, provenance, keep_snapshots, wall)
    strikes_done = resumed.step * config.strikes_per_chunk if resumed else 0
    # A chunk's record is written before its checkpoint, so a record beyond the checkpoint is one
    # that an interrupt cut off from it: dropped here, and its chunk runs again.
    records = []
    if resumed:
        records = [r for r in training_log.read_records(paths["metrics"]) if r["strikes"] <= strikes_done]
    log(
        f"{config.agent} agent on {config.devices} x {jax.devices()[0].device_kind}: {config.num_envs} environments, "
        f"{config.strikes_per_chunk} strikes per chunk, up to {config.total_strikes} strikes -> {paths['out']}"
    )
    for note in (strike_budget_note(config), cpu_time_note(config, strikes_done), integrator_note(config)):
        if note:
            log(note)

    state = None
    training_rates = []
    try:
        started = time.perf_counter()
        state = fns.init(jax.random.PRNGKey(metadata["seed"]))
        if resumed is not None:
            try:
                state = restore_state(state, resumed)
            except checkpoint_lib.CheckpointError as error:
                raise UsageError(f"cannot resume: {error}") from None
        jax.block_until_ready(state)
        init_s = time.perf_counter() - started
        started = time.perf_counter()
        # Compiled ahead, for its time and memory estimate; the jitted calls below reuse it.
        compiled_chunk = fns.run_chunk.lower(state).compile()
        compile_s = time.perf_counter() - started
        check_chunk_fits_memory(config, compiled_chunk)
        chunk_start_wall = wall()
        pending = fns.run_chunk(state) if int(state.strikes) < config.total_strikes else None
        while pending is not None:
            new_state, metrics = pending
            metrics = jax.device_get(metrics)
            chunk_end_wall = wall()
            if diverged(metrics):
                raise _stop_diverged(metrics, state, paths)
            # Dispatch the next chunk before the host work, so that the device stays busy.
            pending = fns.run_chunk(new_state) if metrics["strikes"] < config.total_strikes else None
            chunk_s = chunk_end_wall - chunk_start_wall
            record = chunk_record(
                metrics,
                wall_s=chunk_end_wall,
                chunk_s=chunk_s,
                strikes_per_s=config.strikes_per_chunk / chunk_s,
                eval_policy_strikes=int(state.strikes),
                eval_policy_wall_s=chunk_start_wall,
            )
            if not training_rates:
                record.update(init_s=init_s, compile_s=compile_s)
            training_rates.append(record["strikes_per_s"])
            records.append(record)
            outputs.chunk(record, state, records)
            state = new_state
            outputs.checkpoint(state)
            if progress_fn is not None:
                progress_fn(record["strikes"], record)
            chunk_start_wall = chunk_end_wall
    except jax.errors.JaxRuntimeError as error:
        if "RESOURCE_EXHAUSTED" not in str(error):
            raise
        raise TrainingStopped(
            f"out of memory: {str(error).splitlines()[0]}; a smaller --num-envs or --buffer-size needs less"
        ) from None
    except KeyboardInterrupt:
        if state is not None:
            outputs.checkpoint(state)
            log(f"\ninterrupted: checkpoint of {int(state.strikes)} strikes in {paths['checkpoint']}")
        return TrainingResult(state=state, records=records, summary={}, interrupted=True)

    summary = {
        "agent": config.agent,
        "strikes": int(state.strikes),
        "wall_s": round(wall(), 1),
        "select_metric": config.select_metric,
        "best_eval_success": metadata.get("best_eval_success"),
        "last_eval_success": records[-1]["eval_success"] if records else None,
    }
    if training_rates:
        summary["training_strikes_per_s"] = round(statistics.median(training_rates), 1)
    if measure_rollout_after and training_rates:
        summary["throughput"] = measure_rollout(fns, state, training_rates, paths["throughput"], provenance)
    return TrainingResult(state=state, records=records, summary=summary, interrupted=False)
