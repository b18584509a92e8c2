"""Claw stroke amplitude measured from locomotion tracks.

The amplitude A of the claw motion relative to the body (the paper's l_i = ±A cos ωt) is
what the two-anchor model needs. It is measured here from the tracked claw and body
markers, not derived from the transmission bench, because the claws sit on folded feet
whose geometry the bench test does not see.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

ROLES = ("claw_front", "claw_rear")


def stroke_amplitude_mm(time_s: np.ndarray, dist_mm: np.ndarray, frequency_hz: float,
                        n_harmonics: int = 3) -> float:
    """Half peak-to-peak (mm) of the periodic part of a claw–body distance.

    Least-squares fit of a constant, a linear drift and ``n_harmonics`` harmonics of the
    drive frequency (NaN samples ignored), evaluated over one period. NaN when fewer than
    3 periods are tracked.
    """
    t = np.asarray(time_s, float)
    d = np.asarray(dist_mm, float)
    ok = np.isfinite(t) & np.isfinite(d)
    if ok.sum() < 10 or (t[ok].max() - t[ok].min()) * frequency_hz < 3:
        return float("nan")
    t, d = t[ok], d[ok]
    w = 2 * np.pi * frequency_hz
    k = np.arange(1, n_harmonics + 1)
    X = np.column_stack([np.ones_like(t), t - t.mean(), np.cos(np.outer(t, k) * w),
                         np.sin(np.outer(t, k) * w)])
    coef, *_ = np.linalg.lstsq(X, d, rcond=None)
    tt = np.linspace(0, 1 / frequency_hz, 200, endpoint=False)
    per = (np.cos(np.outer(tt, k) * w) @ coef[2:2 + n_harmonics]
           + np.sin(np.outer(tt, k) * w) @ coef[2 + n_harmonics:])
    return float(0.5 * np.ptp(per))


def claw_amplitudes(tracks: pd.DataFrame, frequency_hz: dict[str, float]) -> pd.Series:
    """Claw amplitude (mm) per trial: mean over both claws of the stroke amplitude of the
    horizontal claw–body distance. ``tracks`` has the tidy locomotion columns; trials
    without claw tracks or frequency get NaN."""
    out: dict[str, float] = {}
    have = all(f"{r}_{x}_mm" in tracks.columns for r in (*ROLES, "body") for x in "xy")
    for tid, g in tracks.groupby("trial", sort=True):  # per trial; vectorized inside
        f = frequency_hz.get(str(tid))
        if not have or f is None or not np.isfinite(f):
            out[str(tid)] = float("nan")
            continue
        t = g["time_s"].to_numpy(float)
        bx, by = g["body_x_mm"].to_numpy(float), g["body_y_mm"].to_numpy(float)
        a = [stroke_amplitude_mm(t, np.hypot(g[f"{r}_x_mm"].to_numpy(float) - bx,
                                             g[f"{r}_y_mm"].to_numpy(float) - by), float(f))
             for r in ROLES]
        out[str(tid)] = float(np.nanmean(a)) if np.isfinite(a).any() else float("nan")
    return pd.Series(out, name="claw_amplitude_mm", dtype=float)
