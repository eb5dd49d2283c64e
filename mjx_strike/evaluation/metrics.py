"""Metrics of push-by-strike episodes: the paper's APD, AAD and success rate, and more.

Poses are in the table frame (origin at the centre of the table top, z up, yaw about z);
positions are in metres, yaws in radians.

APD (average positional disturbance) of one scene is the sum over its obstacles of the
distance each obstacle's centre moved in the table plane; AAD (average angular disturbance)
is the sum of each obstacle's yaw change, wrapped to [0, pi]. The paper averages both over
scenes and reports APD x 1e-3 (``PAPER_TABLE_I`` holds its numbers in metres). A yaw change is
the body's rotation: the 90-degree symmetry of a cube's footprint is not folded in, as in the
paper, but a cylinder's yaw says nothing about the scene, so ``angular_disturbance`` takes a
mask of the obstacles whose yaw counts.

Replicas. Each scene may be run several times with tiny perturbations (replicas), since one
strike's outcome is chaotic in the contact; a scene's figure is the mean over its replicas, and
the reported figure the mean over scenes. Intervals count both levels. Rates (success,
collision-free success, disturbed episodes) get Wilson's score interval, which stays inside
[0, 1] and behaves at 0 % and 100 % where the normal approximation collapses to a point, on the
effective number of independent trials (``clustered_proportion_interval``). Means get Student's
t interval of the per-scene means, mean +- t(S - 1) * s / sqrt(S) over S scenes, whose spread
holds both the scenes' and the replicas' variation; with one scene it is (nan, nan).
"""

import math

import numpy as np
from scipy import stats

from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD

PAPER_TABLE_I = {
    "global_rl": {"success_rate": 0.625, "avg_apd": 53.07e-3, "avg_aad": 0.53},
    "astar_lowlevel": {"success_rate": 1.0, "avg_apd": 6.06e-3, "avg_aad": 0.49},
    # The paper has no such frameworks.
    "global_shielded": None,
    "mjx_lookahead": None,
}

# What every per-scene record given to ``summarize`` holds: success (bool), apd (m), aad (rad),
# final_position_error (m, target centre to goal), final_yaw_error (rad, in [0, pi]), strikes
# (int), max_obstacle_displacement (m, the largest planar displacement of any obstacle).
REQUIRED_KEYS = (
    "success",
    "apd",
    "aad",
    "final_position_error",
    "final_yaw_error",
    "strikes",
    "max_obstacle_displacement",
)


def wrap_angle(angle):
    """Angle(s) wrapped to (-pi, pi]; a float for a scalar, else an array."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    # mod can round up to exactly 2 pi for a tiny negative argument, giving -pi.
    wrapped = np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def yaw_change(yaw_init, yaw_final):
    """|yaw_final - yaw_init| wrapped, in [0, pi]: 3.1 -> -3.1 is a turn of 2 pi - 6.2."""
    difference = np.asarray(yaw_final, dtype=float) - np.asarray(yaw_init, dtype=float)
    change = np.abs(wrap_angle(difference))
    return float(change) if np.ndim(change) == 0 else change


def positional_disturbance(init_xy, final_xy):
    """APD of one scene: sum over obstacles of |final xy - init xy|; arrays [M, 2]."""
    init_xy = np.asarray(init_xy, dtype=float)
    final_xy = np.asarray(final_xy, dtype=float)
    if init_xy.ndim != 2 or init_xy.shape[1] != 2 or init_xy.shape != final_xy.shape:
        raise ValueError(
            f"init_xy and final_xy must both have shape [M, 2], got {init_xy.shape} and "
            f"{final_xy.shape}"
        )
    return float(np.linalg.norm(final_xy - init_xy, axis=1).sum())


def angular_disturbance(init_yaw, final_yaw, yaw_counts=None):
    """AAD of one scene: sum over obstacles of their wrapped |yaw change|; arrays [M].

    ``yaw_counts`` (bool [M], default all True) selects the obstacles whose yaw means something;
    pass False for cylinders, whose yaw a simulator may report but which looks the same.
    """
    init_yaw = np.asarray(init_yaw, dtype=float).reshape(-1)
    final_yaw = np.asarray(final_yaw, dtype=float).reshape(-1)
    if init_yaw.shape != final_yaw.shape:
        raise ValueError(
            f"init_yaw and final_yaw must have the same length, got {init_yaw.size} and "
            f"{final_yaw.size}"
        )
    changes = np.abs(wrap_angle(final_yaw - init_yaw)).reshape(-1)
    if yaw_counts is not None:
        mask = np.asarray(yaw_counts, dtype=bool).reshape(-1)
        if mask.shape != changes.shape:
            raise ValueError(f"yaw_counts must have {changes.size} entries, got {mask.size}")
        changes = changes[mask]
    return float(changes.sum())


def _check_confidence(confidence):
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")


def wilson_interval(successes, trials, confidence=0.95):
    """Wilson score interval (low, high) for a proportion of ``successes`` in ``trials``."""
    _check_confidence(confidence)
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")
    interval = stats.binomtest(int(successes), int(trials)).proportion_ci(confidence, method="wilson")
    return float(interval.low), float(interval.high)


def mean_interval(values, confidence=0.95):
    """(mean, low, high): the mean and its Student's t interval; (mean, nan, nan) for one value."""
    _check_confidence(confidence)
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size == 0:
        raise ValueError("mean_interval needs at least one value")
    mean = float(values.mean())
    if values.size == 1:
        return mean, math.nan, math.nan
    standard_error = float(values.std(ddof=1)) / math.sqrt(values.size)
    half_width = float(stats.t.ppf(0.5 + confidence / 2.0, values.size - 1)) * standard_error
    return mean, mean - half_width, mean + half_width


