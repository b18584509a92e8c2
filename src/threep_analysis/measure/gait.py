"""Within-cycle gait of a locomotion trial: how the body speed moves inside each drive cycle.

The paper (section 3.2, Fig. 7) describes three regimes of the body velocity: at 30 Hz
large fluctuations at the drive frequency, the body accelerated from rest and coming
(nearly, not in every cycle) to rest at the end of a half-cycle ("stop-start"); at 50 Hz
fluctuations at the drive frequency with the body not always coming to rest; above
~110 Hz a smooth, always-positive velocity (gliding). Three numbers per trial express
them, from any velocity series sampled uniformly in time (the pipeline's Kalman velocity
in ``locomotion/kinematics.parquet`` or a simulation's true body velocity):

* ``stop_fraction`` - fraction of complete drive cycles whose minimum speed falls below
  ``stop_fraction_of_mean`` (20 %) of the trial's mean speed;
* ``drive_locked_share`` - share of the velocity variance carried by the phase-averaged
  cycle waveform (the drive frequency and its harmonics); 1 = every cycle identical,
  0 = no fluctuation locked to the drive;
* ``cycle_modulation`` - cycle-to-cycle modulation: sd of the differences of successive
  per-cycle mean speeds / sqrt(2) / mean speed (a slow drift of the speed, e.g. a run not
  yet at its steady speed, does not count; random cycle-to-cycle changes do).

Cycles are counted from the first sample (phase origin arbitrary): ``k = floor((t - t0) f)``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

STOP_FRACTION_OF_MEAN = 0.2
"""A drive cycle "reaches near-zero speed" when its minimum speed is below this fraction
of the trial's mean speed."""

GAIT_KEYS = ("n_cycles", "mean_speed_mm_s", "stop_fraction", "drive_locked_share",
             "cycle_modulation")


def within_cycle_gait(time_s: np.ndarray, velocity_mm_s: np.ndarray, frequency_hz: float,
                      stop_fraction_of_mean: float = STOP_FRACTION_OF_MEAN,
                      min_cycle_coverage: float = 0.8) -> dict[str, float]:
    """Within-cycle gait numbers (see the module docstring) of one velocity series.

    ``time_s`` and ``velocity_mm_s`` (n,) with NaN where unmeasured; uniform sampling is
    assumed (samples per cycle = round(1 / (f * median dt))). A cycle counts when at least
    ``min_cycle_coverage`` of its samples are finite. Returns NaN values (``n_cycles`` 0)
    when fewer than two cycles count.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(velocity_mm_s, dtype=float)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError(f"time_s {t.shape} and velocity_mm_s {v.shape} must be 1-D of one length")
    nan = {k: float("nan") for k in GAIT_KEYS} | {"n_cycles": 0.0}
    if t.size < 4 or not frequency_hz > 0:
        return nan
    dt = float(np.median(np.diff(t)))
    spc = int(round(1.0 / (frequency_hz * dt))) if dt > 0 else 0
    if spc < 4:
        return nan
    k = np.floor((t - t[0]) * frequency_hz + 1e-9).astype(np.int64)
    n_cyc = int(k[-1]) + 1
    ok = np.isfinite(v)
    count = np.bincount(k[ok], minlength=n_cyc)
    good = count >= min_cycle_coverage * spc
    # the last cycle is complete only if the series reaches its end (its last sample is
    # one step before the next cycle)
    if (t[-1] - t[0] + dt) * frequency_hz + 1e-6 < n_cyc:
        good[-1] = False
    use = ok & good[k]
    if good.sum() < 2:
        return nan
    vu, ku = v[use], k[use]
    mean = float(vu.mean())
    vmin = np.full(n_cyc, np.inf)
    np.minimum.at(vmin, ku, vu)
    csum = np.bincount(ku, weights=vu, minlength=n_cyc)
    cmean = csum[good] / count[good]
    phase = np.clip(np.floor(((t[use] - t[0]) * frequency_hz - ku) * spc + 1e-6), 0, spc - 1).astype(np.int64)
    pn = np.bincount(phase, minlength=spc)
    wave = np.bincount(phase, weights=vu, minlength=spc) / np.maximum(pn, 1)
    total = float(np.var(vu))
    locked = float(np.sum(pn * (wave - mean) ** 2) / pn.sum())
    return {
        "n_cycles": float(good.sum()),
        "mean_speed_mm_s": mean,
        "stop_fraction": float(np.mean(vmin[good] < stop_fraction_of_mean * mean)),
        "drive_locked_share": locked / total if total > 0 else float("nan"),
        "cycle_modulation": (float(np.std(np.diff(cmean)) / np.sqrt(2.0) / mean)
                             if mean != 0 and cmean.size > 2 else float("nan")),
    }


def gait_table(kinematics: pd.DataFrame, trials: pd.DataFrame,
               velocity_column: str = "body_vel_kf_mm_s") -> pd.DataFrame:
    """:func:`within_cycle_gait` of every trial in ``trials`` (columns ``trial,
    frequency_hz`` and, if present, ``setup, amplitude``) from the per-frame
    ``kinematics`` table (columns ``trial, time_s`` and ``velocity_column``)."""
    for name, df, cols in (("kinematics", kinematics, ["trial", "time_s", velocity_column]),
                           ("trials", trials, ["trial", "frequency_hz"])):
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise ValueError(f"{name} table: missing column(s) {', '.join(missing)}")
    groups = {str(tr): g for tr, g in kinematics.groupby(kinematics["trial"].astype(str), observed=True)}
    rows = []
    for _, r in trials.iterrows():
        g = groups.get(str(r["trial"]))
        if g is None:
            continue
        g = g.sort_values("time_s")
        m = within_cycle_gait(g["time_s"].to_numpy(float), g[velocity_column].to_numpy(float),
                              float(r["frequency_hz"]))
        rows.append({"trial": str(r["trial"]),
                     **{c: r[c] for c in ("setup", "amplitude", "frequency_hz") if c in trials.columns},
                     **m})
    return pd.DataFrame(rows)
