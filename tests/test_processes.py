"""Training over several processes: the group a process joins, and real runs of ``train.py`` as
two local processes of two CPU devices each, JAX's distributed runtime between them (its gloo
collectives standing in for the network between hosts), against one process of four devices.

The runs are few: the one-process run beside the two-process run's start, then that run resumed
and one of its processes killed once process 0 has reported the last chunk. Process 0 of each
launch reads its programs back from the tests' compilation cache where an earlier launch wrote
them; process 1 compiles its own at every launch (JAX caches process 0's programs only).
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import TRAIN_SCRIPT

from mjx_strike.agent import checkpoint, processes

# The sharded test's tiny low-level run: 4 environments, 12 strikes a chunk.
TINY_FLAGS = [
    "--agent", "lowlevel", "--num-envs", "4", "--gradient-steps", "2", "--strikes-per-iteration", "1",
    "--chunk-iterations", "3", "--buffer-size", "64", "--learning-starts", "8", "--eval-episodes", "4",
    "--max-strikes", "3", "--batch-size", "8", "--epsilon-decay-strikes", "16", "--no-progress", "--keep-snapshots",
]
STRIKES_PER_CHUNK = 12
# The uninterrupted run's chunks; the two-process run resumes after all but the last.
CHUNKS = 3
# Seconds a process may stop answering before the others end (and the wait for all to join).
PROCESS_TIMEOUT_S = 10
# How soon after the kill the other process must have ended.
ENDS_WITHIN_S = 6 * PROCESS_TIMEOUT_S
RUN_TIMEOUT_S = 600


# ------------------------------------------------------------------------------- the group
def test_a_group_comes_from_the_flags_or_the_schedulers_variables():
    assert processes.resolve_group(environ={}) is None
    assert processes.resolve_group(num_processes=1, environ={}) is None
    group = processes.resolve_group("node0:1234", 2, 1, environ={"SLURM_NTASKS": "8", "SLURM_PROCID": "5"})
    assert group == processes.ProcessGroup(num_processes=2, process_id=1, coordinator="node0:1234")
    slurm = {"SLURM_NTASKS": "4", "SLURM_PROCID": "3", "SLURM_STEP_NODELIST": "node[0-3]"}
    assert processes.resolve_group(environ=slurm) == processes.ProcessGroup(4, 3, None)
    jax_variables = {"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "0", "JAX_COORDINATOR_ADDRESS": "10.0.0.1:9000",
                     "SLURM_NTASKS": "16"}
    assert processes.resolve_group(environ=jax_variables) == processes.ProcessGroup(2, 0, "10.0.0.1:9000")
    # A single SLURM task is a run of one process.
    assert processes.resolve_group(environ={"SLURM_NTASKS": "1", "SLURM_PROCID": "0"}) is None
    assert processes.resolve_group("h:1", 2, 0, 7, environ={}).timeout_s == 7


@pytest.mark.parametrize(
    "arguments, environ, message",
    [
        ((None, 2, None), {}, "--num-processes 2 needs --process-id (or JAX_PROCESS_ID or SLURM_PROCID)"),
        ((None, 2, 0), {}, "2 processes need --coordinator HOST:PORT (or JAX_COORDINATOR_ADDRESS)"),
        (("h:1", 2, 2), {}, "--process-id 2 must be below the 2 processes (--num-processes)"),
        (("h:1", 0, 0), {}, "--num-processes must be at least 1, got 0"),
        (("h:1", 2, -1), {}, "--process-id must be at least 0, got -1"),
        (("h", 2, 0), {}, "--coordinator must be HOST:PORT (a port in 1-65535), got 'h'"),
        (("h:0", 2, 0), {}, "--coordinator must be HOST:PORT (a port in 1-65535), got 'h:0'"),
        ((None, None, 1), {}, "--process-id needs --num-processes (or JAX_NUM_PROCESSES or SLURM_NTASKS)"),
        ((None, None, None), {"SLURM_NTASKS": "two"}, "SLURM_NTASKS must be an integer, got 'two'"),
        ((None, None, None), {"SLURM_NTASKS": "2", "SLURM_PROCID": "2", "SLURM_STEP_NODELIST": "n[0-1]"},
         "SLURM_PROCID 2 must be below the 2 processes (SLURM_NTASKS)"),
    ],
)
def test_an_impossible_group_is_named(arguments, environ, message):
    with pytest.raises(processes.GroupError) as error:
        processes.resolve_group(*arguments, environ=environ)
    assert str(error.value).startswith(message), str(error.value)


def test_cli_refuses_an_impossible_group_before_anything_is_written(tmp_path, capsys):
    from mjx_strike import train as cli

    out = tmp_path / "run"
    assert cli.main([*TINY_FLAGS, "--num-processes", "2", "--process-id", "0", "--out", str(out)]) == 2
    assert "2 processes need --coordinator HOST:PORT" in capsys.readouterr().err
    assert cli.main([*TINY_FLAGS, "--process-timeout", "5", "--out", str(out)]) == 2
    assert "--process-timeout applies to a run of several processes" in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------------------------- the runs
def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def cpu_environment(devices: int) -> dict:
    return {**os.environ, "JAX_PLATFORMS": "cpu", "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}"}


def start_group(out: Path, strikes: int, *extra: str, logs: Path) -> list[subprocess.Popen]:
    """Two processes of two CPU devices each training into ``out``; their stderr into ``logs``."""
    address = f"127.0.0.1:{free_port()}"
    started = []
    for process_id in range(2):
        log = open(logs / f"process{process_id}.log", "w")
        command = [sys.executable, TRAIN_SCRIPT, *TINY_FLAGS, "--total-strikes", str(strikes), "--out", str(out),
                   "--coordinator", address, "--num-processes", "2", "--process-id", str(process_id),
                   "--process-timeout", str(PROCESS_TIMEOUT_S), *extra]
        started.append(subprocess.Popen(command, env=cpu_environment(2), stdout=log, stderr=subprocess.STDOUT))
    return started


def finish(started: list[subprocess.Popen], logs: Path) -> None:
    for process in started:
        process.wait(timeout=RUN_TIMEOUT_S)
    text = "\n".join((logs / f"process{i}.log").read_text() for i in range(len(started)))
    assert [process.returncode for process in started] == [0, 0], text[-4000:]


def snapshots(out: Path) -> dict[str, dict]:
    return {path.name: checkpoint.read_policy(path)["variables"]
            for path in sorted((out / "snapshots").glob("strikes_*.msgpack"))}


def leaves(variables: dict) -> list[np.ndarray]:
    import jax

    return [np.asarray(leaf) for leaf in jax.tree.leaves(variables)]


def checkpointed_chunks(directory: Path) -> int:
    """The chunks the newest complete step of the resume checkpoint ``directory`` holds (0: none)."""
    try:
        return checkpoint.read_checkpoint(directory).step
    except checkpoint.CheckpointError:
        return 0


def kill_one_after_chunk(started: list[subprocess.Popen], chunk: int, logs: Path) -> dict:
    """Kill process 1 of ``started`` once process 0 has reported ``chunk`` (train.py reports a chunk
    after its checkpoint is written), and wait for process 0 to end: its exit status, its log and
    the seconds it took after the kill (None: it had not ended ``ENDS_WITHIN_S`` after it)."""
    log = logs / "process0.log"
    try:
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while f'"chunk": {chunk},' not in log.read_text():
            assert time.monotonic() < deadline, f"chunk {chunk} was not reported"
            assert all(process.poll() is None for process in started), log.read_text()[-3000:]
            time.sleep(0.2)
        started[1].send_signal(signal.SIGKILL)
        killed_at = time.monotonic()
        try:
            started[0].wait(timeout=ENDS_WITHIN_S)
            ended_after = time.monotonic() - killed_at
        except subprocess.TimeoutExpired:
            ended_after = None
    finally:
        for process in started:
            if process.poll() is None:
                process.kill()
    return {"returncode": started[0].returncode, "ended_after": ended_after, "log": log.read_text()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One process of four devices trained ``CHUNKS`` chunks uninterrupted; beside it (both
    compile at once), two processes of two trained all but the last, then resumed to train on, and
    process 1 killed once the last is checkpointed: the chunks up to there are the uninterrupted
    run's, and the kill ends process 0."""
    root = tmp_path_factory.mktemp("processes")
    one, two, logs = root / "one_process", root / "two_processes", root / "logs"
    logs.mkdir()
    reference = subprocess.Popen(
        [sys.executable, TRAIN_SCRIPT, *TINY_FLAGS, "--total-strikes", str(CHUNKS * STRIKES_PER_CHUNK), "--out", str(one)],
        env=cpu_environment(4), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    try:
        finish(start_group(two, (CHUNKS - 1) * STRIKES_PER_CHUNK, logs=logs), logs)
        resumed = start_group(two, 10_000 * STRIKES_PER_CHUNK, "--resume", logs=logs)
        killed = kill_one_after_chunk(resumed, CHUNKS, logs)
        _, errors = reference.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if reference.poll() is None:
            reference.kill()
    assert reference.returncode == 0, errors[-4000:]
    return {"one": one, "two": two, "root": root, "killed": killed}


def records_of(run: Path) -> list[dict]:
    """The first ``CHUNKS`` records of the run's metrics (the two-process run trained on past them
    until it was killed)."""
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()][:CHUNKS]


