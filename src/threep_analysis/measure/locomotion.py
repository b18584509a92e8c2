"""Locomotion estimators: per-trial path, heading, position along the path, raw and
Kalman body velocity, mean speed, vertical oscillation, cycle count and usability; per
condition aggregation; speed-vs-frequency summaries (max speed, vertical-sd slope)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numba import njit

from threep_analysis.measure.claws import (
    UNKNOWN,
    classify_states,
    claw_along_path_mm,
    claw_velocity,
    state_fractions,
    state_labels,
)
from threep_analysis.measure.kalman import measurement_sd_mm, median_exact, smooth_ca
from threep_analysis.measure.stats import _percentile_ci

KINEMATICS_COLUMNS = [
    "trial",
    "frame",
    "time_s",
    "body_s_mm",
    "body_vel_raw_mm_s",
    "body_vel_kf_mm_s",
    "body_z_mm",
    "claw_front_vel_mm_s",
    "claw_rear_vel_mm_s",
    "claw_front_state",
    "claw_rear_state",
]
TRIALS_COLUMNS = [
    "trial",
    "setup",
    "amplitude",
    "frequency_hz",
    "mean_speed_mm_s",
    "net_speed_mm_s",
    "vertical_sd_mm",
    "n_cycles",
    "used",
    "reason",
]


def _fill_gaps(y: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN (edges held); all-NaN stays NaN."""
    ok = np.isfinite(y)
    if ok.all() or not ok.any():
        return y.copy()
    idx = np.arange(y.size)
    return np.interp(idx, idx[ok], y[ok])


@njit(cache=True)
def _bridge_gaps(y):  # pragma: no cover - compiled
    """:func:`_fill_gaps` compiled (same arithmetic as ``np.interp``) for a series whose
    first and last samples are finite."""
    out = y.copy()
    n = y.shape[0]
    last = -1
    for i in range(n):
        if np.isfinite(y[i]):
            if last >= 0 and i - last > 1:
                slope = (y[i] - y[last]) / (i - last)
                for k in range(last + 1, i):
                    out[k] = slope * (k - last) + y[last]
            last = i
    return out


@njit(cache=True)
def _finite_rows(a):  # pragma: no cover - compiled
    """Rows of the 2-D ``a`` that are all finite (bool, n), their count, and the first
    and last such row (-1 if none): ``np.all(np.isfinite(a), axis=1)`` and friends."""
    n = a.shape[0]
    k = a.shape[1]
    ok = np.empty(n, dtype=np.bool_)
    cnt = 0
    first = -1
    last = -1
    for i in range(n):
        good = True
        for j in range(k):
            if not np.isfinite(a[i, j]):
                good = False
                break
        ok[i] = good
        if good:
            cnt += 1
            if first < 0:
                first = i
            last = i
    return ok, cnt, first, last


@njit(cache=True)
def _gradient_uniform(f, dt):  # pragma: no cover - compiled
    """``np.gradient(f, dt)`` (edge order 1) for n >= 2, same arithmetic."""
    n = f.shape[0]
    out = np.empty(n)
    two_dt = 2.0 * dt
    for i in range(1, n - 1):
        out[i] = (f[i + 1] - f[i - 1]) / two_dt
    out[0] = (f[1] - f[0]) / dt
    out[n - 1] = (f[n - 1] - f[n - 2]) / dt
    return out


def cycle_average(y: np.ndarray, window: int) -> np.ndarray:
    """Moving average over ``window`` samples, only where the window is complete (length
    ``n - window + 1``; value i is the mean of samples i..i+window-1). A boxcar one drive
    period long removes the drive frequency and all its harmonics exactly."""
    y = np.asarray(y, dtype=float)
    c = np.concatenate(([0.0], np.cumsum(y)))
    return (c[window:] - c[:-window]) / window


