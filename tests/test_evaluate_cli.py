"""evaluate.py end to end: Table I, replicas, worker processes, videos, bad input, faults, resume."""

import copy
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mjx_strike import evaluate as evaluate_cli
from mjx_strike.evaluation import records, runner
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.evaluation.scene_sets import SCENES_PATH, make_scenes
from mjx_strike.pictures import gl_backend
from mjx_strike.scene.io import load_scenes

REPO = Path(__file__).resolve().parent.parent

VALID_SCENE = {
    "name": "a",
    "target": {"size": [0.10, 0.09, 0.03], "pose": [-0.15, -0.15, 0.0]},
    "goal": [0.15, 0.15, 0.0],
    "obstacles": [
        {"shape": "cube", "size": [0.05, 0.05, 0.04], "pose": [0.0, 0.0, 0.3]},
        {"shape": "cylinder", "size": [0.025, 0.04], "pose": [0.1, -0.05, 0.0]},
    ],
}


# What depends on the machine's load or on when and how a run was made: timings, the process
# count, the notes and the provenance.
RUN_KEYS = ("wall_clock_s", "time_s", "planning_time_s", "processes", "provenance", "notes")


def without_timings(results):
    """A results file's JSON less what depends on the machine's load and the run (``RUN_KEYS``)."""

    def strip(value):
        if isinstance(value, dict):
            return {key: strip(v) for key, v in value.items() if key not in RUN_KEYS}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(records.to_json(results))


@pytest.fixture(scope="module")
def two_scene_runs(policy_files, tmp_path_factory):
    """``evaluate.py --scenes 2 --replicas 2`` with both frameworks, in this process
    (--workers 1) and in two worker processes: (results, printed Table I, results path) each."""
    runs = {}
    for workers in (1, 2):
        folder = tmp_path_factory.mktemp(f"workers{workers}")
        results_path = folder / "out" / "results.json"
        arguments = [
            "--scenes", "2", "--replicas", "2", "--workers", str(workers),
            "--lowlevel-checkpoint", str(policy_files["lowlevel"]),
            "--global-checkpoint", str(policy_files["global"]),
            "--json", str(results_path), "--no-progress",
        ]
        finished = subprocess.run(
            [sys.executable, str(REPO / "evaluate.py"), *arguments],
            capture_output=True, text=True, timeout=600,
        )
        assert finished.returncode == 0, finished.stderr
        runs[workers] = (records.load_results(results_path), finished.stdout, results_path)
    return runs