def test_two_processes_train_what_one_process_of_as_many_devices_trains(runs):
    one, two = snapshots(runs["one"]), snapshots(runs["two"])
    # The networks evaluated at each chunk's start: the fresh one, after 1 chunk and after 2.
    assert len(one) == CHUNKS and set(one) <= set(two)
    for name in one:
        for a, b in zip(leaves(one[name]), leaves(two[name]), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6, err_msg=name)
    # Learning moved the parameters: equal networks are not equal only for never having trained.
    first, last = leaves(one[sorted(one)[0]]), leaves(one[sorted(one)[-1]])
    assert max(np.abs(a - b).max() for a, b in zip(first, last)) > 1e-4
    records = {name: records_of(runs[name]) for name in ("one", "two")}
    assert [r["strikes"] for r in records["two"]] == [STRIKES_PER_CHUNK * (i + 1) for i in range(CHUNKS)]
    for a, b in zip(records["one"], records["two"], strict=True):
        for key in ("episodes", "eval_success", "eval_strikes", "learning_iterations", "gradient_steps"):
            assert a[key] == b[key], key
        assert a["loss"] == pytest.approx(b["loss"], rel=1e-4)


def test_the_resumed_run_continues_from_the_shards_both_processes_wrote(runs):
    two = runs["two"]
    state = two / "checkpoint" / str(checkpointed_chunks(two / "checkpoint")) / "state"
    assert sorted(path.name for path in state.glob("ocdbt.process_*")) == ["ocdbt.process_0", "ocdbt.process_1"]
    # The last chunk came from a run that began there (a run's first record carries its compile
    # time): the resumed one, whose networks the other test holds to the uninterrupted run's.
    assert ["compile_s" in record for record in records_of(two)] == [True] + [False] * (CHUNKS - 2) + [True]
    config = json.loads((two / "config.json").read_text())
    assert config["processes"] == 2 and config["config"]["devices"] == 4


def test_only_process_zero_reports(runs):
    logs = runs["root"] / "logs"
    first, other = (logs / "process0.log").read_text(), (logs / "process1.log").read_text()
    assert f'"chunk": {CHUNKS},' in first and "lowlevel agent on 4 x cpu" in first
    assert '"chunk"' not in other and "lowlevel agent on" not in other


def test_a_killed_process_ends_the_other_instead_of_a_hang(runs):
    killed = runs["killed"]
    assert killed["ended_after"] is not None, f"process 0 still ran {ENDS_WITHIN_S} s after the kill"
    assert killed["returncode"] != 0
    assert "another task died" in killed["log"], killed["log"][-3000:]