@dataclass(frozen=True)
class PathResult:
    """Cycle-averaged path of a trial.

    ``path_xy_mm`` (n, 2) path point per frame (clamped at the ends), ``heading_xy`` (n, 2)
    unit tangent, ``path_s_mm`` (n,) arc length at each frame, ``length_mm`` arc length of
    the complete-window path, ``duration_s`` its time span, ``mean_speed_mm_s`` (path
    length / duration: the speed the analysis uses), ``net_displacement_mm`` (straight
    distance from the path's first to its last point) and ``net_speed_mm_s`` (net
    displacement / duration; <= the mean speed, equal on a straight path)."""

    path_xy_mm: np.ndarray
    heading_xy: np.ndarray
    path_s_mm: np.ndarray
    length_mm: float
    duration_s: float
    mean_speed_mm_s: float
    net_displacement_mm: float = float("nan")
    net_speed_mm_s: float = float("nan")


def cycle_averaged_path(xy_mm: np.ndarray, dt_s: float, frequency_hz: float) -> PathResult:
    """Path of the body averaged over the drive period, and the speed along it.

    The xy track (gaps linearly bridged) is boxcar-averaged over one drive period
    (``round(1 / (f dt))`` samples), which removes the within-cycle surge and lateral sway
    while keeping drift and turns. Mean speed = arc length of this path / its duration.
    Why not the mean of |smoothed velocity|: that includes the within-cycle sway and the
    noise (a positive bias), and for stop-start gaits it is not the progress made. The
    arc length of the averaged path is biased only by the residual noise after averaging
    (its step noise is ~sigma sqrt(2) / window per sample, small against the progress).
    Only the span from the first to the last tracked frame is used (see below).
    """
    xy = np.asarray(xy_mm, dtype=float)
    ok = np.flatnonzero(np.all(np.isfinite(xy), axis=1))
    span = (int(ok[0]), int(ok[-1]) + 1) if ok.size else None
    return _path_on_span(xy, dt_s, frequency_hz, span)


def _path_on_span(
    xy: np.ndarray, dt_s: float, frequency_hz: float, span: tuple[int, int] | None
) -> PathResult:
    """:func:`cycle_averaged_path` given the tracked span ``(first, last + 1)`` of the
    finite rows of ``xy`` (None: no finite row)."""
    n = xy.shape[0]
    window = max(int(round(1.0 / (frequency_hz * dt_s))), 1)
    # only the tracked span (first to last tracked frame) is used: untracked frames at the
    # ends (the robot leaving the field of view) would otherwise be filled with the edge
    # position and count as time without progress (speed 10-20 % low at 20-90 Hz on
    # virtual-lab runs that leave the view); interior gaps are bridged linearly
    if span is None or span[1] - span[0] < window + 1:
        nan2 = np.full((n, 2), np.nan)
        return PathResult(nan2, nan2, np.full(n, np.nan), float("nan"), float("nan"),
                          float("nan"))
    i0, i1 = span
    m = i1 - i0
    sub = xy[i0:i1]
    p_sub, h_sub, s_sub, length = _path_kernel(
        _bridge_gaps(np.ascontiguousarray(sub[:, 0])),
        _bridge_gaps(np.ascontiguousarray(sub[:, 1])),
        window,
    )
    if i0 == 0 and i1 == n:
        path_xy, heading, s_frame = p_sub, h_sub, s_sub
    else:  # frames outside the tracked span take the nearest tracked frame's values
        idx = np.clip(np.arange(n) - i0, 0, m - 1)
        path_xy, heading, s_frame = p_sub[idx], h_sub[idx], s_sub[idx]
    duration = (m - window) * dt_s
    net = float(np.hypot(*(p_sub[-1] - p_sub[0])))
    return PathResult(
        path_xy_mm=path_xy,
        heading_xy=heading,
        path_s_mm=s_frame,
        length_mm=float(length),
        duration_s=float(duration),
        mean_speed_mm_s=float(length / duration) if duration > 0 else float("nan"),
        net_displacement_mm=net,
        net_speed_mm_s=net / duration if duration > 0 else float("nan"),
    )


