"""The episode log: one JSON line per finished episode beside an evaluation's results file, so
that an interrupted evaluation keeps its work and ``evaluate.py --resume`` runs only what is left.

The first line identifies the run (settings, scenes, replicas, policies); a log is resumed only by
a run with the same identity. Every record is written as one whole line and flushed; a line torn
by a crash is dropped on reading, so at most the episode in flight is lost.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from mjx_strike.files import atomic_path

KIND = "mjx_strike.evaluation.episode_log"


class EpisodeLogError(Exception):
    """An episode log that cannot be resumed; the message names the file and why."""


def log_path(results_path) -> Path:
    """The episode log beside a results file: results.json -> results.episodes.jsonl."""
    results_path = Path(results_path)
    return results_path.with_name(f"{results_path.stem}.episodes.jsonl")


def run_identity(scenes, config, replicas: int, policies: dict) -> dict:
    """What a log must match to be resumed: the scenes (as files hold them), the evaluation
    settings, the replica count and each framework's policy identity."""
    import dataclasses

    from mjx_strike.scene.io import scenes_to_json

    return json.loads(json.dumps({
        "scenes": scenes_to_json(scenes)["scenes"],
        "settings": dataclasses.asdict(config),
        "replicas": replicas,
        "policies": policies,
    }))


def _line(value) -> str:
    return json.dumps(value, separators=(",", ":"), allow_nan=False) + "\n"


def read(path, identity: dict) -> list[dict]:
    """The episode records of the log at ``path`` written by a run of this ``identity`` (as
    :func:`run_identity` gives it)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    except OSError as error:
        raise EpisodeLogError(f"{path}: cannot be read: {error.strerror or error}") from error
    complete = [line for line in lines if line.endswith("\n")]
    try:
        header = json.loads(complete[0]) if complete else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or header.get("kind") != KIND:
        raise EpisodeLogError(f"{path}: not an episode log of evaluate.py")
    if header.get("run") != identity:  # run_identity gives it in its JSON form
        raise EpisodeLogError(
            f"{path}: written by another evaluation (its scenes, settings, replicas or policies "
            "differ); remove it or run without --resume"
        )
    records = []
    for line in complete[1:]:
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # torn by a crash mid-write
    return records


class EpisodeLog:
    """Appends episode records to a log started for ``identity`` (a new log replaces any old
    one; ``resume`` keeps the records already there)."""

    def __init__(self, path, identity: dict, resume: bool = False):
        self.path = Path(path)
        if resume and self.path.exists():
            # Cut a line torn by a crash, so that the next record starts a line of its own.
            with open(self.path, "rb+") as log:
                content = log.read()
                log.truncate(content.rfind(b"\n") + 1)
        else:
            with atomic_path(self.path) as temporary:
                temporary.write_text(_line({"kind": KIND, "run": identity}), encoding="utf-8")
        self._file = open(self.path, "a", encoding="utf-8")

    def __call__(self, record: dict) -> None:
        self._file.write(_line(record))
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def remove(self) -> None:
        """Close and delete the log (its records are in the results file now)."""
        self.close()
        self.path.unlink(missing_ok=True)