def test_evaluate_cli_end_to_end_on_two_scenes(two_scene_runs, policy_files):
    results, printed, results_path = two_scene_runs[1]
    assert "Table I: ours on 2 scenes x 2 replicas = 4 episodes" in printed
    assert "A* + low-level RL" in printed and "Global RL" in printed and "collision-free" in printed
    assert "62.5" in printed and "53.07" in printed and "6.06" in printed
    assert "Failed to import" not in printed
    assert results.num_replicas == 2 and results.kind == records.RESULTS_KIND and results.schema_version == records.SCHEMA_VERSION
    provenance = results.provenance
    assert provenance.command.startswith("python evaluate.py --scenes 2")
    assert provenance.machine.cpu and {"mujoco", "mujoco-mjx", "jax", "numpy"} <= set(provenance.machine.versions)
    assert provenance.commit and len(provenance.commit) == 40 and provenance.dirty in (True, False)
    # Every input by its SHA-256: both policy files and the shipped scene file.
    inputs = {item.role: item for item in provenance.inputs}
    assert set(inputs) == {"lowlevel policy", "global policy", "scenes"}
    for agent in ("lowlevel", "global"):
        expected = hashlib.sha256(policy_files[agent].read_bytes()).hexdigest()
        assert inputs[f"{agent} policy"].sha256 == expected and inputs[f"{agent} policy"].training == {}
    assert inputs["scenes"].sha256 == hashlib.sha256(Path(SCENES_PATH).read_bytes()).hexdigest()
    assert inputs["scenes"].path == "mjx_strike/scene/paper12.json"
    assert [summary.framework for summary in results.frameworks] == ["astar_lowlevel", "global_rl"]
    threshold = results.settings.disturbance_threshold
    for summary in results.frameworks:
        assert (summary.num_scenes, summary.num_replicas, summary.num_episodes) == (2, 2, 4)
        assert [s.name for s in summary.per_scene] == ["s01", "s02"]
        episodes = summary.episodes()
        assert [(r.name, r.replica) for r in episodes] == [("s01", 0), ("s01", 1), ("s02", 0), ("s02", 1)]
        # The summary's figures are the episodes' own (two replicas of each scene: the mean over
        # scenes is the mean over episodes).
        assert summary.success_rate.value == pytest.approx(np.mean([r.success for r in episodes]))
        assert summary.collision_free_success_rate.value == pytest.approx(
            np.mean([r.success and r.max_obstacle_displacement <= threshold for r in episodes]))
        assert summary.avg_apd.value == pytest.approx(np.mean([r.apd for r in episodes]))
        assert summary.avg_aad.value == pytest.approx(np.mean([r.aad for r in episodes]))
        assert summary.strikes.value == pytest.approx(np.mean([r.strikes for r in episodes]))
        for r in episodes:
            assert r.success == (r.final_position_error < 0.05 and not r.out_of_bounds) or not r.success
            assert r.strikes >= 1 and r.wall_clock_s > 0
        # Replica 0 is the scene as written and keeps its trajectory for the figures.
        first, second = summary.per_scene[0].episodes
        assert first.target_start == pytest.approx(results.scenes[0].target_pose, abs=1e-6)
        assert first.trajectory is not None and second.trajectory is None
        assert len(first.trajectory.strikes) == first.strikes
        assert 0 < np.linalg.norm(np.subtract(second.target_start[:2], first.target_start[:2])) <= 1e-3
        assert second.physics.friction != first.physics.friction == 1.1
    with Image.open(results_path.with_suffix(".png")) as image:
        assert image.format == "PNG" and image.width > 1000 and image.height > 250
    assert sorted(p.name for p in results_path.parent.iterdir()) == ["results.json", "results.png"]


def test_worker_processes_give_the_results_of_one(two_scene_runs):
    one, two = two_scene_runs[1][0], two_scene_runs[2][0]
    assert two.processes == 2 and one.processes == 1
    assert without_timings(one) == without_timings(two)


def test_shards_on_several_machines_merge_into_the_results_of_one_run(two_scene_runs, policy_files, tmp_path,
                                                                    capsys):
    from mjx_strike.evaluation import merge

    one, _, whole_path = two_scene_runs[1]
    arguments = ["--scenes", "2", "--replicas", "2", "--workers", "1", "--no-progress",
                 "--lowlevel-checkpoint", str(policy_files["lowlevel"]),
                 "--global-checkpoint", str(policy_files["global"])]
    parts = []
    for index in (1, 0):
        path = tmp_path / f"machine{index}" / "results.json"
        assert evaluate_cli.main([*arguments, "--shard", f"{index}/2", "--json", str(path)]) == 0
        part = records.load_results(path)
        assert part.shard == records.Shard(index=index, count=2, set_size=2)
        assert [scene.name for scene in part.scenes] == [f"s0{index + 1}"]
        parts.append(path)
    merged_path = tmp_path / "merged" / "results.json"
    assert merge.main([*map(str, parts), "--json", str(merged_path)]) == 0
    merged = records.load_results(merged_path)
    assert merged.shard is None and merged.processes == 2
    assert without_timings(merged) == without_timings(one)
    roles = [item.role for item in merged.provenance.inputs]
    assert roles[-2:] == ["shard 0/2", "shard 1/2"] and set(roles[:-2]) == {"lowlevel policy", "global policy", "scenes"}
    assert sum(note.startswith("shard ") for note in merged.notes) == 2
    assert merged_path.with_suffix(".png").is_file()
    capsys.readouterr()
    # What is not the shards of one evaluation is refused by name, and nothing is written.
    refused = tmp_path / "refused.json"
    for given, message in [
        ([parts[0], parts[0]], "are both shard 1/2"),
        ([parts[0]], "shard(s) 0/2 missing"),
        ([parts[0], whole_path], "holds a whole scene set, not a shard"),
    ]:
        assert merge.main([*map(str, given), "--json", str(refused)]) == 2
        assert message in capsys.readouterr().err
    other = tmp_path / "other" / "results.json"
    assert evaluate_cli.main([*arguments, "--shard", "0/2", "--replicas", "1", "--frameworks", "astar_lowlevel",
                              "--json", str(other)]) == 0
    capsys.readouterr()
    assert merge.main([str(parts[0]), str(other), "--json", str(refused)]) == 2
    assert "differ in replicas" in capsys.readouterr().err
    assert not refused.exists()


