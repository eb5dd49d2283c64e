"""The global agent's success against its disturbance, one point per trained policy (a Pareto plot).

Each point is one ``evaluate.py --json`` results file of a global policy (its ``global_rl``
figures, or where it has none its ``global_shielded`` ones: the same network behind the MJX
shield), labelled on the command line, for instance one per collision penalty tried:

    python tools/pareto.py --out docs/pareto_global.png \\
        "penalty 100=runs/val/p100.json" "penalty 1000=runs/val/p1000.json"

The left panel plots success, the right collision-free success, both against Average APD, with
each results file's 95 % intervals as error bars, the paper's global agent as a reference
(success and APD only: the paper gives no collision-free rate) and the targets as dashed lines
(``--target-success``, ``--target-collision-free``, ``--target-apd``). Points on the Pareto front
(no other point has more success at no more APD) are filled. The table printed last gives the
same figures. Every file must hold the same scenes and replicas: points measured on different
scenes are not comparable, and a mismatch is an error.

A ``select_snapshot.py`` table (``RUN/selection.json``) gives one point per snapshot it validated,
labelled LABEL and the snapshot's strikes, the chosen one marked:

    python tools/pareto.py --out runs/global/pareto.png "penalty 1000=runs/global/selection.json"
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mjx_strike.evaluation.report import format_interval  # noqa: E402
from mjx_strike.files import atomic_path, check_writable  # noqa: E402

# The frameworks whose policy is a global agent, in the order a results file's figures are taken.
GLOBAL_FRAMEWORKS = ("global_rl", "global_shielded")


class PointError(ValueError):
    """A labelled results file that cannot be plotted; the message names it."""


def _point(label: str, path: str, scenes, replicas, partial, figures: dict) -> dict:
    return {
        "label": label,
        "path": path,
        "scenes": tuple(scenes),
        "replicas": int(replicas),
        "partial": bool(partial),
        "success": figures["success_rate"],
        "success_ci": tuple(figures["success_rate_ci"]),
        "collision_free": figures["collision_free_success_rate"],
        "collision_free_ci": tuple(figures["collision_free_success_rate_ci"]),
        "apd": figures["avg_apd"],
        "apd_ci": tuple(figures["avg_apd_ci"]),
        "paper": figures.get("paper"),
    }


def read_points(spec: str, framework: str | None = None) -> list[dict]:
    """The figures of ``framework`` (None: the first of ``GLOBAL_FRAMEWORKS`` the file holds) in
    the file of ``spec`` (``LABEL=PATH``): one point for an ``evaluate.py`` results file, one per
    validated snapshot for a ``select_snapshot.py`` table."""
    label, separator, path = spec.partition("=")
    if not separator or not label or not path:
        raise PointError(f"{spec!r}: expected LABEL=RESULTS.json")
    try:
        results = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise PointError(f"{path}: not a readable results file: {error}") from error
    try:
        if "snapshots" not in results:
            if framework is None:
                held = [f for f in GLOBAL_FRAMEWORKS if f in results["frameworks"]]
                if not held:
                    raise PointError(f"{path}: no {' or '.join(GLOBAL_FRAMEWORKS)} figures in it")
                framework = held[0]
            figures = results["frameworks"][framework]
            scenes = [scene["name"] for scene in results["scenes"]]
            return [_point(label, path, scenes, results["num_replicas"], results.get("partial", False), figures)]
        framework = framework or GLOBAL_FRAMEWORKS[0]
        if results["framework"] != framework:
            raise PointError(f"{path}: a selection of {results['framework']} snapshots, not of {framework}")
        if "scenes" not in results:
            raise PointError(f"{path}: names no scenes (an older select_snapshot.py wrote it): run it again")
        if not results["snapshots"]:
            raise PointError(f"{path}: validated no snapshot yet")
        replicas = results["settings"]["replicas"]
        return [
            _point(
                f"{label} {row['strikes']:,}" + (" (chosen)" if row["file"] == results.get("chosen") else ""),
                path, results["scenes"], replicas, results["partial"], row,
            )
            for row in results["snapshots"]
        ]
    except (KeyError, TypeError) as error:
        raise PointError(f"{path}: no {framework} figures in it (missing {error})") from error


def check_comparable(points: list[dict]) -> None:
    first = points[0]
    for point in points:
        if point["partial"]:
            raise PointError(f"{point['path']}: a partial run (its evaluation stopped early)")
        if point["scenes"] != first["scenes"] or point["replicas"] != first["replicas"]:
            raise PointError(
                f"{point['path']}: {len(point['scenes'])} scenes x {point['replicas']} replicas, not the "
                f"{len(first['scenes'])} x {first['replicas']} of {first['path']}; points must share their scenes"
            )


def pareto_front(points: list[dict]) -> set[str]:
    """Labels of the points that no other point beats: at least its success at no more APD, and
    strictly better in one of the two."""
    front = set()
    for point in points:
        dominated = any(
            other["success"] >= point["success"]
            and other["apd"] <= point["apd"]
            and (other["success"] > point["success"] or other["apd"] < point["apd"])
            for other in points
        )
        if not dominated:
            front.add(point["label"])
    return front


def _error_bars(value: float, interval: tuple[float, float], scale: float) -> list[list[float]]:
    return [[scale * (value - interval[0])], [scale * (interval[1] - value)]]


def draw(path: Path, points: list[dict], targets: dict) -> None:
    front = pareto_front(points)
    figure, axes = plt.subplots(1, 2, figsize=(11, 5), sharex=True)
    panels = (("success", "success %"), ("collision_free", "collision-free success %"))
    for ax, (key, title) in zip(axes, panels):
        for index, point in enumerate(points):
            color = f"C{index % 10}"
            ax.errorbar(
                1e3 * point["apd"], 100 * point[key],
                xerr=_error_bars(point["apd"], point["apd_ci"], 1e3),
                yerr=_error_bars(point[key], point[f"{key}_ci"], 100),
                fmt="o", capsize=3, color=color, label=point["label"],
                markerfacecolor=color if point["label"] in front else "white",
            )
        paper = points[0]["paper"]
        if key == "success" and paper:
            ax.plot(1e3 * paper["avg_apd"], 100 * paper["success_rate"], "k*", markersize=12,
                    label="paper's global agent (its 12 scenes)")
        ax.axhline(100 * targets[key], color="grey", linestyle="--", linewidth=1)
        ax.axvline(1e3 * targets["apd"], color="grey", linestyle="--", linewidth=1)
        ax.set_xscale("log")  # the settings tried span orders of magnitude of disturbance
        ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("Average APD x 1e-3, log scale (lower is better)")
        ax.set_ylabel(title)
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    # Below both panels, where no point can sit under it.
    handles, labels = axes[0].get_legend_handles_labels()
    columns = min(3, len(labels))
    figure.legend(handles, labels, loc="lower center", ncol=columns, fontsize=8)
    rows = -(-len(labels) // columns)
    first = points[0]
    figure.suptitle(f"Global RL over the settings tried, {len(first['scenes'])} scenes x {first['replicas']} replicas "
                    f"each, 95 % intervals\nfilled: on the Pareto front of success and APD; dashed: the targets",
                    fontsize=10)
    figure.tight_layout(rect=(0, 0.05 * rows + 0.02, 1, 1))
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=110)
    plt.close(figure)


def _cell(point: dict, key: str, scale: float, digits: int) -> str:
    return f"{scale * point[key]:.{digits}f} {format_interval(point, key, scale, digits)}"


def table(points: list[dict]) -> str:
    front = pareto_front(points)
    rows = [f"{'setting':24} | {'success %':>18} | {'collision-free %':>18} | {'APD x 1e-3':>22} | front"]
    for point in points:
        rows.append(f"{point['label'][:24]:24} | {_cell(point, 'success', 100, 1):>18} "
                    f"| {_cell(point, 'collision_free', 100, 1):>18} | {_cell(point, 'apd', 1e3, 2):>22} "
                    f"| {'yes' if point['label'] in front else ''}")
    return "\n".join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("points", nargs="+", metavar="LABEL=RESULTS.json",
                        help="one evaluate.py results file of a global policy, with its label")
    parser.add_argument("--out", type=Path, required=True, help="the figure to write (PNG)")
    parser.add_argument("--framework", help="framework key in the files (default: each file's first of "
                        f"{', '.join(GLOBAL_FRAMEWORKS)})")
    parser.add_argument("--target-success", type=float, default=0.9, help="dashed line (default 0.9)")
    parser.add_argument("--target-collision-free", type=float, default=0.75, help="dashed line (default 0.75)")
    parser.add_argument("--target-apd", type=float, default=20e-3, help="dashed line (default 0.020)")
    args = parser.parse_args(argv)
    try:
        points = [point for spec in args.points for point in read_points(spec, args.framework)]
        labels = [point["label"] for point in points]
        if len(set(labels)) != len(labels):
            raise PointError(f"labels repeat: {labels}")
        check_comparable(points)
        check_writable(args.out)
    except (PointError, OSError) as error:
        print(f"pareto.py: {error}", file=sys.stderr)
        return 2
    draw(args.out, points, {"success": args.target_success, "collision_free": args.target_collision_free,
                            "apd": args.target_apd})
    print(table(points))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