def clustered_proportion_interval(scene_rates, replicas, confidence=0.95):
    """Wilson interval of a rate measured on ``replicas`` episodes of each scene, ``scene_rates``
    being each scene's fraction of them.

    Replicas of one scene are not independent trials, so the interval is Wilson's on the
    effective number of trials, all episodes divided by Kish's design effect: the variance of the
    per-scene rates against that of independent trials, kept in [1, replicas]. Where the rates
    cannot tell how alike a scene's replicas are (one scene, or a rate of 0 or 1) each scene
    counts as one trial. With one replica this is Wilson's interval over scenes.
    """
    rates = np.asarray(scene_rates, dtype=float).reshape(-1)
    if rates.size == 0:
        raise ValueError("clustered_proportion_interval needs at least one scene")
    rate = float(rates.mean())
    if rates.size > 1 and 0.0 < rate < 1.0:
        design_effect = replicas * float(rates.var(ddof=1)) / (rate * (1.0 - rate))
    else:
        design_effect = float(replicas)
    design_effect = min(max(design_effect, 1.0), float(replicas))
    trials = max(1, round(rates.size * replicas / design_effect))
    return wilson_interval(round(rate * trials), trials, confidence)


def _is_real(value):
    numeric = isinstance(value, (int, float, np.integer, np.floating))
    return numeric and not isinstance(value, (bool, np.bool_))


def _scene_label(index, record):
    name = record.get("name")
    return f"scene {index}" + (f" ({name!r})" if name is not None else "")


def _check_record(index, record):
    if not isinstance(record, dict):
        raise ValueError(
            f"scene {index}: a per-scene record must be a dict, got {type(record).__name__}")
    label = _scene_label(index, record)
    missing = [key for key in REQUIRED_KEYS if key not in record]
    if missing:
        raise ValueError(f"{label} is missing {', '.join(missing)}")
    if not isinstance(record["success"], (bool, np.bool_)):
        raise ValueError(f"{label}: success must be a bool, got {record['success']!r}")
    for key in REQUIRED_KEYS[1:]:
        value = record[key]
        if not _is_real(value) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{label}: {key} must be a finite non-negative number, got {value!r}")
    if int(record["strikes"]) != record["strikes"]:
        raise ValueError(f"{label}: strikes must be a whole number, got {record['strikes']!r}")


def group_by_scene(episodes):
    """Episode records grouped by their ``name``: a list of (name, [records]) in the order the
    scenes first appear, each scene's replicas in the order given."""
    groups: dict = {}
    for record in episodes:
        groups.setdefault(record["name"], []).append(record)
    return list(groups.items())


def _is_collision_free(record, threshold):
    return bool(record["success"]) and record["max_obstacle_displacement"] <= threshold


