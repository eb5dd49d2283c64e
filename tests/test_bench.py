"""benchmarks/bench.py on the CPU: one small row, its file and its table (throughput itself is
never asserted: these machines are shared)."""

import importlib.util
import json
from pathlib import Path

BENCH = Path(__file__).parents[1] / "benchmarks" / "bench.py"


def load_bench():
    spec = importlib.util.spec_from_file_location("bench", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_a_row_is_written_with_its_command_device_and_solver_figures(tmp_path, capsys):
    out = tmp_path / "bench.json"
    args = ["--impl", "jax", "--num-envs", "2", "--strikes", "1", "--cases", "lowlevel", "--out", str(out)]
    assert load_bench().main(args) == 0
    written = json.loads(out.read_text())
    assert written["command"] == "python benchmarks/bench.py " + " ".join(args)
    assert written["device"] and written["versions"]["mujoco-mjx"]
    (row,) = written["results"]
    assert (row["impl"], row["case"], row["num_envs"], row["warp_graph_mode"]) == ("jax", "lowlevel", 2, None)
    assert row["strikes_per_s"] > 0 and row["raw_physics_steps_per_s"] > 0
    # The struck box ends the strike resting on the table: its four corner contacts.
    assert row["active_contacts_per_env"] == 4.0
    assert row["solver_iterations_per_env"] is None
    table = capsys.readouterr().out.splitlines()
    assert table[-2].split()[:3] == ["impl", "case", "envs"]
    assert table[-1].split()[:3] == ["jax", "lowlevel", "2"]
