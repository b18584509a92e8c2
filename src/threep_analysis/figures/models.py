"""Model figure: Fig. 10 (b)-(d), the two-anchor push-pull model panels.

Input column contracts (nondimensional where the paper is):

* ``timeseries``: ``time_over_period, vel_over_aw, ref_over_aw, model, frequency_hz`` —
  body velocity and no-slip reference velocity, both divided by A*omega, vs time in
  periods; ``model`` is ``deterministic`` or ``stochastic``; optional ``panel`` (its
  first letter ``b`` or ``c`` tags the axes; default ``b`` for deterministic and ``c`` for
  stochastic) and ``gamma``. One axes per (panel, model, frequency_hz), at most eight.
  The columns of ``model.two_anchor.velocity_trace`` (``cycle_phase, speed_norm,
  ref_speed_norm``) are accepted as aliases, so ``model.fig10.fig10b_traces`` and
  ``fig10c_traces`` (concatenated) can be passed directly.
* ``sweeps``: ``model, gamma, beta, frequency_hz, mean_speed_mm_s`` — mean speed vs
  drive frequency. Panel (d1): deterministic, one line per gamma; (d2): stochastic at
  the main beta (``main_beta``, default 0.3 or the most common beta), one line per gamma;
  (d3): stochastic at the largest gamma, one line per beta (the paper's inset). With a
  ``series`` column (``model.fig10.fig10d_curves``) d2 takes the ``gamma`` rows and d3 the
  ``beta`` rows.

CSV beside the figure: ``panel, model, frequency_hz, gamma, beta, time_over_period,
vel_over_aw, ref_over_aw, mean_speed_mm_s``.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib as mpl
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

ALIASES: dict[str, str] = {"cycle_phase": "time_over_period", "speed_norm": "vel_over_aw", "ref_speed_norm": "ref_over_aw"}
"""Column names of ``threep_analysis.model.two_anchor.velocity_trace`` accepted as aliases."""


def _ramp(values: np.ndarray) -> dict[float, tuple]:
    """Colour per value from the (colour-blind-safe) viridis ramp, dark = small."""
    v = np.unique(np.asarray(values, float))
    cmap = mpl.colormaps["viridis"]
    pos = np.linspace(0.0, 0.85, v.size) if v.size > 1 else np.array([0.0])
    return {float(x): cmap(p) for x, p in zip(v, pos, strict=True)}


def fig10(
    timeseries: pd.DataFrame,
    sweeps: pd.DataFrame,
    out_stem: str | Path,
    main_beta: float | None = None,
) -> FigureResult:
    """Fig. 10 (b)-(d): model velocity examples (v/(A omega) vs t/T) and speed sweeps
    (mean speed in mm/s vs drive frequency in Hz) for the deterministic and stochastic
    models."""
    timeseries = timeseries.rename(columns={k: v for k, v in ALIASES.items() if k in timeseries.columns and v not in timeseries.columns})
    require_columns(timeseries, ["time_over_period", "vel_over_aw", "ref_over_aw", "model", "frequency_hz"], "fig10 timeseries table")
    require_columns(sweeps, ["model", "gamma", "beta", "frequency_hz", "mean_speed_mm_s"], "fig10 sweeps table")
    ts = timeseries.copy()
    ts["model"] = ts["model"].astype(str)
    if "panel" not in ts.columns:
        ts["panel"] = np.where(ts["model"] == "deterministic", "b", "c")
    ts["panel"] = ts["panel"].astype(str)
    keys = ts[["panel", "model", "frequency_hz"]].drop_duplicates()
    keys = sorted((tuple(r) for r in keys.itertuples(index=False)), key=lambda k: (k[0][:1], k[1], float(k[2]), k[0]))[:8]
    rows = []
    for p, m, f in keys:
        g = ts[(ts["panel"] == p) & (ts["model"] == m) & (ts["frequency_hz"] == f)].sort_values("time_over_period")
        rows.append(pd.DataFrame({"panel": p, "model": m, "frequency_hz": float(f),
                                  "gamma": g["gamma"].to_numpy(float) if "gamma" in g.columns else np.nan,
                                  "beta": np.nan,
                                  "time_over_period": g["time_over_period"].to_numpy(float),
                                  "vel_over_aw": g["vel_over_aw"].to_numpy(float),
                                  "ref_over_aw": g["ref_over_aw"].to_numpy(float)}))
    sw = sweeps.copy()
    sw["model"] = sw["model"].astype(str)
    det = sw[sw["model"] == "deterministic"]
    sto = sw[sw["model"] == "stochastic"]
    if main_beta is None and len(sto):
        betas = sto["beta"].astype(float)
        main_beta = 0.3 if np.isclose(betas, 0.3).any() else float(betas.mode().iloc[0])
    if "series" in sto.columns:  # model.fig10.fig10d_curves: gamma sweep and beta sweep rows
        sto_main = sto[(sto["series"] == "gamma") & np.isclose(sto["beta"].astype(float), main_beta)]
        sto_beta = sto[sto["series"] == "beta"]
        gmax = float(sto_beta["gamma"].max()) if len(sto_beta) else math.nan
    else:
        sto_main = sto[np.isclose(sto["beta"].astype(float), main_beta)] if len(sto) else sto
        gmax = float(sto["gamma"].max()) if len(sto) else math.nan
        sto_beta = sto[np.isclose(sto["gamma"].astype(float), gmax)] if len(sto) else sto
    for p, d in (("d1", det), ("d2", sto_main), ("d3", sto_beta)):
        if len(d):
            d = d.sort_values(["gamma", "beta", "frequency_hz"])
            rows.append(pd.DataFrame({"panel": p, "model": d["model"].to_numpy(), "frequency_hz": d["frequency_hz"].to_numpy(float),
                                      "gamma": d["gamma"].to_numpy(float), "beta": d["beta"].to_numpy(float),
                                      "mean_speed_mm_s": d["mean_speed_mm_s"].to_numpy(float)}))
    table = pd.concat(rows, ignore_index=True)[
        ["panel", "model", "frequency_hz", "gamma", "beta", "time_over_period", "vel_over_aw", "ref_over_aw", "mean_speed_mm_s"]
    ]
    letters = list(dict.fromkeys(str(k[0])[:1] for k in keys))  # one row per panel letter
    nrows_ts = max(1, len(letters))
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 1.9 * nrows_ts + 2.3)
        top_fig, bottom_fig = fig.subfigures(2, 1, height_ratios=[1.9 * nrows_ts, 2.3])
        row_figs = np.atleast_1d(top_fig.subfigures(nrows_ts, 1))
        per_letter = {L: [k for k in keys if str(k[0])[:1] == L]
                      for L in letters}
        row_axes = {L: np.atleast_1d(row_figs[r].subplots(1, max(2, len(per_letter[L])),
                                                          squeeze=False)).ravel()
                    for r, L in enumerate(letters)}
        for L, axs in row_axes.items():
            for ax in axs[len(per_letter[L]):]:
                ax.set_visible(False)
        seen: dict[str, int] = {}
        for i, (p, m, f) in enumerate(keys):
            letter = str(p)[:1]
            c = seen.get(letter, 0)
            seen[letter] = c + 1
            ax = row_axes[letter][c]
            g = table[(table["panel"] == p) & (table["model"] == m) & (table["frequency_hz"] == float(f))]
            # the body (wide, vermillion) first and the reference (thin, dashed, black) on top: where
            # the body follows the reference exactly (low frequency) both stay visible
            ax.plot(g["time_over_period"], g["vel_over_aw"], color=OKABE_ITO["vermillion"], lw=1.8, label="Body", zorder=2)
            ax.plot(g["time_over_period"], g["ref_over_aw"], color=OKABE_ITO["black"], lw=0.8, ls=(0, (3, 1.5)),
                    label="No-slip reference", zorder=3)
            ax.axhline(0.0, color=OKABE_ITO["black"], lw=0.4)
            lo = float(np.nanmin(g[["vel_over_aw", "ref_over_aw"]].to_numpy()))
            hi = float(np.nanmax(g[["vel_over_aw", "ref_over_aw"]].to_numpy()))
            ax.set_ylim(lo - 0.1 * (hi - lo), hi + 0.5 * (hi - lo))
            ax.set_xlabel("Time t/T (periods)")
            if c == 0:
                ax.set_ylabel("Velocity v/(Aω) (dimensionless)")
            gam = g["gamma"].iloc[0] if "gamma" in g and len(g) else None
            gtxt = f", γ = {float(gam):g}" if gam is not None and np.isfinite(gam) else ""
            short = {"deterministic": "determ.", "stochastic": "stoch."}.get(m, m)
            panel_tag(ax, f"{letter}{seen[letter]}", f"{short} {float(f):g} Hz{gtxt}")
            if i == 0:
                ax.legend(loc="upper left", ncols=1, fontsize=7)
        sweep_axes = []
        for k, (p, title, by) in enumerate((("d1", "deterministic", "gamma"),
                                            ("d2", f"stochastic, β = {main_beta:g}" if main_beta is not None else "stochastic", "gamma"),
                                            ("d3", f"stochastic, γ = {gmax:g}", "beta"))):
            ax = bottom_fig.add_subplot(1, 3, k + 1, sharey=sweep_axes[0] if sweep_axes else None)
            sweep_axes.append(ax)
            d = table[table["panel"] == p]
            colors = _ramp(d[by].to_numpy(float)) if len(d) else {}
            sym = "γ" if by == "gamma" else "β"
            for v, g in d.groupby(by, sort=True):
                ax.plot(g["frequency_hz"], g["mean_speed_mm_s"], color=colors[float(v)], lw=1.0, label=f"{sym} = {v:g}")
            ax.set_xlabel("Drive frequency (Hz)")
            if k == 0:
                ax.set_ylabel("Mean speed (mm/s)")
            else:
                ax.tick_params(labelleft=False)
            panel_tag(ax, p, title)
            if len(d):
                ax.legend(loc="upper left", fontsize=7, ncols=2 if d[by].nunique() > 3 else 1, handlelength=1.0,
                          columnspacing=0.8)
        top = float(np.nanmax(table["mean_speed_mm_s"])) if table["mean_speed_mm_s"].notna().any() else 1.0
        sweep_axes[0].set_ylim(0, 1.6 * top)
        return save_figure(fig, table, out_stem)
