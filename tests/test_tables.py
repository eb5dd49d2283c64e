"""The results registry and the generated tables: every table of the README and of docs/ is what
its files give, every file of results/ is cited by some table and records where it came from, and
the README stays the front door."""

import json
from pathlib import Path

import pytest

from mjx_strike import tables
from mjx_strike.evaluation import frameworks, records

ROOT = Path(__file__).resolve().parent.parent


def test_every_table_is_what_its_files_give():
    for page in tables.pages():
        assert tables.regenerated(page) == page.read_text(encoding="utf-8"), (
            f"{page.relative_to(ROOT)}: a table differs from its files; run python -m mjx_strike.tables")


def test_the_registry_holds_exactly_the_cited_files_each_with_its_provenance():
    held = {path.name for path in tables.RESULTS.glob("*.json")}
    assert held == tables.cited()
    for name in sorted(held):
        if name.startswith("bench_"):
            bench = json.loads((tables.RESULTS / name).read_text())
            # A benchmark runs on a GPU machine from a copy of the tree, which may hold uncommitted
            # changes beside the commit (the inputs table marks it dirty).
            assert len(bench["provenance"]["commit"]) == 40 and bench["provenance"]["dirty"] in (True, False), name
            assert bench["provenance"]["machine"]["devices"] and bench["results"], name
            continue
        if name.startswith("train_"):
            # A training run's config.json or throughput.json, written on a GPU machine from a copy of the tree.
            provenance = json.loads((tables.RESULTS / name).read_text())["provenance"]
            assert len(provenance["commit"]) == 40 and provenance["dirty"] in (True, False), name
            assert provenance["command"].startswith("python train.py") and provenance["machine"]["devices"], name
            stem = name.split(".")[0]
            assert (tables.RESULTS / f"{stem}.metrics.jsonl").is_file(), f"{name}: its run's metrics are missing"
            continue
        results = records.load_results(tables.RESULTS / name)
        provenance = results.provenance
        assert provenance.commit and len(provenance.commit) == 40 and provenance.dirty is False, name
        assert provenance.command.startswith("python evaluate.py") and provenance.machine.versions["mujoco"]
        roles = {item.role for item in provenance.inputs}
        for summary in results.frameworks:
            for agent in frameworks.get(summary.framework).agents(results.settings):
                assert f"{agent} policy" in roles, (name, summary.framework)
        for item in provenance.inputs:
            assert len(item.sha256) == 64 and item.bytes > 0
            assert not item.path.startswith("/"), f"{name}: {item.path} is a path of the machine that wrote it"
        assert not results.partial


def test_a_table_of_an_unknown_name_or_a_missing_file_is_refused(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    page.write_text("<!-- table: no-such-table -->\n<!-- end table -->\n")
    with pytest.raises(tables.TableError, match="unknown table 'no-such-table'"):
        tables.regenerated(page)
    monkeypatch.setattr(tables, "RESULTS", tmp_path / "results")
    with pytest.raises(tables.TableError, match="no such results file"):
        tables.PAPER12.results()


def test_the_readme_is_a_front_door():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 250
    for page in ("usage", "results", "training", "throughput", "gpu", "design", "cli", "paper", "experiments",
                 "testing"):
        assert f"docs/{page}.md" in readme and (ROOT / "docs" / f"{page}.md").is_file()
    index = (ROOT / "docs" / "README.md").read_text(encoding="utf-8")
    assert all(f"({path.name})" in index for path in (ROOT / "docs").glob("*.md") if path.name != "README.md")
    json.loads(json.dumps(readme))  # plain text, no stray bytes