@pytest.mark.parametrize("shard, message", [
    ("2/2", "--shard 2/2: INDEX must be below COUNT (0 to 1)"),
    ("1-2", "--shard must be INDEX/COUNT with 0 <= INDEX < COUNT (for example 0/4), got '1-2'"),
    ("2/3", "--shard 2/3: the set has 2 scenes, none at position 2"),
])
def test_an_impossible_shard_is_refused(shard, message, tmp_path, capsys):
    path = tmp_path / "results.json"
    code = evaluate_cli.main(["--scenes", "2", "--policy", "scripted", "--shard", shard, "--json", str(path)])
    assert code == 2 and message in capsys.readouterr().err and not path.exists()


def test_worker_processes_do_not_take_a_gpus_memory_up_front(monkeypatch):
    # XLA's default on a GPU: every process takes most of the card at its first JAX call.
    monkeypatch.delenv("XLA_PYTHON_CLIENT_PREALLOCATE", raising=False)
    with runner.worker_pool(1, {}, EvaluationConfig()) as pool:
        assert pool.submit(os.getenv, "XLA_PYTHON_CLIENT_PREALLOCATE").result() == "false"


def test_scripted_run_skips_global_rl_with_a_note(tmp_path, capsys):
    results_path = tmp_path / "results.json"
    code = evaluate_cli.main(
        ["--scenes", "1", "--replicas", "1", "--policy", "scripted", "--json", str(results_path), "--no-progress"]
    )
    printed = capsys.readouterr().out
    assert code == 0 and "Global RL skipped" in printed
    results = records.load_results(results_path)
    assert [summary.framework for summary in results.frameworks] == ["astar_lowlevel"]
    assert any("scripted" in note for note in results.notes)
    # A scripted run loads no policy: its inputs are the scene file alone.
    assert [item.role for item in results.provenance.inputs] == ["scenes"]


def test_random_scenes_are_generated_and_saved(tmp_path, capsys):
    results_path, scenes_path = tmp_path / "results.json", tmp_path / "random.json"
    arguments = ["--random", "2", "--seed", "3", "--replicas", "1", "--policy", "scripted", "--no-progress"]
    code = evaluate_cli.main(arguments + ["--json", str(results_path), "--save-scenes", str(scenes_path)])
    capsys.readouterr()
    assert code == 0
    assert load_scenes(scenes_path) == make_scenes(2, 3)
    results = records.load_results(results_path)
    assert [s.name for s in results.summary("astar_lowlevel").per_scene] == ["r01", "r02"]
    assert results.provenance.inputs == ()  # generated scenes: the command says how


