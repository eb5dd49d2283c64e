"""The metrics file of a training run (JSON lines, one record per chunk) and its learning curve.

Each record is a flat dict of numbers; the learning curve plots ``eval_success`` against
``eval_policy_strikes`` and ``eval_policy_wall_s``: the training strikes and the wall-clock
seconds (compilation included) at which the evaluated parameters were taken.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

from mjx_strike.files import atomic_path


def json_number(value):
    """A value JSON can hold: Python numbers, with NaN and infinities as None."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return value
    value = float(value)
    return value if math.isfinite(value) else None


def write_records(path, records: list[dict]) -> None:
    """Write the run's records, rewriting the file atomically."""
    with atomic_path(Path(path)) as temporary:
        temporary.write_text("".join(json.dumps(record) + "\n" for record in records))


def read_records(path) -> list[dict]:
    """The records of a metrics file (none when it does not exist); a torn line, left by a run
    of an earlier version killed mid-write, is skipped."""
    path = Path(path)
    if not path.is_file():
        return []
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def plot_learning_curve(records: list[dict], path, agent: str, paper_budget: int | None = None) -> None:
    """Evaluation success against training strikes and against wall-clock minutes, written
    atomically to ``path`` (PNG)."""
    points = [r for r in records if r.get("eval_success") is not None]
    strikes = [r["eval_policy_strikes"] for r in points]
    minutes = [r["eval_policy_wall_s"] / 60.0 for r in points]
    success = [100.0 * r["eval_success"] for r in points]
    train_points = [r for r in records if r.get("episodes")]
    figure, (by_strikes, by_time) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    by_strikes.plot(strikes, success, "o-", label="evaluation (greedy)")
    by_strikes.plot(
        [r["strikes"] for r in train_points],
        [100.0 * r["train_success"] for r in train_points],
        ".:",
        color="gray",
        label="training episodes (epsilon-greedy)",
    )
    if paper_budget is not None:
        label = f"paper's budget ({paper_budget:,} strikes)"
        by_strikes.axvline(paper_budget, color="red", linestyle="--", label=label)
    by_strikes.set_xlabel("training strikes")
    by_time.plot(minutes, success, "o-")
    by_time.set_xlabel("wall-clock minutes (compilation included)")
    for axes in (by_strikes, by_time):
        axes.set_xlim(left=0)
        axes.set_ylabel("success %")
        axes.set_ylim(-2, 102)
        axes.grid(alpha=0.3)
    by_strikes.legend(loc="lower right", fontsize=8)
    figure.suptitle(f"{agent} agent: success on the fixed evaluation episodes")
    try:
        with atomic_path(path) as temporary:
            figure.savefig(temporary, format="png", dpi=100)
    finally:
        plt.close(figure)
