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

Intervals. The success rate and the fraction of disturbed scenes are proportions: their
interval is Wilson's score interval, which stays inside [0, 1] and behaves at 0 % and 100 %
where the normal approximation collapses to a point. Means get Student's t interval
mean +- t(n - 1) * s / sqrt(n) with the sample standard deviation s, the right width for the
dozen scenes of the paper's test set; with one scene it is (nan, nan).
"""

import math
from statistics import NormalDist

import numpy as np

PAPER_TABLE_I = {
    "global_rl": {"success_rate": 0.625, "avg_apd": 53.07e-3, "avg_aad": 0.53},
    "astar_lowlevel": {"success_rate": 1.0, "avg_apd": 6.06e-3, "avg_aad": 0.49},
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


def _normal_quantile(confidence):
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes, trials, confidence=0.95):
    """Wilson score interval (low, high) for a proportion of ``successes`` in ``trials``."""
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")
    z = _normal_quantile(confidence)
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2.0 * trials)) / denominator
    half_width = z / denominator * math.sqrt(p * (1.0 - p) / trials
                                             + z * z / (4.0 * trials * trials))
    return max(0.0, centre - half_width), min(1.0, centre + half_width)


def _student_t_central_probability(t, df):
    """P(|T| <= t) for Student's t with integer df (Abramowitz & Stegun 26.7.3 and 26.7.4)."""
    theta = math.atan(t / math.sqrt(df))
    cos2 = math.cos(theta) ** 2
    if df % 2 == 1:
        series, term = 0.0, math.cos(theta)
        for k in range(1, (df - 1) // 2 + 1):
            series += term
            term *= cos2 * (2 * k) / (2 * k + 1)
        return 2.0 / math.pi * (theta + math.sin(theta) * series)
    series, term = 0.0, 1.0
    for k in range(1, df // 2 + 1):
        series += term
        term *= cos2 * (2 * k - 1) / (2 * k)
    return math.sin(theta) * series


# Above this many degrees of freedom the Cornish-Fisher series is exact to ~1e-10.
_EXACT_T_MAX_DF = 100


def student_t_critical(df, confidence=0.95):
    """Two-sided critical value t with P(|T| <= t) = confidence, T ~ Student's t(df)."""
    z = _normal_quantile(confidence)
    if df < 1 or int(df) != df:
        raise ValueError(f"df must be a positive integer, got {df}")
    df = int(df)
    if df > _EXACT_T_MAX_DF:
        # Abramowitz & Stegun 26.7.5.
        g1 = (z**3 + z) / 4.0
        g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96.0
        g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384.0
        g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160.0
        return z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4
    low, high = z, 2.0 * z
    while _student_t_central_probability(high, df) < confidence:
        low, high = high, 2.0 * high
    for _ in range(200):
        middle = 0.5 * (low + high)
        if middle in (low, high):
            break
        if _student_t_central_probability(middle, df) < confidence:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def mean_interval(values, confidence=0.95):
    """(mean, low, high): the mean and its Student's t interval; (mean, nan, nan) for one value."""
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size == 0:
        raise ValueError("mean_interval needs at least one value")
    mean = float(values.mean())
    if values.size == 1:
        return mean, math.nan, math.nan
    standard_error = float(values.std(ddof=1)) / math.sqrt(values.size)
    half_width = student_t_critical(values.size - 1, confidence) * standard_error
    return mean, mean - half_width, mean + half_width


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


def summarize(per_scene, confidence=0.95, disturbance_threshold=0.01):
    """Aggregate per-scene records (dicts with ``REQUIRED_KEYS``) into the reported metrics.

    Returns a dict with ``num_scenes`` and, each with a ``<name>_ci`` (low, high) interval at
    ``confidence``: ``success_rate``, ``avg_apd``, ``avg_aad`` (Table I),
    ``mean_final_position_error``, ``mean_final_yaw_error``, ``mean_strikes`` and
    ``disturbed_fraction`` (scenes whose max_obstacle_displacement exceeds
    ``disturbance_threshold``, default 1 cm). Means run over all scenes, failed ones included.
    Any other key that holds a real number (not a bool) in every record, such as a planning
    time or a path length, is averaged into ``mean_<key>`` with its interval; other extra keys
    (a scene name) are ignored. Intervals of quantities that are never negative in the records
    are clipped at 0.
    """
    records = list(per_scene)
    if not records:
        raise ValueError("summarize needs at least one per-scene record")
    for index, record in enumerate(records):
        _check_record(index, record)
    n = len(records)
    summary = {"num_scenes": n}

    def add_proportion(name, flags):
        count = int(sum(bool(flag) for flag in flags))
        summary[name] = count / n
        summary[f"{name}_ci"] = wilson_interval(count, n, confidence)

    def add_mean(name, key):
        values = [record[key] for record in records]
        mean, low, high = mean_interval(values, confidence)
        if min(values) >= 0:
            low = max(low, 0.0)  # a quantity that cannot be negative: clip its interval at 0
        summary[name] = mean
        summary[f"{name}_ci"] = (low, high)

    add_proportion("success_rate", [record["success"] for record in records])
    add_mean("avg_apd", "apd")
    add_mean("avg_aad", "aad")
    add_mean("mean_final_position_error", "final_position_error")
    add_mean("mean_final_yaw_error", "final_yaw_error")
    add_mean("mean_strikes", "strikes")
    add_proportion("disturbed_fraction", [
        record["max_obstacle_displacement"] > disturbance_threshold for record in records])

    extras = [key for key in records[0] if key not in REQUIRED_KEYS]
    for key in extras:
        if all(key in record and _is_real(record[key]) and math.isfinite(record[key])
               for record in records):
            add_mean(f"mean_{key}", key)
    return summary