@njit(cache=True)
def _path_kernel(x, y, window):  # pragma: no cover - compiled
    """Boxcar path (complete windows), arc length, unit tangent (central differences,
    one-sided at the ends; the overall direction where the path does not move), mapped to
    frames (frame k -> window centred on k, clamped). Returns (path (n,2), heading (n,2),
    arc length per frame (n,), total length)."""
    n = x.shape[0]
    m = n - window + 1
    px = np.empty(m)
    py = np.empty(m)
    sx = 0.0
    sy = 0.0
    for i in range(window):
        sx += x[i]
        sy += y[i]
    px[0] = sx / window
    py[0] = sy / window
    for i in range(1, m):
        sx += x[i + window - 1] - x[i - 1]
        sy += y[i + window - 1] - y[i - 1]
        px[i] = sx / window
        py[i] = sy / window
    s_full = np.empty(m)
    s_full[0] = 0.0
    for i in range(1, m):
        s_full[i] = s_full[i - 1] + np.hypot(px[i] - px[i - 1], py[i] - py[i - 1])
    length = s_full[m - 1]
    ox = px[m - 1] - px[0]
    oy = py[m - 1] - py[0]
    on = np.hypot(ox, oy)
    if on > 0:
        ox /= on
        oy /= on
    else:
        ox = 1.0
        oy = 0.0
    tiny = 1e-12 * max(length, 1e-12)
    hx = np.empty(m)
    hy = np.empty(m)
    for i in range(m):
        if m == 1:
            gx = 0.0
            gy = 0.0
        elif i == 0:
            gx = px[1] - px[0]
            gy = py[1] - py[0]
        elif i == m - 1:
            gx = px[m - 1] - px[m - 2]
            gy = py[m - 1] - py[m - 2]
        else:
            gx = 0.5 * (px[i + 1] - px[i - 1])
            gy = 0.5 * (py[i + 1] - py[i - 1])
        g = np.hypot(gx, gy)
        if g <= tiny:
            hx[i] = ox
            hy[i] = oy
        else:
            hx[i] = gx / g
            hy[i] = gy / g
    half = (window - 1) // 2
    path = np.empty((n, 2))
    head = np.empty((n, 2))
    s_frame = np.empty(n)
    for k in range(n):
        j = min(max(k - half, 0), m - 1)
        path[k, 0] = px[j]
        path[k, 1] = py[j]
        head[k, 0] = hx[j]
        head[k, 1] = hy[j]
        s_frame[k] = s_full[j]
    return path, head, s_frame, length


def vertical_sd_mm(time_s: np.ndarray, z_mm: np.ndarray, noise_sd: float | None = None) -> float:
    """Sd (mm) of the vertical position after removing a least-squares linear trend in
    time (valid frames only), corrected for tracking noise: ``sqrt(max(var - sigma^2,
    0))`` with ``sigma`` the measurement-noise sd of z (estimated from the 4th difference,
    :func:`threep_analysis.measure.kalman.measurement_sd_mm`, when ``noise_sd`` is None;
    pass 0 for no correction). Without the correction the sd of a small vertical
    oscillation would be dominated by reconstruction noise (it doubled the sd on
    virtual-lab tracks). NaN with fewer than 3 valid frames."""
    t = np.ascontiguousarray(time_s, dtype=float)
    z = np.ascontiguousarray(z_mm, dtype=float)
    var = _detrended_var(t, z)  # closed-form LS line, compiled (np.polyfit ~10x slower)
    if not np.isfinite(var):
        return float("nan")
    sig = measurement_sd_mm(z) if noise_sd is None else float(noise_sd)
    if not np.isfinite(sig):
        sig = 0.0
    return float(np.sqrt(max(var - sig**2, 0.0)))


