"""tools/pareto.py: the Pareto front of success against APD, and the errors for files it cannot plot."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import pareto  # noqa: E402


def results_file(path, success, collision_free, apd, scenes=("r01", "r02"), replicas=2, framework="global_rl"):
    figures = {
        "success_rate": success, "success_rate_ci": [success - 0.1, min(success + 0.1, 1.0)],
        "collision_free_success_rate": collision_free,
        "collision_free_success_rate_ci": [max(collision_free - 0.1, 0.0), collision_free + 0.1],
        "avg_apd": apd, "avg_apd_ci": [0.5 * apd, 1.5 * apd],
        "paper": {"success_rate": 0.625, "avg_apd": 0.05307, "avg_aad": 0.53},
    }
    path.write_text(json.dumps({
        "frameworks": {framework: figures}, "scenes": [{"name": name} for name in scenes],
        "num_replicas": replicas, "partial": False,
    }))
    return path


def test_the_front_keeps_the_points_no_other_beats():
    points = [
        {"label": "bulldozer", "success": 1.0, "apd": 0.16},
        {"label": "careful", "success": 0.9, "apd": 0.01},
        {"label": "worse", "success": 0.8, "apd": 0.02},  # careful has more success at less APD
        {"label": "tie", "success": 0.9, "apd": 0.01},  # equal to careful: neither beats the other
    ]
    assert pareto.pareto_front(points) == {"bulldozer", "careful", "tie"}


def test_the_tool_draws_the_figure_and_prints_the_table(tmp_path):
    first = results_file(tmp_path / "a.json", 1.0, 0.1, 0.160)
    second = results_file(tmp_path / "b.json", 0.9, 0.8, 0.010)
    out = tmp_path / "figures" / "pareto.png"
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "pareto.py"), "--out", str(out),
                          f"penalty 100={first}", f"penalty 1000={second}"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = {line.split("|")[0].strip(): line for line in run.stdout.splitlines() if "|" in line}
    assert "90.0 [80.0, 100.0]" in rows["penalty 1000"] and "10.00 [5.00, 15.00]" in rows["penalty 1000"]
    assert rows["penalty 100"].rstrip().endswith("yes") and rows["penalty 1000"].rstrip().endswith("yes")


def test_a_shielded_agents_results_give_its_point_beside_the_agent_alone(tmp_path):
    alone = results_file(tmp_path / "alone.json", 0.9, 0.7, 0.008)
    shielded = results_file(tmp_path / "shielded.json", 0.92, 0.89, 0.0026, framework="global_shielded")
    points = pareto.read_points(f"alone={alone}") + pareto.read_points(f"shielded={shielded}")
    assert [(p["label"], p["collision_free"]) for p in points] == [("alone", 0.7), ("shielded", 0.89)]
    # A file with both takes the agent alone unless asked for the other.
    both = json.loads(alone.read_text())
    both["frameworks"]["global_shielded"] = json.loads(shielded.read_text())["frameworks"]["global_shielded"]
    (tmp_path / "both.json").write_text(json.dumps(both))
    assert pareto.read_points(f"both={tmp_path / 'both.json'}")[0]["collision_free"] == 0.7
    assert pareto.read_points(f"both={tmp_path / 'both.json'}", "global_shielded")[0]["collision_free"] == 0.89


def selection_file(path, rows, scenes=("r01", "r02"), replicas=2, chosen=None):
    """A select_snapshot.py table of global snapshots, ``rows`` (strikes, success, collision-free, APD)."""
    snapshots = []
    for strikes, success, collision_free, apd in rows:
        figures = json.loads(results_file(path, success, collision_free, apd).read_text())["frameworks"]["global_rl"]
        del figures["paper"]
        snapshots.append({"file": f"strikes_{strikes:09d}.msgpack", "strikes": strikes, **figures})
    table = {"framework": "global_rl", "settings": {"replicas": replicas}, "snapshots": snapshots,
             "partial": False, "chosen": chosen}
    if scenes is not None:
        table["scenes"] = list(scenes)
    path.write_text(json.dumps(table))
    return path


def test_a_selection_table_gives_a_point_per_validated_snapshot(tmp_path, capsys):
    shipped = results_file(tmp_path / "shipped.json", 0.9, 0.8, 0.010)
    rows = [(491520, 0.8, 0.7, 0.009), (614400, 0.85, 0.75, 0.008)]
    table = selection_file(tmp_path / "selection.json", rows, chosen="strikes_000614400.msgpack")
    out = tmp_path / "pareto.png"
    assert pareto.main(["--out", str(out), f"shipped={shipped}", f"run={table}"]) == 0
    lines = {line.split("|")[0].strip(): line for line in capsys.readouterr().out.splitlines() if "|" in line}
    assert "run 491,520" in lines and "run 614,400 (chosen)" in lines
    assert "85.0 [75.0, 95.0]" in lines["run 614,400 (chosen)"]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("problem, message", [
    ("other scenes", "points must share their scenes"),
    ("no global figures", "no global_rl or global_shielded figures"),
    ("no label", "expected LABEL=RESULTS.json"),
    ("same label", "labels repeat"),
    ("older selection", "names no scenes"),
    ("empty selection", "validated no snapshot yet"),
])
def test_files_that_cannot_share_a_plot_are_refused_with_exit_2(tmp_path, problem, message):
    good = results_file(tmp_path / "good.json", 1.0, 0.1, 0.16)
    specs = [f"good={good}"]
    if problem == "other scenes":
        specs.append(f"other={results_file(tmp_path / 'other.json', 0.9, 0.8, 0.01, scenes=('s01',))}")
    elif problem == "no global figures":
        specs.append(f"astar={results_file(tmp_path / 'astar.json', 1.0, 1.0, 0.004, framework='astar_lowlevel')}")
    elif problem == "no label":
        specs.append(str(good))
    elif problem == "older selection":
        specs.append(f"run={selection_file(tmp_path / 'old.json', [(480, 0.5, 0.5, 0.01)], scenes=None)}")
    elif problem == "empty selection":
        specs.append(f"run={selection_file(tmp_path / 'empty.json', [])}")
    else:
        specs.append(f"good={good}")
    out = tmp_path / "pareto.png"
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "pareto.py"), "--out", str(out), *specs],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert message in run.stderr
    assert not out.exists()
