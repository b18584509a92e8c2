"""Friction panel: drag and self-pull force traces with detected peaks; stopping fit.

Input column contracts (units in names):

* ``drag``, ``self_pull``: force traces ``time_s, force_mN`` (one trial each).
* ``drag_peaks``, ``self_pull_peaks``: detected peaks ``time_s, force_mN``.
* ``stopping``: ``time_s, position_mm, fit_mm`` — measured position of a stopping trial
  and the constant-deceleration fit evaluated at the same times.
* Every peak must have a finite ``time_s`` and ``force_mN`` (DataError otherwise).

CSV beside the figure: ``panel, series, time_s, force_mN, position_mm, n_peaks`` with
series ``trace``/``peak``/``mean_peak`` (panels a, b; the ``mean_peak`` row carries the
mean over all peaks, drawn dashed, and their number) and ``data``/``fit`` (panel c,
position relative to the first fit value).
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
) -> FigureResult:
    """Friction panel: (a) drag force (mN) vs time (s) with peaks, (b) self-pull force
    with peaks, (c) stopping position (mm) vs time (s) with the constant-deceleration fit
    (``mu_minus`` shown in the legend and the self-pull drive frequency in the title when
    given). When a trace has more than ``max_peaks_shown`` peaks only the stretch holding
    the first ones is drawn (None: everything); the dashed mean is over all peaks. Times
    and the stopping position start at zero. ``mean_peaks_mN`` = {"a": (mean, n), "b": ...}
    draws the dashed mean from the pipeline's estimate over all trials (summary.json)
    instead of the shown trial's peaks."""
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
        if max_peaks_shown is not None and len(pk) > max_peaks_shown:
            # show the stretch of trace holding the first max_peaks_shown peaks (legibility);
            # the mean line stays the mean over all peaks
            t_pk = pk["time_s"].to_numpy(float)
            t_end = 0.5 * (t_pk[max_peaks_shown - 1] + t_pk[max_peaks_shown])
            pk = pk[pk["time_s"] < t_end]
            tr = tr[tr["time_s"] <= t_end]
        rows.append(pd.DataFrame({"panel": panel, "series": "trace", "time_s": tr["time_s"].to_numpy(float),
                                  "force_mN": tr["force_mN"].to_numpy(float)}))
        rows.append(pd.DataFrame({"panel": panel, "series": "peak", "time_s": pk["time_s"].to_numpy(float),
                                  "force_mN": pk["force_mN"].to_numpy(float)}))
        rows.append(pd.DataFrame({"panel": panel, "series": "mean_peak", "time_s": [np.nan],
                                  "force_mN": [mean_all], "n_peaks": [n_all]}))
    st = stopping.sort_values("time_s")
    t0 = float(st["time_s"].iloc[0])
    x0 = float(st["fit_mm"].iloc[0])
    for series, col in (("data", "position_mm"), ("fit", "fit_mm")):
        rows.append(pd.DataFrame({"panel": "c", "series": series, "time_s": st["time_s"].to_numpy(float) - t0,
                                  "position_mm": st[col].to_numpy(float) - x0}))
    table = pd.concat(rows, ignore_index=True)[["panel", "series", "time_s", "force_mN", "position_mm", "n_peaks"]]
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 2.5)
        axes = fig.subplots(1, 3)
        for ax, panel, title in ((axes[0], "a", "drag (passive)"), (axes[1], "b", "self-pull" if self_pull_frequency_hz is None else f"self-pull ({self_pull_frequency_hz:g} Hz)")):
            t = table[table["panel"] == panel]
            tr, pk = t[t["series"] == "trace"], t[t["series"] == "peak"]
            mean_pk = float(t.loc[t["series"] == "mean_peak", "force_mN"].iloc[0])
            ax.plot(tr["time_s"], tr["force_mN"], color=OKABE_ITO["black"], lw=0.6, label="Force")
            ax.plot(pk["time_s"], pk["force_mN"], "v", color=OKABE_ITO["vermillion"], ms=3.5, label="Detected peaks")
            n_pk = int(t.loc[t["series"] == "mean_peak", "n_peaks"].iloc[0])
            ax.axhline(mean_pk, color=OKABE_ITO["blue"], ls="--", lw=0.9, label=f"Mean peak, all trials {mean_pk:.1f} mN (n = {n_pk})")
            top = float(np.nanmax(tr["force_mN"]))
            bot = min(0.0, float(np.nanmin(tr["force_mN"])))
            ax.set_ylim(bot, bot + 1.45 * (top - bot))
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