@njit(cache=True)
def _detrended_var(t, z):  # pragma: no cover - compiled
    """Sample variance (ddof 1) of z about its LS line in t, over frames where both are
    finite; NaN with fewer than 3 such frames."""
    n = 0
    st = 0.0
    sz = 0.0
    for i in range(t.shape[0]):
        if np.isfinite(t[i]) and np.isfinite(z[i]):
            n += 1
            st += t[i]
            sz += z[i]
    if n < 3:
        return np.nan
    mt = st / n
    mz = sz / n
    sxx = 0.0
    sxz = 0.0
    szz = 0.0
    for i in range(t.shape[0]):
        if np.isfinite(t[i]) and np.isfinite(z[i]):
            a = t[i] - mt
            b = z[i] - mz
            sxx += a * a
            sxz += a * b
            szz += b * b
    slope = sxz / sxx if sxx > 0 else 0.0
    rss = 0.0
    for i in range(t.shape[0]):
        if np.isfinite(t[i]) and np.isfinite(z[i]):
            e = (z[i] - mz) - slope * (t[i] - mt)
            rss += e * e
    return rss / (n - 1)


@dataclass
class TrialResult:
    """Per-trial locomotion result: the per-frame table (KINEMATICS_COLUMNS), the
    per-trial row (TRIALS_COLUMNS) and claw state fractions (per claw)."""

    frames: pd.DataFrame
    row: dict
    claw_fractions: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)


def mask_unobserved(values: np.ndarray, observed: np.ndarray, max_gap_frames: int) -> np.ndarray:
    """``values`` with NaN where the smoother only extrapolated: before the first and after
    the last observed frame, and inside gaps longer than ``max_gap_frames`` frames.

    The Kalman/RTS smoother predicts through dropouts; across a short gap that is a fair
    interpolation, but beyond the tracked span (a robot leaving the view) or across a long
    gap the constant-acceleration prediction grows without bound and is not a measurement.
    """
    v = np.array(values, dtype=float, copy=True)
    obs = np.ascontiguousarray(observed, dtype=np.bool_)
    _mask_unobserved_kernel(v, obs, int(max_gap_frames))  # compiled, in place
    return v


@njit(cache=True)
def _mask_unobserved_kernel(v, obs, max_gap):  # pragma: no cover - compiled
    n = v.shape[0]
    last = -1  # last observed frame
    for i in range(n):
        if obs[i]:
            if last < 0:
                for k in range(i):
                    v[k] = np.nan
            elif i - last - 1 > max_gap:
                for k in range(last + 1, i):
                    v[k] = np.nan
            last = i
    if last < 0:
        for k in range(n):
            v[k] = np.nan
    else:
        for k in range(last + 1, n):
            v[k] = np.nan


