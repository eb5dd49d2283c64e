"""The results files' converters: schema 1 (untyped, flat settings) and schema 2 (no cylinder
setting; its twin modelled cylinders as prisms) read as this schema, nothing else changed."""

import dataclasses
import json

import pytest
from conftest import make_record

from mjx_strike.evaluation import metrics, records
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.scene import io as scene_io
from mjx_strike.scene.schema import Scene
from mjx_strike.serialization import to_json

SCENE = Scene("s", (0.10, 0.10, 0.03), (0.0, 0.0, 0.0), (0.2, 0.0, 0.0), ())


def results_of(episodes) -> records.EvaluationResults:
    return records.EvaluationResults(
        frameworks=(metrics.summarize(episodes, "astar_lowlevel"),), partial=False, scenes=(SCENE,),
        settings=EvaluationConfig(waypoint_threshold=0.07), num_replicas=2, processes=1, wall_clock_s=3.0,
    )


def test_a_schema_2_file_reads_as_one_whose_cylinders_were_prisms(tmp_path):
    episodes = [make_record(name="s", framework="astar_lowlevel", replica=r, apd=0.001 * r) for r in range(2)]
    written = results_of(episodes)
    path = tmp_path / "v3.json"
    records.save(path, written)
    old = json.loads(path.read_text())
    assert old["schema_version"] == records.SCHEMA_VERSION == 3 and old["settings"]["cylinders"] == "primitive"
    del old["settings"]["cylinders"]
    old["schema_version"] = 2
    (tmp_path / "v2.json").write_text(json.dumps(old))

    read = records.load_results(tmp_path / "v2.json")
    assert read.settings == dataclasses.replace(written.settings, cylinders="prism")
    assert read.notes == (records.V2_NOTE,)
    assert read.frameworks == written.frameworks and read.scenes == written.scenes
    assert records.load_results(path).settings.cylinders == "primitive"
    old["schema_version"] = 7
    (tmp_path / "v7.json").write_text(json.dumps(old))
    with pytest.raises(records.RecordError, match="schema version 7, this code reads 3"):
        records.load_results(tmp_path / "v7.json")


def v1_episode(record) -> dict:
    flat = {name: value for name, value in to_json(record).items() if value is not None}
    return {**flat, "planning_time_s": 0.25, "plan_cost": 1.5}


def test_a_schema_1_file_upgrades_with_its_summaries_computed_again(tmp_path):
    episodes = [make_record(name="s", framework="astar_lowlevel", replica=r, success=r == 0) for r in range(2)]
    v1 = {
        "frameworks": {"astar_lowlevel": {"success_rate": 0.99, "per_scene": [
            {"name": "s", "replicas": [v1_episode(e) for e in episodes]}]}},
        "scenes": scene_io.scenes_to_json([SCENE])["scenes"],
        "settings": {"planner_margin": 0.06, "waypoint_threshold": 0.07},
        "num_replicas": 2,
        "command": "python evaluate.py --scenes 1",
        "machine": {"cpu": "a cpu", "cpu_count": 2},
    }
    (tmp_path / "v1.json").write_text(json.dumps(v1))
    assert records.main(["upgrade", str(tmp_path / "v1.json"), str(tmp_path / "new.json")]) == 0
    new = records.load_results(tmp_path / "new.json")
    summary = new.summary("astar_lowlevel")
    assert summary.success_rate.value == 0.5  # computed again, not the file's 0.99
    assert [(e.planning.time_s, e.planning.cost) for e in summary.episodes()] == [(0.25, 1.5)] * 2
    assert new.settings.planner.margin == 0.06 and new.settings.waypoint_threshold == 0.07
    assert new.settings.cylinders == "prism" and new.provenance.command == "python evaluate.py --scenes 1"
    # An already upgraded file is refused by name.
    assert records.main(["upgrade", str(tmp_path / "new.json"), str(tmp_path / "again.json")]) == 2
    assert not (tmp_path / "again.json").exists()
