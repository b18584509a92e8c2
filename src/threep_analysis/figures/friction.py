"""Friction panel: drag and self-pull force traces with detected peaks; stopping fit.

Input column contracts (units in names):

* ``drag``, ``self_pull``: force traces ``time_s, force_mN`` (one trial each).
* ``drag_peaks``, ``self_pull_peaks``: detected peaks ``time_s, force_mN``.
* ``stopping``: ``time_s, position_mm, fit_mm`` — measured position of a stopping trial
  and the constant-deceleration fit evaluated at the same times.
* Every peak must have a finite ``time_s`` and ``force_mN`` (DataError otherwise).

What a peak is (the estimators of :mod:`threep_analysis.measure.friction`, whose
``friction/peaks.csv`` rows are drawn unchanged): in (a) a stick-slip peak, a local
maximum of the drag trace with enough prominence (:func:`~threep_analysis.measure.friction.drag_peaks`);
in (b) the highest force within one drive period, the periods counted from the trace's
first sample (:func:`~threep_analysis.measure.friction.cycle_peak_set`, ``windows="drive"``).
A pull that straddles a period boundary sets the maximum of two periods: its spike top in
one, a point on its falling flank in the next. Panel (b) therefore shades alternate drive
periods and draws a peak filled when it is a local maximum of the trace (a spike top) and
open when it is its period's maximum on a flank.

CSV beside the figure: ``panel, series, time_s, force_mN, position_mm, n_peaks`` with
series ``trace``/``peak``/``mean_peak`` (panels a, b; the ``mean_peak`` row carries the
mean over all peaks, drawn dashed, and their number), ``window`` (panel b: start time of
each drive period shown, when ``self_pull_windows_s`` is given) and ``data``/``fit``
(panel c, position relative to the first fit value).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.figures._common import (
    DOUBLE_COLUMN_IN,
    OKABE_ITO,
    FigureResult,
    new_figure,
    panel_tag,
    require_columns,
    save_figure,
    style,
)
from threep_analysis.io.errors import DataError

SELF_PULL_PERIODS_SHOWN: int = 16
"""Drive periods of the self-pull trace drawn in (b) (enough to see spikes and flanks)."""


def _is_local_max(t: np.ndarray, y: np.ndarray, t_peaks: np.ndarray, window: int = 1) -> np.ndarray:
    """Whether each peak (at a sample time of the trace) is the maximum of the trace within
    ±``window`` samples, i.e. a spike top rather than a point on a flank."""
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    if t.size == 0:
        return np.zeros(len(t_peaks), bool)
    idx = np.clip(np.searchsorted(t, t_peaks), 0, t.size - 1)
    pad = np.pad(y, window, constant_values=-np.inf)
    nb = np.lib.stride_tricks.sliding_window_view(pad, 2 * window + 1)[idx]
    return nb.max(axis=1) <= y[idx] + 1e-9


def friction_figure(
    drag: pd.DataFrame,
    drag_peaks: pd.DataFrame,
    self_pull: pd.DataFrame,
    self_pull_peaks: pd.DataFrame,
    stopping: pd.DataFrame,
    out_stem: str | Path,
    mu_minus: float | None = None,
    self_pull_frequency_hz: float | None = None,
    max_peaks_shown: int | None = 30,
    mean_peaks_mN: dict[str, tuple[float, int]] | None = None,
    self_pull_windows_s: np.ndarray | None = None,
) -> FigureResult:
    """Friction panel: (a) drag force (mN) vs time (s) with peaks, (b) self-pull force
    with peaks, (c) stopping position (mm) vs time (s) with the constant-deceleration fit
    (``mu_minus`` shown in the legend and the self-pull drive frequency in the title when
    given). When a trace has more than ``max_peaks_shown`` peaks only the stretch holding
    the first ones is drawn (None: everything); the dashed mean is over all peaks. Times
    and the stopping position start at zero. ``mean_peaks_mN`` = {"a": (mean, n), "b": ...}
    draws the dashed mean from the pipeline's estimate over all trials (summary.json)
    instead of the shown trial's peaks. ``self_pull_windows_s``: start times (s) of the
    self-pull estimator's drive-period windows (shaded alternately in (b)); see the
    module docstring for what a peak is."""
    for name, df in (("drag", drag), ("drag_peaks", drag_peaks), ("self_pull", self_pull), ("self_pull_peaks", self_pull_peaks)):
        require_columns(df, ["time_s", "force_mN"], f"friction figure {name} table")
    require_columns(stopping, ["time_s", "position_mm", "fit_mm"], "friction figure stopping table")
    for name, df in (("drag_peaks", drag_peaks), ("self_pull_peaks", self_pull_peaks)):
        bad = ~(np.isfinite(df["time_s"].to_numpy(float)) & np.isfinite(df["force_mN"].to_numpy(float)))
        if bad.any():
            rows = np.flatnonzero(bad)
            raise DataError(
                f"friction figure {name} table: rows {rows[:5].tolist()}{'...' if rows.size > 5 else ''}: "
                f"{rows.size} peak(s) without a finite time_s/force_mN (a peak must be drawn where it is; "
                "see figures.adapters.cycle_peaks_for_figure)"
            )
    rows = []
    for panel, tr, pk in (("a", drag, drag_peaks), ("b", self_pull, self_pull_peaks)):
        tr = tr.sort_values("time_s")
        pk = pk.sort_values("time_s")
        mean_all = float(pk["force_mN"].mean())
        n_all = len(pk)
        if mean_peaks_mN and panel in mean_peaks_mN:
            mean_all, n_all = float(mean_peaks_mN[panel][0]), int(mean_peaks_mN[panel][1])
        limit = max_peaks_shown
        if panel == "b" and limit is not None:
            limit = min(limit, SELF_PULL_PERIODS_SHOWN)
        if limit is not None and len(pk) > limit:
            # show the stretch of trace holding the first `limit` peaks (legibility);
            # the mean line stays the mean over all peaks
            t_pk = pk["time_s"].to_numpy(float)
            t_end = 0.5 * (t_pk[limit - 1] + t_pk[limit])
            w = None if panel == "a" or self_pull_windows_s is None else np.sort(np.asarray(self_pull_windows_s, float))
            if w is not None and w.size > limit:
                t_end = float(w[limit])  # end of the last shown drive period
            pk = pk[pk["time_s"] < t_end]
            tr = tr[tr["time_s"] < t_end]
        rows.append(pd.DataFrame({"panel": panel, "series": "trace", "time_s": tr["time_s"].to_numpy(float),
                                  "force_mN": tr["force_mN"].to_numpy(float)}))
        rows.append(pd.DataFrame({"panel": panel, "series": "peak", "time_s": pk["time_s"].to_numpy(float),
                                  "force_mN": pk["force_mN"].to_numpy(float)}))
        rows.append(pd.DataFrame({"panel": panel, "series": "mean_peak", "time_s": [np.nan],
                                  "force_mN": [mean_all], "n_peaks": [n_all]}))
        if panel == "b" and self_pull_windows_s is not None:
            w = np.sort(np.asarray(self_pull_windows_s, float))
            t_hi = float(tr["time_s"].max()) if len(tr) else -np.inf
            rows.append(pd.DataFrame({"panel": panel, "series": "window", "time_s": w[w <= t_hi]}))  # starts shown
    st = stopping.sort_values("time_s")
    t0 = float(st["time_s"].iloc[0])
    x0 = float(st["fit_mm"].iloc[0])
    for series, col in (("data", "position_mm"), ("fit", "fit_mm")):
        rows.append(pd.DataFrame({"panel": "c", "series": series, "time_s": st["time_s"].to_numpy(float) - t0,
                                  "position_mm": st[col].to_numpy(float) - x0}))
    table = pd.concat(rows, ignore_index=True)[["panel", "series", "time_s", "force_mN", "position_mm", "n_peaks"]]
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 2.8)
        axes = fig.subplots(1, 3, width_ratios=[1.0, 1.2, 0.8])
        for ax, panel, title in ((axes[0], "a", "drag (passive)"), (axes[1], "b", "self-pull" if self_pull_frequency_hz is None else f"self-pull ({self_pull_frequency_hz:g} Hz)")):
            t = table[table["panel"] == panel]
            tr, pk = t[t["series"] == "trace"], t[t["series"] == "peak"]
            mean_pk = float(t.loc[t["series"] == "mean_peak", "force_mN"].iloc[0])
            ax.plot(tr["time_s"], tr["force_mN"], color=OKABE_ITO["black"], lw=0.6, label="Force")
            win = t.loc[t["series"] == "window", "time_s"].to_numpy(float)
            for k in range(0, win.size, 2):  # alternate drive periods shaded: each has one peak
                w_end = win[k + 1] if k + 1 < win.size else float(tr["time_s"].max())
                ax.axvspan(win[k], w_end, color=OKABE_ITO["grey"], alpha=0.18, lw=0, zorder=0,
                           label="Drive periods (alternate)" if k == 0 else None)
            at_top = _is_local_max(tr["time_s"].to_numpy(float), tr["force_mN"].to_numpy(float), pk["time_s"].to_numpy(float))
            if panel == "a" or at_top.all():
                ax.plot(pk["time_s"], pk["force_mN"], "v", color=OKABE_ITO["vermillion"], ms=3.5,
                        label="Detected peaks" if panel == "a" else "Detected peaks (period max.)")
            else:
                ax.plot(pk["time_s"][at_top], pk["force_mN"][at_top], "v", color=OKABE_ITO["vermillion"], ms=3.5,
                        label=f"Detected peaks: spike top ({int(at_top.sum())})")
                ax.plot(pk["time_s"][~at_top], pk["force_mN"][~at_top], "v", mfc="white", mec=OKABE_ITO["vermillion"],
                        mew=0.8, ms=3.5, label=f"Period max. on a flank ({int((~at_top).sum())})")
            n_pk = int(t.loc[t["series"] == "mean_peak", "n_peaks"].iloc[0])
            ax.axhline(mean_pk, color=OKABE_ITO["blue"], ls="--", lw=0.9, label=f"Mean peak, all trials\n{mean_pk:.1f} mN (n = {n_pk})")
            top = float(np.nanmax(tr["force_mN"]))
            bot = min(0.0, float(np.nanmin(tr["force_mN"])))
            ax.set_ylim(bot, bot + (1.45 if panel == "a" else 1.9) * (top - bot))
            ax.set_xlabel("Time (s)")
            ax.set_ylabel("Force (mN)")
            ax.legend(loc="upper left", fontsize=7, ncols=1)
            panel_tag(ax, panel, title)
        ax = axes[2]
        t = table[table["panel"] == "c"]
        d, f = t[t["series"] == "data"], t[t["series"] == "fit"]
        ms = 1000.0
        ax.plot(d["time_s"] * ms, d["position_mm"], "o", color=OKABE_ITO["black"], ms=2.0, mfc="none", mew=0.5, label="Measured")
        lab = "Constant-deceleration fit" if mu_minus is None else f"Fit, μ− = {mu_minus:.2f}"
        ax.plot(f["time_s"] * ms, f["position_mm"], color=OKABE_ITO["vermillion"], lw=1.1, label=lab)
        ax.set_xlabel("Time (ms)")
        ax.set_ylabel("Position (mm)")
        ax.legend(loc="lower right", fontsize=7)
        panel_tag(ax, "c", "stopping")
        return save_figure(fig, table, out_stem)