def analyze_trial(
    trial: str,
    time_s: np.ndarray,
    body_xyz_mm: np.ndarray,
    frequency_hz: float,
    setup: str = "",
    amplitude: float = float("nan"),
    claw_front_xyz_mm: np.ndarray | None = None,
    claw_rear_xyz_mm: np.ndarray | None = None,
    threshold_mm_s: float = 35.0,
    min_cycles: float = 5.0,
    max_lost_frac: float = 0.5,
) -> TrialResult:
    """Kinematics of one locomotion trial.

    ``time_s`` (n,) frame times (uniform sampling assumed; dt = median step),
    ``body_xyz_mm`` (n, 3) with NaN where untracked; claws likewise (optional).
    Unusable trials (tracking lost in more than ``max_lost_frac`` of the frames between the
    first and the last tracked one, or fewer than ``min_cycles`` drive cycles tracked) get
    ``used = False`` and a reason. Untracked frames before the first and after the last
    tracked frame are not lost tracking: a DLTdv export has a row for every video frame,
    digitised or not. Their frames
    are still computed where possible. Body and claw velocities along the heading come from
    the Kalman/RTS smoother (noise estimated per series); claw states use
    ``threshold_mm_s`` (unknown where the velocity sd exceeds half the threshold).
    """
    t = np.asarray(time_s, dtype=float)
    body = np.asarray(body_xyz_mm, dtype=float)
    n = t.size
    dt = median_exact(np.diff(t)) if n > 1 else float("nan")
    valid, n_valid, first, last = _finite_rows(body[:, :2])  # compiled
    lost = 1.0 - n_valid / (last - first + 1) if n_valid else 1.0  # within the tracked span
    if n_valid:
        n_cycles = float((t[last] - t[first]) * frequency_hz)
    else:
        n_cycles = 0.0
    reasons = []
    if lost > max_lost_frac:
        reasons.append(f"tracking lost in {100 * lost:.0f}% of the frames between the first "
                       "and the last tracked one")
    if n_cycles < min_cycles:
        reasons.append(f"too few cycles tracked ({n_cycles:.1f} < {min_cycles:g})")
    frames: dict[str, object] = {
        "trial": _trial_column(trial, n),
        "frame": np.arange(n, dtype=np.int64),
        "time_s": t,
    }
    nan = np.full(n, np.nan)
    noise = {}
    span = (first, last + 1) if n_valid else None
    path = _path_on_span(body[:, :2], dt, frequency_hz, span) if n > 2 else None
    if path is not None and np.isfinite(path.length_mm):
        body_s = claw_along_path_mm(body[:, :2], path.path_xy_mm, path.heading_xy, path.path_s_mm)
        vraw = _gradient_uniform(body_s, dt)  # np.gradient(body_s, dt), compiled
        sm = smooth_ca(body_s, dt, compute_loglik=False, compute_sd=False)  # velocity only
        vkf = sm.velocity_mm_s
        noise["body_sd_mm"] = sm.measurement_sd_mm
        mean_speed, net_speed = path.mean_speed_mm_s, path.net_speed_mm_s
    else:
        body_s, vraw, vkf = nan, nan, nan
        mean_speed = net_speed = float("nan")
        if not reasons:
            reasons.append("path could not be computed")
    # a quarter drive cycle of missing frames is bridged; longer gaps and the untracked ends
    # are NaN (extrapolated smoother output is not a measurement)
    max_gap = max(2, int(round(0.25 / (frequency_hz * dt)))) if frequency_hz > 0 else 2
    body_obs = valid
    frames["body_s_mm"] = body_s
    frames["body_vel_raw_mm_s"] = vraw
    frames["body_vel_kf_mm_s"] = mask_unobserved(vkf, body_obs, max_gap)
    frames["body_z_mm"] = body[:, 2] if body.shape[1] > 2 else nan
    claw_fr = {}
    for name, claw in (("claw_front", claw_front_xyz_mm), ("claw_rear", claw_rear_xyz_mm)):
        if claw is None or path is None or not np.isfinite(path.length_mm):
            frames[f"{name}_vel_mm_s"] = nan
            frames[f"{name}_state"] = state_labels(np.full(n, UNKNOWN))
            continue
        cxy = np.asarray(claw, dtype=float)[:, :2]
        claw_obs, n_obs, c0, c1 = _finite_rows(cxy)  # compiled
        if (not n_obs or n_obs / (c1 - c0 + 1) < 1.0 - max_lost_frac  # within its span
                or (t[c1] - t[c0]) * frequency_hz < min_cycles):
            frames[f"{name}_vel_mm_s"] = nan
            frames[f"{name}_state"] = state_labels(np.full(n, UNKNOWN))
            claw_fr[name] = {"used": False, "reason": f"{name} tracking lost"}
            continue
        cs = claw_along_path_mm(cxy, path.path_xy_mm, path.heading_xy, path.path_s_mm)
        v, vsd = claw_velocity(cs, dt)
        v = mask_unobserved(v, claw_obs & body_obs, max_gap)
        codes = classify_states(v, threshold_mm_s, vsd)
        frames[f"{name}_vel_mm_s"] = v
        frames[f"{name}_state"] = state_labels(codes)
        claw_fr[name] = {**state_fractions(codes), "used": True, "reason": ""}
    vsd_mm = vertical_sd_mm(t, body[:, 2]) if body.shape[1] > 2 else float("nan")
    row = {
        "trial": trial,
        "setup": setup,
        "amplitude": amplitude,
        "frequency_hz": frequency_hz,
        "mean_speed_mm_s": mean_speed,
        "net_speed_mm_s": net_speed,
        "vertical_sd_mm": vsd_mm,
        "n_cycles": n_cycles,
        "used": not reasons,
        "reason": "; ".join(reasons),
    }
    table = _frame_table([frames[c] for c in KINEMATICS_COLUMNS], n)
    return TrialResult(frames=table, row=row, claw_fractions=claw_fr, noise=noise)