def test_video_is_rendered_where_opengl_works(tmp_path, monkeypatch):
    # Probing the backends (each in a fresh process) is quick; without one there is no video to
    # check, and the refusal is test_video_without_opengl_says_so_and_still_evaluates's.
    monkeypatch.setenv("MUJOCO_GL", "")  # restored afterwards: the probe sets the one it found
    monkeypatch.delenv("MUJOCO_GL")
    backend, tried = gl_backend.choose_gl_backend()
    if backend is None:
        pytest.skip(f"no OpenGL backend works here (tried {', '.join(tried)})")
    # A fresh process: MuJoCo picks its OpenGL backend when first imported.
    scene = dict(VALID_SCENE, goal=[-0.08, -0.15, 0.0])  # one or two strikes away
    scene_file = _scene_file(tmp_path, {"scenes": [scene]})
    results_path = tmp_path / "results.json"
    environment = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    arguments = ["--scene-file", str(scene_file), "--policy", "scripted", "--video", "--no-progress", "--replicas", "1"]
    finished = subprocess.run(
        [sys.executable, str(REPO / "evaluate.py"), *arguments, "--json", str(results_path)],
        capture_output=True,
        text=True,
        env=environment,
        timeout=300,
    )
    assert finished.returncode == 0, finished.stderr
    videos = list(tmp_path.glob("results_a_astar_lowlevel.*"))
    assert "no OpenGL backend works here" not in finished.stdout
    assert len(videos) == 1 and videos[0].suffix in (".mp4", ".gif") and videos[0].stat().st_size > 0


def test_video_without_opengl_says_so_and_still_evaluates(tmp_path, capsys, monkeypatch):
    # This process imported MuJoCo long ago, so no backend could be switched on here anyway.
    monkeypatch.setattr(evaluate_cli, "choose_gl_backend", lambda: (None, list(gl_backend.GL_BACKENDS)))
    results_path = tmp_path / "results.json"
    code = evaluate_cli.main(
        ["--scenes", "1", "--replicas", "1", "--policy", "scripted", "--json", str(results_path), "--no-progress",
         "--video"]
    )
    printed = capsys.readouterr().out
    assert code == 0 and results_path.is_file()
    assert (
        "--video: no OpenGL backend works here (tried MUJOCO_GL=egl, MUJOCO_GL=osmesa, MUJOCO_GL=glfw)"
        in printed
    )


def _scene_file(tmp_path, content) -> Path:
    path = tmp_path / "scenes.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def _mutated(change):
    scene = copy.deepcopy(VALID_SCENE)
    change(scene)
    return {"scenes": [scene]}


