"""Locomotion figures: Fig. 7 (example trials) and Fig. 8 (mean speed vs frequency).

Input column contracts (units in names):

* :func:`fig7` ``kinematics`` (``results/<ds>/locomotion/kinematics.parquet``): ``trial,
  frame, time_s, body_s_mm, body_vel_raw_mm_s, body_vel_kf_mm_s`` (other columns are
  ignored); ``trials``: the example trials, a table with ``trial, frequency_hz`` (e.g. rows
  of ``locomotion/trials.csv``) or a mapping ``{trial: frequency_hz}``. Up to four trials,
  plotted in order of frequency.
* :func:`fig8` ``conditions``: ``setup, amplitude, frequency_hz, mean_speed_mm_s, sd_mm_s,
  n`` (one row per condition: mean and sd over the condition's trials, ``amplitude`` the
  drive fraction, 1 = full, ``setup`` ``tunnel`` or ``free``); ``model`` (optional, may be
  None/empty): ``setup, amplitude, frequency_hz, model_speed_mm_s``; ``breakpoints``:
  ``{setup: [f1_hz, f2_hz]}`` or a plain ``[f1_hz, f2_hz]`` (= tunnel, full amplitude, the
  summary key ``locomotion.breakpoints_hz``).

CSV beside each figure:

* fig7: ``panel, trial, frequency_hz, time_s, position_mm, vel_raw_mm_s, vel_kf_mm_s``
  (time and position relative to the start of the plotted window).
* fig8: ``panel, setup, amplitude, series, frequency_hz, speed_mm_s, sd_mm_s, n`` with
  series ``data``, ``model`` or ``breakpoint`` (breakpoint rows carry only the frequency).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.figures._common import (
    DOUBLE_COLUMN_IN,
    OKABE_ITO,
    FigureResult,
    amplitude_label,
    legend_data_first,
    new_figure,
    panel_tag,
    require_columns,
    save_figure,
    style,
)

KIN_COLUMNS = ["trial", "time_s", "body_s_mm", "body_vel_raw_mm_s", "body_vel_kf_mm_s"]


def _trial_freqs(trials: pd.DataFrame | Mapping[str, float]) -> list[tuple[str, float]]:
    if isinstance(trials, pd.DataFrame):
        require_columns(trials, ["trial", "frequency_hz"], "fig7 trials table")
        pairs = [(str(t), float(f)) for t, f in zip(trials["trial"], trials["frequency_hz"], strict=True)]
    else:
        pairs = [(str(t), float(f)) for t, f in trials.items()]
    return sorted(pairs, key=lambda p: (p[1], p[0]))


def fig7(
    kinematics: pd.DataFrame,
    trials: pd.DataFrame | Mapping[str, float],
    out_stem: str | Path,
    window_periods: float | None = 8.0,
) -> FigureResult:
    """Fig. 7(b): body position (mm) and velocity (mm/s) vs time (s) of example trials.

    One column per trial (ordered by drive frequency, at most four). The velocity panel
    shows the raw finite-difference velocity (grey) and the Kalman/RTS estimate. Only the
    first ``window_periods`` drive periods with a finite position are shown (None: the
    whole trial); time and position start at zero in the window.
    """
    from threep_analysis.io.errors import DataError

    require_columns(kinematics, KIN_COLUMNS, "fig7 kinematics table")
    pairs = _trial_freqs(trials)[:4]
    if not pairs:
        raise DataError("fig7: no example trials given")
    kin_trials = set(kinematics["trial"].astype(str))
    missing = [t for t, _ in pairs if t not in kin_trials]
    if missing:
        raise DataError(f"fig7 kinematics table: column trial: example trial(s) {', '.join(missing)} not present")
    parts = []
    for i, (trial, f) in enumerate(pairs):
        g = kinematics[kinematics["trial"].astype(str) == trial].sort_values("time_s")
        g = g[np.isfinite(g["body_s_mm"].to_numpy(float))]
        t = g["time_s"].to_numpy(float)
        if t.size == 0:
            raise DataError(f"fig7 kinematics table: trial {trial}: no finite body_s_mm")
        keep = np.ones(t.size, bool) if window_periods is None else (t - t[0]) <= window_periods / f + 1e-12
        g = g[keep]
        parts.append(
            pd.DataFrame(
                {
                    "panel": f"b{i + 1}",
                    "trial": trial,
                    "frequency_hz": f,
                    "time_s": g["time_s"].to_numpy(float) - t[0],
                    "position_mm": g["body_s_mm"].to_numpy(float) - float(g["body_s_mm"].iloc[0]),
                    "vel_raw_mm_s": g["body_vel_raw_mm_s"].to_numpy(float),
                    "vel_kf_mm_s": g["body_vel_kf_mm_s"].to_numpy(float),
                }
            )
        )
    table = pd.concat(parts, ignore_index=True)
    n = len(pairs)
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 3.6)
        axes = np.asarray(fig.subplots(2, n, sharex="col", squeeze=False))
        for j, (trial, f) in enumerate(pairs):
            g = table[table["trial"] == trial]
            ms = 1000.0
            axp, axv = axes[0, j], axes[1, j]
            axp.plot(g["time_s"] * ms, g["position_mm"], color=OKABE_ITO["black"], label="Position")
            axv.plot(g["time_s"] * ms, g["vel_raw_mm_s"], color=OKABE_ITO["grey"], lw=0.6, label="Raw derivative")
            axv.plot(g["time_s"] * ms, g["vel_kf_mm_s"], color=OKABE_ITO["blue"], lw=1.1, label="Kalman estimate")
            axv.axhline(0.0, color=OKABE_ITO["black"], lw=0.4)
            panel_tag(axp, f"b{j + 1}", f"{f:g} Hz")
            axv.set_label(f"b{j + 1}-velocity")
            axv.set_xlabel("Time (ms)")
            if j == 0:
                axp.set_ylabel("Position (mm)")
                axv.set_ylabel("Velocity (mm/s)")
        axes[1, 0].legend(loc="upper left", fontsize=7)
        lo, hi = axes[1, 0].get_ylim()
        axes[1, 0].set_ylim(lo, hi + 0.45 * (hi - lo))
        return save_figure(fig, table, out_stem)


def _breakpoints(breakpoints: Mapping[str, Sequence[float]] | Sequence[float] | None) -> dict[str, list[float]]:
    if breakpoints is None:
        return {}
    if isinstance(breakpoints, Mapping):
        return {str(k): [float(v) for v in vs] for k, vs in breakpoints.items() if vs is not None}
    return {"tunnel": [float(v) for v in breakpoints]}


SERIES_STYLE = {
    ("tunnel", "full amplitude"): (OKABE_ITO["purple"], "o"),
    ("tunnel", "half amplitude"): (OKABE_ITO["blue"], "D"),
    ("free", "full amplitude"): (OKABE_ITO["vermillion"], "o"),
    ("free", "half amplitude"): (OKABE_ITO["orange"], "D"),
}


def fig8(
    conditions: pd.DataFrame,
    model: pd.DataFrame | None,
    breakpoints: Mapping[str, Sequence[float]] | Sequence[float] | None,
    out_stem: str | Path,
    fit_condition: Mapping[str, object] | None = None,
) -> FigureResult:
    """Fig. 8: condition-mean speed (mm/s) vs drive frequency (Hz).

    Panel (a) tunnel (every amplitude), panel (b) free runs; error bars are the sd over
    trials; model speeds are dashed lines in the colour of the matching data series;
    regime breakpoints are dotted vertical lines that stop below the legend.
    ``fit_condition`` (``{"setup", "amplitude"}``, the overlay's ``params.json``
    ``fit_condition``) names the runs the model was fitted to: that curve is labelled
    "fit", every other one "predicted from the <setup> <amplitude> fit"; without it the
    curves are labelled plainly "Model".
    """
    require_columns(conditions, ["setup", "amplitude", "frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n"], "fig8 condition table")
    if model is not None and len(model):
        require_columns(model, ["setup", "amplitude", "frequency_hz", "model_speed_mm_s"], "fig8 model table")
    bps = _breakpoints(breakpoints)
    setups = [s for s in ("tunnel", "free") if s in set(conditions["setup"].astype(str))]
    setups += sorted(set(conditions["setup"].astype(str)) - set(setups))
    rows = []
    for k, setup in enumerate(setups):
        panel = chr(ord("a") + k)
        c = conditions[conditions["setup"].astype(str) == setup]
        for amp, g in c.groupby("amplitude", sort=True):
            g = g.sort_values("frequency_hz")
            rows.append(pd.DataFrame({"panel": panel, "setup": setup, "amplitude": float(amp), "series": "data",
                                      "frequency_hz": g["frequency_hz"].to_numpy(float),
                                      "speed_mm_s": g["mean_speed_mm_s"].to_numpy(float),
                                      "sd_mm_s": g["sd_mm_s"].to_numpy(float), "n": g["n"].to_numpy(float)}))
            if model is not None and len(model):
                m = model[(model["setup"].astype(str) == setup) & np.isclose(model["amplitude"].astype(float), float(amp))]
                m = m.sort_values("frequency_hz")
                if len(m):
                    rows.append(pd.DataFrame({"panel": panel, "setup": setup, "amplitude": float(amp), "series": "model",
                                              "frequency_hz": m["frequency_hz"].to_numpy(float),
                                              "speed_mm_s": m["model_speed_mm_s"].to_numpy(float),
                                              "sd_mm_s": np.nan, "n": np.nan}))
        if setup in bps:
            rows.append(pd.DataFrame({"panel": panel, "setup": setup, "amplitude": np.nan, "series": "breakpoint",
                                      "frequency_hz": bps[setup], "speed_mm_s": np.nan, "sd_mm_s": np.nan, "n": np.nan}))
    table = pd.concat(rows, ignore_index=True)
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 2.8)
        axes = np.atleast_1d(fig.subplots(1, len(setups), sharey=True))
        top = float(np.nanmax(table["speed_mm_s"] + table["sd_mm_s"].fillna(0)))
        for k, (ax, setup) in enumerate(zip(axes, setups, strict=True)):
            t = table[table["setup"] == setup]
            data_rows = t[t["series"] == "data"]
            for amp in sorted(data_rows["amplitude"].astype(float).unique(), reverse=True):  # full first
                g = data_rows[np.isclose(data_rows["amplitude"].astype(float), amp)]
                lab = amplitude_label(amp)
                color, marker = SERIES_STYLE.get((setup, lab), (OKABE_ITO["black"], "s"))
                ax.errorbar(g["frequency_hz"], g["speed_mm_s"], yerr=g["sd_mm_s"], fmt=marker, color=color, ms=3.2,
                            elinewidth=0.6, label=f"{lab.capitalize()} (mean ± sd)")
                m = t[(t["series"] == "model") & np.isclose(t["amplitude"].astype(float), float(amp))]
                if len(m):
                    ax.plot(m["frequency_hz"], m["speed_mm_s"], ls="--", color=color, lw=1.0,
                            label=model_label(setup, amp, fit_condition))
            b = t[t["series"] == "breakpoint"]["frequency_hz"].to_numpy(float)
            if b.size:  # legend proxy; the lines are drawn below the legend once it is placed
                ax.plot([], [], color=OKABE_ITO["grey"], ls=":", lw=1.0,
                        label="Breakpoints " + ", ".join(f"{v:.0f}" for v in b) + " Hz")
            ax.set_xlabel("Drive frequency (Hz)")
            ax.set_ylim(0, 1.45 * top)
            ax.set_xlim(left=0)
            legend_data_first(ax, loc="upper left", fontsize=7)
            panel_tag(ax, chr(ord("a") + k), {"tunnel": "tunnel runs", "free": "free runs"}.get(setup, setup))
        axes[0].set_ylabel("Mean speed (mm/s)")
        fig.canvas.draw()  # place the legends, then stop the breakpoint lines below them
        for ax, setup in zip(axes, setups, strict=True):
            t = table[(table["setup"] == setup) & (table["series"] == "breakpoint")]
            if len(t) == 0:
                continue
            leg = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
            ymax = float(ax.transAxes.inverted().transform((0.0, leg.y0))[1]) - BREAKPOINT_GAP_AXES
            for f in t["frequency_hz"].to_numpy(float):
                ax.axvline(f, ymin=0.0, ymax=ymax, color=OKABE_ITO["grey"], ls=":", lw=1.0)
        return save_figure(fig, table, out_stem)


BREAKPOINT_GAP_AXES: float = 0.03
"""Gap (fraction of the axes height) between a breakpoint line's top and the legend."""


def model_label(setup: str, amplitude: float, fit_condition: Mapping[str, object] | None) -> str:
    """Legend label of a model curve: which runs it was fitted to, or that it is predicted
    from the fit to other runs (``fit_condition``: ``{"setup", "amplitude"}``)."""
    lab = amplitude_label(amplitude)
    if not fit_condition:
        return f"Model, {lab}"
    fs, fa = str(fit_condition.get("setup")), float(fit_condition.get("amplitude", 1.0))  # type: ignore[arg-type]
    if fs == setup and np.isclose(fa, float(amplitude)):
        return f"Model fitted to these runs ({lab})"
    return f"Model predicted from the\n{fs} {amplitude_label(fa).replace(' ', '-')} fit (not refitted)"
