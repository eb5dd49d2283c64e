"""Provenance: the commit of a checkout (or the one a copy is told it came from), the paths a results
file records, and input files by their SHA-256 with a policy's training metadata."""

import hashlib
import subprocess
from pathlib import Path

from mjx_strike import provenance

ROOT = Path(__file__).resolve().parent.parent


def test_the_commit_is_the_checkouts_and_a_copy_names_its_own(tmp_path, monkeypatch):
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    monkeypatch.delenv(provenance.SOURCE_COMMIT_VARIABLE, raising=False)
    commit, dirty = provenance.git_state(ROOT / "mjx_strike")
    assert commit == head and dirty in (True, False)
    # A copy of the files alone (no .git above it) says nothing, unless told where it came from.
    assert provenance.git_state(tmp_path) == (None, None)
    monkeypatch.setenv(provenance.SOURCE_COMMIT_VARIABLE, head)
    monkeypatch.setenv(provenance.SOURCE_STATE_VARIABLE, "clean")
    assert provenance.git_state(tmp_path) == (head, False)
    monkeypatch.setenv(provenance.SOURCE_STATE_VARIABLE, "dirty")
    assert provenance.git_state(tmp_path) == (head, True)
    # Told, a copy inside a checkout of its own (a stale .git where the files were sent) names the
    # source it was told of, not that checkout's commit.
    monkeypatch.setenv(provenance.SOURCE_COMMIT_VARIABLE, "0" * 40)
    assert provenance.git_state(ROOT / "mjx_strike") == ("0" * 40, True)


def test_inputs_are_named_by_their_sha256_and_shown_without_the_machines_paths(tmp_path, monkeypatch):
    shipped = ROOT / "mjx_strike" / "checkpoints" / "lowlevel.msgpack"
    item = provenance.policy_input("lowlevel policy", shipped)
    assert item.sha256 == hashlib.sha256(shipped.read_bytes()).hexdigest() and item.bytes == shipped.stat().st_size
    assert item.path == "mjx_strike/checkpoints/lowlevel.msgpack" and item.training["strikes"] == 30720
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "s.json").write_text("{}")
    assert provenance.input_file("scenes", Path("runs/s.json")).path == "runs/s.json"
    assert provenance.shown_path(tmp_path / "runs" / "s.json") == "runs/s.json"
    stamp = provenance.stamp("python evaluate.py --scenes 1")
    assert stamp.machine.versions["mjx_strike"] and stamp.machine.cpu_count >= 1 and stamp.created_at


def test_a_results_file_names_the_checkout_its_run_began_from(tmp_path, monkeypatch):
    """The checkout may change while episodes run (a commit, an edit): the file names the code
    that ran them, taken at the start, not the checkout it was written from."""
    from mjx_strike import evaluate
    from mjx_strike.evaluation import records, runner

    checkout = {"state": ("a" * 40, False)}
    monkeypatch.setattr(provenance, "git_state", lambda *args: checkout["state"])
    run_episodes = runner.evaluate

    def committed_meanwhile(*args, **kwargs):
        results = run_episodes(*args, **kwargs)
        checkout["state"] = ("b" * 40, True)
        return results

    monkeypatch.setattr(runner, "evaluate", committed_meanwhile)
    out = tmp_path / "r.json"
    argv = ["--scenes", "1", "--replicas", "1", "--frameworks", "astar_lowlevel", "--policy", "scripted",
            "--workers", "1", "--no-progress", "--json", str(out)]
    assert evaluate.main(argv) == 0
    written = records.load_results(out).provenance
    assert (written.commit, written.dirty) == ("a" * 40, False)
