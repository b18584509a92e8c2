"""Adapters from the pipeline's stage outputs to the figure input contracts.

The figure functions take tables with the columns documented in their modules; the
measure stages write slightly different tables (``measure/stages.py``). These helpers do
the small reshaping in one tested place so the Snakemake rules stay thin:

* :func:`bench_for_fig6` — ``transmission/bench.csv`` (``trial, time_s, input_mm,
  output_mm, fitted_mm``) plus the fitted ratio -> Fig. 6 bench table.
* :func:`amplitude_for_fig13` — ``transmission/sweep.csv`` (``trial, role, frequency_hz,
  amplitude, amplitude_mm, n_cycles``) -> Fig. 13 table (mean, sd over trials).
* :func:`conditions_for_fig8` — ``locomotion/conditions.csv`` (``speed_mean_mm_s,
  speed_sd_mm_s``) -> Fig. 8 condition table.
* :func:`example_trials` — pick the Fig. 7 example trials from ``locomotion/trials.csv``.
* :func:`fractions_for_fig9` — ``claws/fractions.csv`` (per trial) -> mean ± sd per
  frequency; :func:`claw_phase_table` — phase-folded claw velocity from the kinematics.
* :func:`cycle_peaks_for_figure` — per-cycle maxima of a self-pull trace at their times
  (``friction/peaks.csv`` has no time for self-pull peaks).
* :func:`stopping_for_friction` — a stopping trial and its constant-deceleration fit
  (any object with ``x_stop_mm, t_stop_s, decel_mm_s2, v0_mm_s``, e.g.
  ``measure.friction.StoppingResult``) -> the friction panel's stopping table.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from threep_analysis.figures._common import require_columns
from threep_analysis.figures.transmission import output_displacement_mm
from threep_analysis.io.errors import DataError


def bench_for_fig6(
    bench: pd.DataFrame,
    effective_length_ratio: float,
    length_mm: float = 5.0,
    alpha0_deg: float = 10.0,
    trial: str | None = None,
    max_time_s: float | None = None,
) -> pd.DataFrame:
    """Fig. 6 bench table from ``bench.csv`` of one trial (default: the first).

    ``output_fit_mm`` is the stage's ``fitted_mm`` (eq. 3 at L_eff plus the trial's
    offset); ``output_rigid_mm`` is eq. 3 at the design length with the same offset, i.e.
    ``fitted_mm - eq3(L_eff) + eq3(L)``. Times start at 0; ``max_time_s`` crops.
    """
    require_columns(bench, ["trial", "time_s", "input_mm", "output_mm", "fitted_mm"], "bench.csv")
    trials = sorted(bench["trial"].astype(str).unique())
    tr = trials[0] if trial is None else str(trial)
    if tr not in trials:
        raise DataError(f"bench.csv: column trial: trial {tr!r} not present")
    g = bench[bench["trial"].astype(str) == tr].sort_values("time_s")
    li = g["input_mm"].to_numpy(float)
    fit = g["fitted_mm"].to_numpy(float)
    offset = fit - output_displacement_mm(li, alpha0_deg, effective_length_ratio * length_mm)
    rigid = output_displacement_mm(li, alpha0_deg, length_mm) + offset
    t = g["time_s"].to_numpy(float)
    out = pd.DataFrame({"time_s": t - t[0], "input_mm": li, "output_mm": g["output_mm"].to_numpy(float),
                        "output_rigid_mm": rigid, "output_fit_mm": fit})
    return out if max_time_s is None else out[out["time_s"] <= max_time_s].reset_index(drop=True)


def amplitude_for_fig13(sweep: pd.DataFrame, amplitude: float = 1.0) -> pd.DataFrame:
    """Fig. 13 table: mean and sd (ddof=1, NaN for one trial) of ``amplitude_mm`` over the
    trials of each role (claw) and frequency, at drive ``amplitude`` (default full)."""
    require_columns(sweep, ["trial", "role", "frequency_hz", "amplitude", "amplitude_mm"], "sweep.csv")
    s = sweep[np.isclose(sweep["amplitude"].astype(float), amplitude)]
    if s.empty:
        raise DataError(f"sweep.csv: column amplitude: no rows at amplitude {amplitude:g}")
    g = s.groupby(["role", "frequency_hz"], sort=True)["amplitude_mm"]
    out = g.agg(amplitude_mm="mean", sd_mm="std", n="count").reset_index().rename(columns={"role": "claw"})
    return out[["frequency_hz", "claw", "amplitude_mm", "sd_mm", "n"]]


def conditions_for_fig8(conditions: pd.DataFrame) -> pd.DataFrame:
    """Fig. 8 condition table from ``conditions.csv`` (renames ``speed_mean_mm_s`` /
    ``speed_sd_mm_s`` or ``mean`` / ``sd`` to ``mean_speed_mm_s`` / ``sd_mm_s``)."""
    c = conditions.copy()
    for src, dst in (("speed_mean_mm_s", "mean_speed_mm_s"), ("mean", "mean_speed_mm_s"),
                     ("speed_sd_mm_s", "sd_mm_s"), ("sd", "sd_mm_s")):
        if src in c.columns and dst not in c.columns:
            c = c.rename(columns={src: dst})
    require_columns(c, ["setup", "amplitude", "frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n"], "conditions.csv")
    return c[np.isfinite(c["mean_speed_mm_s"].to_numpy(float))].reset_index(drop=True)


def example_trials(
    trials: pd.DataFrame, targets_hz: Sequence[float] = (30.0, 50.0, 110.0, 200.0), setup: str | None = "free",
    amplitude: float = 1.0,
) -> pd.DataFrame:
    """One used trial per target frequency (nearest frequency, then lowest trial id) of
    ``setup`` (None: any) at drive ``amplitude`` (the largest amplitude recorded when no
    used trial has it): columns ``trial, frequency_hz``."""
    require_columns(trials, ["trial", "setup", "amplitude", "frequency_hz", "used"], "trials.csv")
    used = trials[trials["used"].astype(bool)]
    amp = used["amplitude"].astype(float)
    if not np.isclose(amp, amplitude).any() and amp.notna().any():
        amplitude = float(amp.max())
    t = used[np.isclose(amp, amplitude)]
    if setup is not None and (t["setup"] == setup).any():
        t = t[t["setup"] == setup]
    if t.empty:
        raise DataError("trials.csv: no used trials for the Fig. 7 examples")
    rows, taken = [], set()
    for f in targets_hz:
        cand = t[~t["trial"].astype(str).isin(taken)].copy()
        if cand.empty:
            break
        cand["_d"] = np.abs(cand["frequency_hz"].astype(float) - f)
        best = cand.sort_values(["_d", "trial"]).iloc[0]
        taken.add(str(best["trial"]))
        rows.append({"trial": str(best["trial"]), "frequency_hz": float(best["frequency_hz"])})
    return pd.DataFrame(rows)


def fractions_for_fig9(fractions: pd.DataFrame, setup: str | None = "free") -> pd.DataFrame:
    """Mean and sd (ddof=1) over trials of the claw-state fractions per frequency, from
    the per-trial ``fractions.csv`` (free runs only when present, as the paper)."""
    require_columns(fractions, ["frequency_hz", "p_stick", "p_forward", "p_backward"], "fractions.csv")
    f = fractions
    if setup is not None and "setup" in f.columns and (f["setup"] == setup).any():
        f = f[f["setup"] == setup]
    g = f.groupby("frequency_hz", sort=True)
    out = g[["p_stick", "p_forward", "p_backward"]].mean()
    sd = g[["p_stick", "p_forward", "p_backward"]].std().add_suffix("_sd")
    return pd.concat([out, sd], axis=1).assign(n=g.size()).reset_index()


def claw_phase_table(
    kinematics: pd.DataFrame,
    trials: pd.DataFrame,
    targets_hz: Sequence[float] = (30.0, 130.0, 230.0),
    claw: str = "claw_front",
    setup: str | None = "free",
) -> pd.DataFrame:
    """Phase-folded claw velocity for Fig. 9(a): one trial per target frequency
    (:func:`example_trials`); ``phase = (time_s * frequency_hz) mod 1`` (time origin of
    the trial, the drive phase is not recorded). Columns ``trial, frequency_hz, phase,
    claw_vel_mm_s``."""
    col = f"{claw}_vel_mm_s"
    require_columns(kinematics, ["trial", "time_s", col], "kinematics.parquet")
    ex = example_trials(trials, targets_hz, setup)
    parts = []
    for tr, f in zip(ex["trial"], ex["frequency_hz"], strict=True):
        g = kinematics[kinematics["trial"].astype(str) == tr]
        v = g[col].to_numpy(float)
        ok = np.isfinite(v)
        parts.append(pd.DataFrame({"trial": tr, "frequency_hz": f,
                                   "phase": np.mod(g["time_s"].to_numpy(float)[ok] * f, 1.0), "claw_vel_mm_s": v[ok]}))
    return pd.concat(parts, ignore_index=True)


def cycle_peaks_for_figure(trace: pd.DataFrame, frequency_hz: float) -> pd.DataFrame:
    """Per drive cycle, the time and value of the trace maximum (``time_s, force_mN``).

    Cycles are ``floor((t - t0) f)`` as in ``measure.friction.cycle_peaks`` (which reports
    the cycle *start* time with the maximum force); the last cycle is dropped when it has
    fewer than 90 % of the median number of samples. Use this to mark self-pull peaks
    where they are on the trace.
    """
    require_columns(trace, ["time_s", "force_mN"], "force trace")
    t = trace["time_s"].to_numpy(float)
    y = trace["force_mN"].to_numpy(float)
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    if t.size < 2:
        return pd.DataFrame({"time_s": [], "force_mN": []})
    cyc = np.floor((t - t[0]) * float(frequency_hz) + 1e-9).astype(np.int64)
    # index of the maximum of each cycle: sort by (cycle, value) and take each group's last
    idx = np.lexsort((y, cyc))
    last = np.r_[np.diff(cyc[idx]) != 0, True]
    best = idx[last]
    counts = np.bincount(cyc - cyc[0])
    counts = counts[counts > 0]
    keep = np.ones(best.size, bool)
    if counts[-1] < 0.9 * np.median(counts):
        keep[-1] = False
    return pd.DataFrame({"time_s": t[best[keep]], "force_mN": y[best[keep]]})


def stopping_for_friction(time_s: np.ndarray, position_mm: np.ndarray, fit: Any) -> pd.DataFrame:
    """Stopping table ``time_s, position_mm, fit_mm`` for the friction panel.

    The fit is cruise at ``v0_mm_s`` until ``t_stop_s - v0/a``, constant deceleration
    ``a = decel_mm_s2`` to rest at ``x_stop_mm`` at ``t_stop_s``, then rest (the model of
    ``measure.friction.fit_stopping``)."""
    t = np.asarray(time_s, float)
    a, v0, ts, xs = float(fit.decel_mm_s2), float(fit.v0_mm_s), float(fit.t_stop_s), float(fit.x_stop_mm)
    t0 = ts - v0 / a
    tau = np.clip(ts - t, 0.0, None)
    x = np.where(t < t0, xs - 0.5 * v0**2 / a - v0 * (t0 - t), xs - 0.5 * a * tau**2)
    return pd.DataFrame({"time_s": t, "position_mm": np.asarray(position_mm, float), "fit_mm": x})
