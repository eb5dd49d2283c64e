"""What an evaluation reports: Table I and the further metrics as text, the results file, and the
machine a result was measured on."""

from __future__ import annotations

import json
import os
from pathlib import Path

from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.evaluation import metrics
from mjx_strike.evaluation.frameworks import FRAMEWORK_LABELS, FRAMEWORKS
from mjx_strike.files import atomic_path


def machine_description() -> dict:
    """What a result was measured on: the CPU, the platform, JAX's backend and the versions of
    the packages that decide the physics and the arithmetic."""
    import importlib.metadata
    import platform

    import jax

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            names = [line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    packages = ("mujoco", "mujoco-mjx", "jax", "jaxlib", "numpy", "scipy", "flax")
    return {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax_backend": jax.default_backend(),
        "versions": {name: importlib.metadata.version(name) for name in packages},
    }




def format_interval(summary: dict, key: str, scale: float, digits: int) -> str:
    """The 95 % interval of ``summary[key]`` as "[low, high]" in units of ``scale``; "-" where none."""
    low, high = summary.get(f"{key}_ci") or (None, None)
    if low is None:
        return "-"
    return f"[{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def format_table(results: dict) -> str:
    """Table I (ours beside the paper's) and the further metrics, as plain text."""
    frameworks = results["frameworks"]
    present = [f for f in FRAMEWORKS if f in frameworks]
    first = frameworks[present[0]] if present else {"num_scenes": 0, "num_replicas": 0}
    scenes, replicas = first["num_scenes"], first["num_replicas"]
    threshold = 100 * results.get("settings", {}).get("disturbance_threshold", COLLISION_FREE_THRESHOLD)
    lines = [
        "PARTIAL: interrupted; the scenes whose every replica finished" if results.get("partial") else "",
        f"Table I: ours on {scenes} scenes x {replicas} replicas = {scenes * replicas} episodes "
        "(95% interval over scenes and replicas), the paper's on its own 12 scenes",
        f"{'':<19}| {'success %':^26}| {'collision-free %':^18}| {'Average APD x 1e-3':^31}"
        f"| {'Average AAD (rad)':^28}",
        f"{'framework':<19}| {'ours':>6} {'paper':>6} {'interval':>11} | {'ours':>5} {'interval':>11} |"
        f" {'ours':>7} {'paper':>6} {'interval':>15} | {'ours':>5} {'paper':>5} {'interval':>15}",
    ]
    for framework in present:
        s, paper = frameworks[framework], metrics.PAPER_TABLE_I[framework]
        if paper is None:
            paper_success, paper_apd, paper_aad = f"{'-':>6}", f"{'-':>6}", f"{'-':>5}"
        else:
            paper_success = f"{100 * paper['success_rate']:>6.1f}"
            paper_apd, paper_aad = f"{1e3 * paper['avg_apd']:>6.2f}", f"{paper['avg_aad']:>5.2f}"
        success = f"{100 * s['success_rate']:>6.1f} {paper_success}"
        apd = f"{1e3 * s['avg_apd']:>7.2f} {paper_apd}"
        aad = f"{s['avg_aad']:>5.2f} {paper_aad}"
        lines.append(
            f"{FRAMEWORK_LABELS[framework]:<19}|"
            f" {success} {format_interval(s, 'success_rate', 100, 0):>11} |"
            f" {100 * s['collision_free_success_rate']:>5.1f}"
            f" {format_interval(s, 'collision_free_success_rate', 100, 0):>11} |"
            f" {apd} {format_interval(s, 'avg_apd', 1e3, 1):>15} |"
            f" {aad} {format_interval(s, 'avg_aad', 1, 2):>15}"
        )
    lines += [
        f"collision-free: the goal reached and no obstacle moved more than {threshold:g} cm",
        "",
        "Further metrics (means over scenes and replicas)",
        f"{'framework':<19}| {'pos err cm':>10} {'yaw err':>8} {'strikes':>8} {'path m':>7}"
        f" {'plan ms':>8} {'episode s':>10} {f'moved >{threshold:g}cm':>11} {'not executed':>13}",
    ]
    for framework in present:
        s = frameworks[framework]
        planning = s.get("mean_planning_time_s")
        lines.append(
            f"{FRAMEWORK_LABELS[framework]:<19}| {100 * s['mean_final_position_error']:>10.2f}"
            f" {s['mean_final_yaw_error']:>8.2f} {s['mean_strikes']:>8.1f} {s['mean_path_length']:>7.3f}"
            f" {'-' if planning is None else f'{1e3 * planning:.1f}':>8} {s['mean_wall_clock_s']:>10.2f}"
            f" {100 * s['disturbed_fraction']:>10.0f}%"
            f" {s['mean_unreachable_strikes'] + s['mean_blocked_strikes']:>13.2f}"
        )
    lines.append(
        "pos/yaw err: target to goal at the end; path: the target's; moved: episodes in which an "
        "obstacle moved more than that; not executed: strikes per episode out of reach or onto an "
        "obstacle"
    )
    if "global_shielded" in present:
        s = frameworks["global_shielded"]
        lines += [
            "",
            f"Global RL + shield: {_decision_time(s)}; {s['mean_shield_vetoes']:.1f} of the agent's favourite "
            f"strikes vetoed per episode, {s['mean_shield_none_clear']:.1f} decisions with no candidate clear; the "
            f"played strike's prediction {_predictions_within_1cm(s)}",
        ]
    if "mjx_lookahead" in present:
        s = frameworks["mjx_lookahead"]
        lines += [
            "",
            f"MJX lookahead: {_decision_time(s)}; the best sequence's predicted first strike "
            f"{_predictions_within_1cm(s)}",
        ]
        if "mean_stalled_strikes" in s:
            lines.append(
                f"{s['mean_stalled_strikes']:.1f} decisions per episode stalled: no candidate sequence scored above "
                "zero (--lookahead-stalled-weight sets what they charge for disturbance)"
            )
        if s.get("mean_detoured"):
            lines.append(f"{100 * s['mean_detoured']:.0f}% of episodes switched to the detour (--lookahead-detour)")
    if replicas > 1:
        lines += ["", "Scenes whose replicas spread most in APD x 1e-3 (mean, min to max)"]
        for framework in present:
            spread = sorted(
                frameworks[framework]["per_scene"], key=lambda s: s["apd_max"] - s["apd_min"], reverse=True
            )[:3]
            worst = ", ".join(
                f"{s['name']} {1e3 * s['apd']:.1f} ({1e3 * s['apd_min']:.1f} to {1e3 * s['apd_max']:.1f})"
                for s in spread
            )
            lines.append(f"{FRAMEWORK_LABELS[framework]:<19}| {worst}")
    return "\n".join(lines).lstrip("\n")




def _decision_time(summary: dict) -> str:
    return f"{summary['mean_decision_time_s']:.2f} s per decision (episodes' medians)"


def _predictions_within_1cm(summary: dict) -> str:
    """How often a planner's prediction of the strike it made came true, as the report words it."""
    within = summary["mean_predictions_within_1cm"] / max(summary["mean_predictions"], 1e-12)
    return f"put the target within 1 cm of where the arm's did in {100 * within:.0f}% of strikes"


def write_json(path, results: dict) -> None:
    with atomic_path(Path(path)) as temporary:
        # Compact: a results file holds every replica of every scene.
        text = json.dumps(results, separators=(",", ":"), allow_nan=False)
        temporary.write_text(text + "\n", encoding="utf-8")
