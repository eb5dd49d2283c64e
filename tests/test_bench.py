"""benchmarks/bench.py on the CPU: one small row, its file with its provenance and its table, and
an interrupted run resumed from its log (throughput itself is never asserted: these machines are
shared)."""

import contextlib
import importlib.util
import io
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).parents[1] / "benchmarks" / "bench.py"
ARGS = ["--impl", "jax", "--num-envs", "2", "--strikes", "1", "--cases", "lowlevel"]


def load_bench():
    spec = importlib.util.spec_from_file_location("bench", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


@pytest.fixture(scope="module")
def bench():
    return load_bench()


@pytest.fixture(scope="module")
def measured(bench, tmp_path_factory):
    """One row timed once for the module: the results file and the table printed."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert bench.main([*ARGS, "--vector-api", "--out", str(out)]) == 0
    return out, printed.getvalue().splitlines()


def test_a_row_is_written_with_its_provenance_and_solver_figures(measured):
    out, table = measured
    written = json.loads(out.read_text())
    provenance = written["provenance"]
    assert provenance["command"] == "python benchmarks/bench.py " + " ".join([*ARGS, "--vector-api", "--out", str(out)])
    assert provenance["commit"] and provenance["machine"]["cpu"] and provenance["machine"]["versions"]["mujoco-mjx"]
    assert written["settings"]["num_envs"] == [2] and written["device"]
    (row,) = written["results"]
    assert (row["impl"], row["case"], row["num_envs"], row["warp_graph_mode"]) == ("jax", "lowlevel", 2, None)
    assert row["strikes_per_s"] > 0 and row["raw_physics_steps_per_s"] > 0
    assert row["row_wall_s"] >= row["compile_s"] + row["rollout_s"] + row["vector_api_compile_s"]
    # The same batch through the Gymnasium vector API, beside the rollout it is compared with.
    assert row["vector_api_strikes_per_s"] > 0 and written["settings"]["vector_api"]
    assert row["vector_api_ratio_to_rollout"] == pytest.approx(row["vector_api_strikes_per_s"] / row["strikes_per_s"])
    # The struck box ends the strike resting on the table: its four corner contacts.
    assert row["active_contacts_per_env"] == 4.0
    assert row["solver_iterations_per_env"] is None
    assert table[-2].split()[:3] == ["impl", "case", "envs"]
    assert table[-1].split()[:3] == ["jax", "lowlevel", "2"]
    assert not (out.parent / "bench.rows.jsonl").exists()  # the log goes with a finished run


def test_an_interrupted_run_keeps_its_rows_and_resumes_the_rest(bench, measured, tmp_path, capsys, monkeypatch):
    out = tmp_path / "bench.json"
    args = [*ARGS[:3], "2", "3", *ARGS[4:], "--out", str(out)]
    row = json.loads(measured[0].read_text())["results"][0]
    timed = []

    def interrupt_at_the_second(impl, case, num_envs, *rest):
        timed.append(num_envs)
        if len(timed) == 2:
            raise KeyboardInterrupt
        return {**row, "num_envs": num_envs}

    monkeypatch.setattr(bench, "bench_one", interrupt_at_the_second)
    assert bench.main(args) == 130
    assert "1 rows kept" in capsys.readouterr().err
    assert [r["num_envs"] for r in json.loads(out.read_text())["results"]] == [2]
    # The same command again would throw the row away: refused, naming --resume.
    assert bench.main(args) == 2
    assert "holds 1 finished rows of this run: --resume keeps them" in capsys.readouterr().err
    # Other settings do not resume from it.
    assert bench.main([*args, "--strikes", "3", "--resume"]) == 2
    assert "written by another run" in capsys.readouterr().err
    timed.clear()
    assert bench.main([*args, "--resume"]) == 0
    assert timed == [3]
    assert [r["num_envs"] for r in json.loads(out.read_text())["results"]] == [2, 3]
    assert not (tmp_path / "bench.rows.jsonl").exists()


def test_resume_needs_an_output_file(bench, capsys):
    assert bench.main([*ARGS, "--resume"]) == 2
    assert "--resume and --restart need --out" in capsys.readouterr().err


def test_the_vector_api_without_gymnasium_is_one_line_and_exit_2(bench, capsys, monkeypatch, tmp_path):
    import sys

    monkeypatch.setitem(sys.modules, "gymnasium", None)  # as where the gym extra is not installed
    out = tmp_path / "bench.json"
    assert bench.main([*ARGS, "--vector-api", "--out", str(out)]) == 2
    assert capsys.readouterr().err == 'bench.py: error: --vector-api needs Gymnasium: pip install -e ".[gym]"\n'
    assert not out.exists()