def scene_summary(name, replicas, disturbance_threshold=COLLISION_FREE_THRESHOLD):
    """One scene's figures over its replica episodes: their rates and the means of every
    ``REQUIRED_KEYS`` number, the smallest and largest APD, and the records themselves."""
    count = len(replicas)
    apds = [record["apd"] for record in replicas]
    summary = {
        "name": name,
        "num_replicas": count,
        "success_rate": sum(bool(record["success"]) for record in replicas) / count,
        "collision_free_success_rate": sum(
            _is_collision_free(record, disturbance_threshold) for record in replicas) / count,
        "disturbed_fraction": sum(
            record["max_obstacle_displacement"] > disturbance_threshold for record in replicas) / count,
        "apd_min": float(min(apds)),
        "apd_max": float(max(apds)),
    }
    for key in REQUIRED_KEYS[1:]:
        summary[key] = float(np.mean([record[key] for record in replicas]))
    summary["replicas"] = list(replicas)
    return summary


def summarize(episodes, confidence=0.95, disturbance_threshold=COLLISION_FREE_THRESHOLD):
    """Aggregate episode records (dicts with ``REQUIRED_KEYS``) into the reported metrics.

    Records with the same ``name`` are replicas of one scene (every scene must have as many);
    a record without a name is a scene of its own. Each figure is the mean over scenes of the
    per-scene mean over replicas, with a ``<name>_ci`` (low, high) interval at ``confidence``
    that accounts for both levels: for means, Student's t interval of the per-scene means (their
    spread holds the scenes' and the replicas'); for rates, :func:`clustered_proportion_interval`.

    Returns ``num_scenes``, ``num_replicas``, ``num_episodes``, the rates ``success_rate``,
    ``collision_free_success_rate`` (goal reached and no obstacle moved more than
    ``disturbance_threshold``, default 1 cm) and ``disturbed_fraction`` (some obstacle moved
    more than that), the means ``avg_apd``, ``avg_aad`` (Table I), ``mean_final_position_error``,
    ``mean_final_yaw_error``, ``mean_strikes``, and ``per_scene`` (:func:`scene_summary` of each
    scene). Means run over all episodes, failed ones included. Any other key that holds a real
    number (not a bool) in every record, such as a planning time or a path length, is averaged
    into ``mean_<key>``; other extra keys (a scene name) are ignored. Intervals of quantities
    that are never negative in the records are clipped at 0.
    """
    records = list(episodes)
    if not records:
        raise ValueError("summarize needs at least one episode record")
    for index, record in enumerate(records):
        _check_record(index, record)
    named = [record if "name" in record else {**record, "name": f"scene {index}"}
             for index, record in enumerate(records)]
    scenes = group_by_scene(named)
    replicas = {len(group) for _, group in scenes}
    if len(replicas) != 1:
        counts = ", ".join(f"{name!r}: {len(group)}" for name, group in scenes)
        raise ValueError(f"every scene needs as many replicas; got {counts}")
    (replicas,) = replicas
    summary = {"num_scenes": len(scenes), "num_replicas": replicas, "num_episodes": len(records)}

    def add_rate(name, flag):
        rates = [sum(flag(record) for record in group) / replicas for _, group in scenes]
        summary[name] = float(np.mean(rates))
        summary[f"{name}_ci"] = clustered_proportion_interval(rates, replicas, confidence)

    def add_mean(name, key):
        values = [record[key] for record in records]
        scene_means = [np.mean([record[key] for record in group]) for _, group in scenes]
        mean, low, high = mean_interval(scene_means, confidence)
        if min(values) >= 0:
            low = max(low, 0.0)  # a quantity that cannot be negative: clip its interval at 0
        summary[name] = mean
        summary[f"{name}_ci"] = (low, high)

    add_rate("success_rate", lambda record: bool(record["success"]))
    add_rate("collision_free_success_rate",
             lambda record: _is_collision_free(record, disturbance_threshold))
    add_rate("disturbed_fraction",
             lambda record: record["max_obstacle_displacement"] > disturbance_threshold)
    add_mean("avg_apd", "apd")
    add_mean("avg_aad", "aad")
    add_mean("mean_final_position_error", "final_position_error")
    add_mean("mean_final_yaw_error", "final_yaw_error")
    add_mean("mean_strikes", "strikes")

    extras = [key for key in records[0] if key not in REQUIRED_KEYS]
    for key in extras:
        if all(key in record and _is_real(record[key]) and math.isfinite(record[key])
               for record in records):
            add_mean(f"mean_{key}", key)
    summary["per_scene"] = [scene_summary(name, group, disturbance_threshold)
                            for name, group in scenes]
    return summary