_KINEMATICS_INDEX = pd.Index(KINEMATICS_COLUMNS)


def _trial_column(trial: str, n: int) -> pd.Categorical:
    """``pd.Categorical.from_codes(zeros(n), categories=[trial])``: one category, so the
    categories need no uniqueness / NaN validation, which is most of the cost (about
    0.1 ms per trial); pandas' unvalidated dtype constructor is used when present (same
    result, tested), the public one otherwise."""
    codes = np.zeros(n, dtype=np.int8)
    try:
        dtype = pd.CategoricalDtype._from_fastpath(pd.Index([trial]), False)
    except (AttributeError, TypeError):  # pragma: no cover - other pandas
        return pd.Categorical.from_codes(codes, categories=[trial], validate=False)
    return pd.Categorical.from_codes(codes, dtype=dtype, validate=False)


def _frame_table(columns: list, n: int) -> pd.DataFrame:
    """The per-frame DataFrame (KINEMATICS_COLUMNS) from its column arrays (1-D numpy
    arrays or Categoricals of length ``n``). Uses pandas' internal array constructor,
    which skips the per-column checks of the dict constructor (a third of the cost of a
    4000-frame table); the result ``equals`` ``pd.DataFrame(dict)`` (tested), and the
    public constructor is used if the internal one is missing or refuses."""
    try:
        return pd.DataFrame._from_arrays(
            columns, columns=_KINEMATICS_INDEX, index=pd.RangeIndex(n), verify_integrity=False
        )
    except (AttributeError, TypeError, ValueError):  # pragma: no cover - other pandas
        return pd.DataFrame(dict(zip(KINEMATICS_COLUMNS, columns, strict=True)), copy=False)


def condition_table(trials: pd.DataFrame, value: str = "mean_speed_mm_s") -> pd.DataFrame:
    """Mean, sd (ddof=1) and n of ``value`` over used trials per (setup, amplitude,
    frequency_hz). Columns: setup, amplitude, frequency_hz, mean, sd, n."""
    used = trials[trials["used"].astype(bool) & np.isfinite(trials[value])]
    g = used.groupby(["setup", "amplitude", "frequency_hz"], sort=True)[value]
    out = g.agg(mean="mean", sd="std", n="count").reset_index()
    return out


MAX_SPEED_POOL_HALF_WIDTH = 2
"""Neighbouring frequencies on each side whose trials pool the within-condition spread."""