BAD_SCENE_FILES = {
    "truncated": (json.dumps({"scenes": [VALID_SCENE]})[:120], "not a valid JSON scene file"),
    "not an object": ([VALID_SCENE], "expected an object"),
    "unknown top-level field": ({"scenes": [VALID_SCENE], "extra": 1}, "extra: unknown field"),
    "no scenes field": ({}, "scenes: missing field"),
    "scenes not a list": ({"scenes": {"a": 1}}, "expected a list of scene objects"),
    "scene not an object": ({"scenes": [3]}, "scenes[0]"),
    "unknown scene field": (_mutated(lambda s: s.update(colour="red")), "scene 'a': colour: unknown field"),
    "missing goal": (_mutated(lambda s: s.pop("goal")), "scene 'a': goal: missing field"),
    "missing target size": (_mutated(lambda s: s["target"].pop("size")), "target.size: missing field"),
    "unknown obstacle field": (
        _mutated(lambda s: s["obstacles"][0].update(colour=1)),
        "obstacles[0].colour: unknown field",
    ),
    "missing obstacle pose": (
        _mutated(lambda s: s["obstacles"][1].pop("pose")),
        "obstacles[1].pose: missing field",
    ),
    "obstacles not a list": (_mutated(lambda s: s.update(obstacles=5)), "obstacles: expected a list"),
    "empty name": (_mutated(lambda s: s.update(name="")), "name: expected a non-empty string"),
    "target too long": (
        _mutated(lambda s: s["target"].update(size=[0.2, 0.09, 0.03])),
        "target.size: length 0.2 is outside",
    ),
    "target size count": (
        _mutated(lambda s: s["target"].update(size=[0.1, 0.09])),
        "target.size: expected 3 numbers",
    ),
    "pose not a number": (
        _mutated(lambda s: s["target"].update(pose=[0.0, "x", 0.0])),
        "target.pose: y: expected a number",
    ),
    "not finite": (
        '{"scenes": [' + json.dumps(VALID_SCENE).replace("0.15, 0.15, 0.0]", "NaN, 0.15, 0.0]") + "]}",
        "goal: x: nan is not finite",
    ),
    "goal off the table": (
        _mutated(lambda s: s.update(goal=[0.3, 0.0, 0.0])),
        "goal: the target's footprint at the goal leaves the table",
    ),
    "goal on an obstacle": (
        _mutated(lambda s: s.update(goal=[0.0, 0.0, 0.0])),
        "goal: the target's footprint at the goal overlaps obstacles[0]",
    ),
    "target off the table": (
        _mutated(lambda s: s["target"].update(pose=[0.24, 0.0, 0.0])),
        "target.pose: footprint leaves the table",
    ),
    "overlapping objects": (
        _mutated(lambda s: s["obstacles"][1].update(pose=[-0.12, -0.12, 0.0])),
        "obstacles[1].pose: footprint overlaps target",
    ),
    "unknown shape": (
        _mutated(lambda s: s["obstacles"][0].update(shape="sphere")),
        "obstacles[0].shape: unknown shape",
    ),
    "cube not square": (
        _mutated(lambda s: s["obstacles"][0].update(size=[0.05, 0.04, 0.04])),
        "a cube needs length == breadth",
    ),
    "cylinder too wide": (
        _mutated(lambda s: s["obstacles"][1].update(size=[0.2, 0.04])),
        "obstacles[1].size: radius 0.2 is outside",
    ),
    "negative mass": (
        _mutated(lambda s: s["obstacles"][0].update(mass=-1.0)),
        "obstacles[0].mass: must be positive",
    ),
    "zero friction": (_mutated(lambda s: s.update(friction=0.0)), "friction: must be positive"),
    "target mass text": (_mutated(lambda s: s.update(target_mass="heavy")), "target_mass: expected a number"),
    "seed (no longer a scene field)": (_mutated(lambda s: s.update(seed=1)), "seed: unknown field"),
    "duplicate names": ({"scenes": [VALID_SCENE, VALID_SCENE]}, "name: duplicate of scenes[0]"),
    "three obstacles": (
        _mutated(
            lambda s: s["obstacles"].append(
                {"shape": "cube", "size": [0.04, 0.04, 0.04], "pose": [0.15, -0.15, 0.0]}
            )
        ),
        "scene 'a': obstacles: 3 obstacles",
    ),
}


def _assert_refused(code, capsys, results_path, *fragments):
    message = capsys.readouterr().err.strip()
    assert code == 2
    assert message.startswith("evaluate.py: error:") and "\n" not in message
    for fragment in fragments:
        assert fragment in message
    assert not results_path.exists() and not list(results_path.parent.glob("*.png"))


@pytest.mark.parametrize("case", list(BAD_SCENE_FILES))
def test_bad_scene_files_exit_2_naming_the_problem(case, tmp_path, capsys):
    content, fragment = BAD_SCENE_FILES[case]
    path = _scene_file(tmp_path, content)
    results_path = tmp_path / "results.json"
    code = evaluate_cli.main(["--scene-file", str(path), "--policy", "scripted", "--json", str(results_path)])
    expected = [fragment] if case == "three obstacles" else [str(path), fragment]
    _assert_refused(code, capsys, results_path, *expected)


def test_missing_scene_file_exits_2(tmp_path, capsys):
    results_path = tmp_path / "results.json"
    missing = tmp_path / "nowhere.json"
    code = evaluate_cli.main(
        ["--scene-file", str(missing), "--policy", "scripted", "--json", str(results_path)]
    )
    _assert_refused(code, capsys, results_path, str(missing), "cannot be read")


def test_missing_and_wrong_checkpoints_exit_2(policy_files, tmp_path, capsys):
    results_path = tmp_path / "results.json"
    missing = tmp_path / "absent.msgpack"
    code = evaluate_cli.main(
        ["--scenes", "1", "--lowlevel-checkpoint", str(missing), "--json", str(results_path)]
    )
    _assert_refused(code, capsys, results_path, str(missing), "no such file", "--lowlevel-checkpoint")
    code = evaluate_cli.main(
        [
            "--scenes",
            "1",
            "--lowlevel-checkpoint",
            str(policy_files["global"]),
            "--global-checkpoint",
            str(policy_files["global"]),
            "--json",
            str(results_path),
        ]
    )
    _assert_refused(
        code, capsys, results_path, str(policy_files["global"]), "'global' policy, expected 'lowlevel'"
    )


