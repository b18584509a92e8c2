"""Ideal (noise-free) values of the quantities the pipeline estimates, computed from the
virtual lab's true trajectories and forces with the paper's definitions.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from threep_analysis.units import G_MM_S2

CLAW_THRESHOLD_MM_S = 35.0


def claw_fractions(u_mm_s: np.ndarray) -> dict[str, float]:
    """Fractions of samples with claw ground velocity > +35 (forward), < -35 (backward)
    and in between (stick), pooled over the columns of ``u_mm_s``."""
    u = np.asarray(u_mm_s, dtype=float).ravel()
    fwd = float(np.mean(u > CLAW_THRESHOLD_MM_S))
    back = float(np.mean(u < -CLAW_THRESHOLD_MM_S))
    return {"forward": fwd, "stick": 1.0 - fwd - back, "backward": back}


def within_cycle(body_v_mm_s: np.ndarray, frequency_hz: float, frames_per_cycle: int = 20) -> dict[str, float]:
    """Within-cycle gait of the true body velocity (mm/s, along the path) sampled at
    ``frames_per_cycle`` frames per drive cycle: ``measure.gait.within_cycle_gait`` (stop
    fraction, drive-locked share, cycle-to-cycle modulation), the same definition the
    pipeline applies to its Kalman velocity."""
    from threep_analysis.measure.gait import within_cycle_gait

    v = np.asarray(body_v_mm_s, dtype=float)
    return within_cycle_gait(np.arange(v.size) / (frames_per_cycle * frequency_hz), v, frequency_hz)


def drag_peaks(force_mN: np.ndarray) -> np.ndarray:
    """Peaks of a stick-slip sawtooth: maxima with prominence >= 30 % of the 95th pct."""
    f = np.asarray(force_mN, dtype=float)
    idx, _ = find_peaks(f, prominence=0.3 * max(np.percentile(f, 95), 1e-9))
    if idx.size == 0 and f.size:
        # no stick-slip (claw_slip off: kinetic = static Coulomb bound): the plateau
        return f[-1:]
    return f[idx]


def cycle_peaks(force_mN: np.ndarray, samples_per_cycle: int, skip_cycles: int) -> np.ndarray:
    """Per-drive-cycle maxima of a force trace, skipping the first ``skip_cycles`` cycles
    (at most half of them, so a short trace still has peaks)."""
    f = np.asarray(force_mN, dtype=float)
    n = (len(f) // samples_per_cycle) * samples_per_cycle
    peaks = f[:n].reshape(-1, samples_per_cycle).max(axis=1)
    return peaks[min(int(skip_cycles), peaks.size // 2):]


def stopping_deceleration(t_s: np.ndarray, x_mm: np.ndarray, v_mm_s: np.ndarray) -> float:
    """Constant deceleration (mm/s^2) fitted to x(t) = x0 + v0 t - a t^2 / 2 while moving."""
    m = v_mm_s > 1.0
    if m.sum() < 3:
        return float("nan")
    coef = np.polyfit(t_s[m], x_mm[m], 2)
    return float(-2.0 * coef[0])


def fit_claw_curves(freq_hz: np.ndarray, stick: np.ndarray, back: np.ndarray,
                    p_forward: float) -> dict:
    """Paper's constrained fit: P_stick = a e^(-b f) + c_s, P_backward = -a e^(-b f) + c_b
    with shared ``a, b`` and ``c_s + c_b = 1 - p_forward`` (the three fractions sum to 1).
    Least squares over both curves jointly."""
    from scipy.optimize import least_squares

    f = np.asarray(freq_hz, dtype=float)
    ys = np.asarray(stick, dtype=float)
    yb = np.asarray(back, dtype=float)
    rest = 1.0 - p_forward

    def resid(th):
        a, b, cs = th
        e = a * np.exp(-b * f)
        return np.concatenate([e + cs - ys, (rest - cs) - e - yb])

    r = least_squares(resid, x0=(0.4, 0.015, 0.05), bounds=([-2, 0.0, -1], [2, 0.5, 2]))
    a, b, cs = (float(v) for v in r.x)
    return {"p_stick": {"a": a, "b_per_hz": b, "c": cs},
            "p_backward": {"a": a, "b_per_hz": b, "c": rest - cs}}


def two_breakpoints(freq_hz: np.ndarray, speed: np.ndarray, step_hz: float = 2.0) -> list:
    """[f1, f2] of the continuous three-segment piecewise-linear least-squares fit
    (grid search over breakpoints, at least 20 Hz apart)."""
    f = np.asarray(freq_hz, dtype=float)
    y = np.asarray(speed, dtype=float)
    grid = np.arange(f.min() + 10, f.max() - 10 + 1e-9, step_hz)
    best = (np.inf, float("nan"), float("nan"))
    for i, b1 in enumerate(grid):  # per breakpoint pair; small grid
        for b2 in grid[i:]:
            if b2 - b1 < 20:
                continue
            a = np.column_stack([np.ones_like(f), f, np.maximum(f - b1, 0), np.maximum(f - b2, 0)])
            coef, *_ = np.linalg.lstsq(a, y, rcond=None)
            r = float(np.sum((a @ coef - y) ** 2))
            if r < best[0]:
                best = (r, float(b1), float(b2))
    return [best[1], best[2]]


DIP_MIN_REL_DEPTH = 0.08
"""A truth dip: pooled ensemble relative depth at least this (``pooled_dips``)."""


def rel_depths(freq_hz: np.ndarray, speed: np.ndarray) -> dict[float, float]:
    """Relative depth of every interior frequency: (line through both neighbours - value)
    / line, where the line interpolates linearly in frequency (positive = below)."""
    f = np.asarray(freq_hz, dtype=float)
    y = np.asarray(speed, dtype=float)
    out = {}
    for i in range(1, len(f) - 1):
        w = (f[i] - f[i - 1]) / (f[i + 1] - f[i - 1])
        nb = (1 - w) * y[i - 1] + w * y[i + 1]
        out[float(f[i])] = float((nb - y[i]) / nb)
    return out


def pooled_dips(curves: dict[str, tuple[np.ndarray, np.ndarray]],
                depth: float = DIP_MIN_REL_DEPTH) -> tuple[list[float], dict[float, float]]:
    """Dips of the robot: relative depths of the expected speed (``rel_depths``) averaged
    over the setups in ``curves`` (setup -> (frequency_hz, expected speed mm/s)) at each
    interior frequency they share; a dip when the pooled depth is >= ``depth``.
    Returns (sorted dip frequencies, {frequency: pooled depth})."""
    per = [rel_depths(f, y) for f, y in curves.values()]
    common = sorted(set.intersection(*(set(d) for d in per))) if per else []
    pooled = {f: float(np.mean([d[f] for d in per])) for f in common}
    return [f for f in common if pooled[f] >= depth], pooled


def dips(freq_hz: np.ndarray, speed: np.ndarray, depth: float = 0.12) -> list[float]:
    """Frequencies whose speed is more than ``depth`` below the linear interpolation
    between both neighbouring frequencies (one curve)."""
    return [f for f, r in rel_depths(freq_hz, speed).items() if r > depth]


def linear_slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y on x."""
    return float(np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)[0])


def mu_from_decel(a_mm_s2: float) -> float:
    """Deceleration (mm/s^2) as a friction coefficient a / g."""
    return a_mm_s2 / G_MM_S2