def _local_relative_se(groups: list, means: np.ndarray, half_width: int) -> tuple[np.ndarray, np.ndarray]:
    """Relative standard error of each condition mean and its degrees of freedom, from the
    trials' relative deviations pooled over the condition and its ``half_width``
    neighbouring frequencies of the same setup and amplitude (NaN where nothing pools)."""
    keys = [k for k, _ in groups]
    se = np.full(len(groups), np.nan)
    dof = np.zeros(len(groups))
    by_setup: dict = {}
    for j, (setup, _f) in enumerate(keys):
        by_setup.setdefault(setup, []).append(j)
    for idx in by_setup.values():
        idx = sorted(idx, key=lambda j: keys[j][1])
        ss = np.array([float(np.sum((g["mean_speed_mm_s"].to_numpy(float) / means[j] - 1.0) ** 2))
                       for j, (_, g) in ((j, groups[j]) for j in idx)])
        nn = np.array([len(groups[j][1]) for j in idx], dtype=float)
        for a, j in enumerate(idx):
            lo, hi = max(0, a - half_width), min(len(idx), a + half_width + 1)
            d = float(np.sum(nn[lo:hi] - 1.0))
            if d > 0:
                se[j] = np.sqrt(np.sum(ss[lo:hi]) / d / nn[a])
                dof[j] = d
    return se, dof


def max_condition_speed(
    trials: pd.DataFrame, amplitude: float = 1.0, n_boot: int = 2000, seed: int = 0
) -> dict:
    """Highest condition-mean speed over setups at ``amplitude`` (mm/s) with a CI.

    CI: parametric bootstrap of every condition mean, m_j (1 + se_j T), T ~ Student t,
    then the maximum over conditions in each replicate, so the selection of the fastest
    condition is part of the uncertainty. se_j is the relative standard error of the
    condition mean from the trials' relative spread pooled over the condition and its
    :data:`MAX_SPEED_POOL_HALF_WIDTH` neighbouring frequencies on each side (same setup),
    with the pooled degrees of freedom. With the 2-3 trials per condition of a locomotion
    experiment a bootstrap of the condition's own trials is far too narrow (with 2 trials
    it covers the true maximum in about 60 % of synthetic cases); the pooled t version
    keeps it near nominal, assuming the relative spread changes slowly with frequency.
    Returns dict(value, ci95, setup, frequency_hz, n_trials)."""
    used = trials[
        trials["used"].astype(bool)
        & np.isclose(trials["amplitude"].astype(float), amplitude)
        & np.isfinite(trials["mean_speed_mm_s"])
    ]
    if used.empty:
        raise ValueError(f"no used trials at amplitude {amplitude}")
    rng = np.random.default_rng(seed)
    groups = list(used.groupby(["setup", "frequency_hz"], sort=True))
    means = np.array([g["mean_speed_mm_s"].mean() for _, g in groups])
    se, dof = _local_relative_se(groups, means, MAX_SPEED_POOL_HALF_WIDTH)
    reps = np.empty((n_boot, len(groups)))
    for j in range(len(groups)):  # per condition (tens)
        if np.isfinite(se[j]):
            reps[:, j] = means[j] * (1.0 + se[j] * rng.standard_t(dof[j], n_boot))
        else:
            reps[:, j] = means[j]
    k = int(np.argmax(means))
    (setup, freq), gk = groups[k]
    return {
        "value": float(means[k]),
        "ci95": _percentile_ci(reps.max(axis=1), 0.95),
        "setup": setup,
        "frequency_hz": float(freq),
        "n_trials": int(len(gk)),
    }


def linear_slope_ci(x: np.ndarray, y: np.ndarray, n_boot: int = 2000, seed: int = 0) -> dict:
    """LS slope of y vs x (e.g. vertical sd vs frequency, mm/Hz) with a pairs-bootstrap
    percentile CI over the observations (trials). Returns dict(value, ci95, intercept, n)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 3 or np.unique(x).size < 2:
        raise ValueError("slope needs >= 3 observations at >= 2 distinct x")
    slope, icpt = np.polyfit(x, y, 1)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    xb, yb = x[idx], y[idx]
    xm = xb.mean(axis=1, keepdims=True)
    ym = yb.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        sb = np.sum((xb - xm) * (yb - ym), axis=1) / np.sum((xb - xm) ** 2, axis=1)
    return {
        "value": float(slope),
        "ci95": _percentile_ci(sb, 0.95),
        "intercept": float(icpt),
        "n": int(x.size),
    }