def test_other_bad_arguments_exit_2(tmp_path, capsys):
    results_path = tmp_path / "results.json"
    code = evaluate_cli.main(["--scenes", "13", "--policy", "scripted", "--json", str(results_path)])
    _assert_refused(code, capsys, results_path, "--scenes must be between 1 and 12")
    code = evaluate_cli.main(
        ["--scenes", "2", "--policy", "scripted", "--video", "s09", "--json", str(results_path)]
    )
    _assert_refused(code, capsys, results_path, "no scene named 's09'")
    code = evaluate_cli.main(
        ["--frameworks", "global_rl", "--policy", "scripted", "--json", str(results_path)]
    )
    _assert_refused(code, capsys, results_path, "nothing to run")
    for flag, value in (("--collision-weight", "-1"), ("--planner-clearance", "nan")):
        code = evaluate_cli.main(["--scenes", "1", "--policy", "scripted", flag, value, "--json", str(results_path)])
        _assert_refused(code, capsys, results_path, f"{flag} must be a finite number >= 0")
    for value, fragment in (("-0.01", "a finite number >= 0"), ("0.25", "less than 0.25")):
        code = evaluate_cli.main(
            ["--scenes", "1", "--policy", "scripted", "--planner-margin", value, "--json", str(results_path)]
        )
        _assert_refused(code, capsys, results_path, f"--planner-margin must be {fragment}")
    for value in ("0", "-0.01", "inf"):
        code = evaluate_cli.main(
            ["--scenes", "1", "--policy", "scripted", "--disturbance-threshold", value, "--json", str(results_path)]
        )
        _assert_refused(code, capsys, results_path, "--disturbance-threshold must be a finite number > 0")
    for flag in ("--replicas", "--workers"):
        code = evaluate_cli.main(["--scenes", "1", "--policy", "scripted", flag, "0", "--json", str(results_path)])
        _assert_refused(code, capsys, results_path, f"{flag} must be at least 1, got 0")


def test_an_output_that_cannot_be_written_is_refused_before_any_episode(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("")
    a_directory = tmp_path / "taken"
    a_directory.mkdir()
    for results_path, fragment in ((a_directory, "is a directory"), (a_file / "r.json", "not a directory")):
        code = evaluate_cli.main(["--scenes", "12", "--policy", "scripted", "--json", str(results_path)])
        message = capsys.readouterr().err.strip()
        assert code == 2 and message.startswith("evaluate.py: error:") and "\n" not in message
        assert fragment in message and "Table I" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "taken"] and not list(a_directory.iterdir())
    # A directory made for --json is taken away again when the output is refused.
    code = evaluate_cli.main(
        ["--scenes", "1", "--policy", "scripted", "--json", str(tmp_path / "new" / "r.json"),
         "--save-scenes", str(a_file / "s.json")]
    )
    assert code == 2 and "not a directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "taken"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_output_directory_is_refused(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    code = evaluate_cli.main(["--scenes", "1", "--policy", "scripted", "--json", str(locked / "r.json")])
    assert code == 2 and "cannot be written" in capsys.readouterr().err


def test_an_empty_scene_file_is_refused(tmp_path, capsys):
    path = _scene_file(tmp_path, {"scenes": []})
    results_path = tmp_path / "results.json"
    code = evaluate_cli.main(["--scene-file", str(path), "--policy", "scripted", "--json", str(results_path)])
    _assert_refused(code, capsys, results_path, str(path), "holds no scenes")


def test_ctrl_c_keeps_the_finished_episodes_and_resume_finishes_the_run(tmp_path, capsys):
    results_path = tmp_path / "r.json"
    log_path = tmp_path / "r.episodes.jsonl"
    arguments = ["--scenes", "6", "--replicas", "2", "--workers", "1", "--policy", "scripted", "--no-progress"]
    # A shell that starts the suite in the background (`cmd &`) leaves SIGINT ignored, and a
    # Python started with it ignored never turns it into KeyboardInterrupt: the child installs
    # Python's handler itself before it runs evaluate.py (a preexec_fn would fork a threaded JAX).
    with_ctrl_c = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                   "sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')")
    run = subprocess.Popen(
        [sys.executable, "-c", with_ctrl_c, str(REPO / "evaluate.py"), *arguments, "--json", str(results_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and (not log_path.exists() or len(log_path.read_text().splitlines()) < 4):
        time.sleep(0.05)
    run.send_signal(signal.SIGINT)
    printed, errors = run.communicate(timeout=120)
    assert run.returncode == 130, errors
    assert "PARTIAL" in printed and "--resume" in printed and "Traceback" not in errors
    partial = records.load_results(results_path)
    assert partial.partial is True
    finished = [json.loads(line) for line in log_path.read_text().splitlines()[1:]]
    assert 3 <= len(finished) < 12
    summary = partial.summary("astar_lowlevel")
    complete = len(finished) // 2
    assert (summary.num_scenes if summary else 0) == complete

    # The same command again would throw the finished episodes away: refused, naming --resume.
    code = evaluate_cli.main([*arguments, "--json", str(results_path)])
    assert code == 2 and "--resume keeps them, --restart starts over" in capsys.readouterr().err
    assert len(log_path.read_text().splitlines()) == len(finished) + 1
    code = evaluate_cli.main([*arguments, "--json", str(results_path), "--resume"])
    assert code == 0 and f"--resume: {len(finished)} finished episodes" in capsys.readouterr().out
    assert not log_path.exists()
    resumed = records.load_results(results_path)
    assert resumed.partial is False
    code = evaluate_cli.main([*arguments, "--json", str(tmp_path / "whole.json")])
    capsys.readouterr()
    whole = records.load_results(tmp_path / "whole.json")
    assert without_timings(resumed) == without_timings(whole)


def test_sigterm_to_the_process_group_keeps_the_finished_episodes(tmp_path):
    # `timeout` signals its whole process group, the worker processes included: the main
    # process must be the one that stops the run, and stop it as Ctrl-C does.
    results_path = tmp_path / "r.json"
    log_path = tmp_path / "r.episodes.jsonl"
    run = subprocess.Popen(
        [sys.executable, str(REPO / "evaluate.py"), "--scenes", "6", "--replicas", "2", "--workers", "2",
         "--policy", "scripted", "--no-progress", "--json", str(results_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and (not log_path.exists() or len(log_path.read_text().splitlines()) < 4):
        time.sleep(0.05)
    os.killpg(run.pid, signal.SIGTERM)
    printed, errors = run.communicate(timeout=120)
    assert run.returncode == 130, errors
    assert "interrupted after" in printed and "--resume" in printed and "Traceback" not in errors
    partial = records.load_results(results_path)
    finished = log_path.read_text().splitlines()[1:]
    assert partial.partial is True and 3 <= len(finished) < 12


def test_a_second_run_into_a_running_runs_output_is_refused(tmp_path, capsys):
    results_path = tmp_path / "r.json"
    log_path = tmp_path / "r.episodes.jsonl"
    arguments = ["--random", "2", "--seed", "1", "--replicas", "2", "--workers", "1", "--policy", "scripted",
                 "--no-progress", "--json", str(results_path)]
    first = subprocess.Popen([sys.executable, str(REPO / "evaluate.py"), *arguments],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not log_path.exists():
        time.sleep(0.05)
    code = evaluate_cli.main([*arguments[:3], "2", *arguments[4:]])  # another seed, the same output
    assert code == 2 and "in use by another run" in capsys.readouterr().err
    assert first.wait(timeout=300) == 0, first.stderr.read()
    command = records.load_results(results_path).provenance.command
    with Image.open(results_path.with_suffix(".png")) as image:
        assert image.info["Description"] == command and "--seed 1" in command
