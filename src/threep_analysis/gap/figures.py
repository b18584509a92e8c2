"""Figures of the gap diagnosis: residual map (observable x frequency), before/after
overlays on held-out conditions, candidate ranking by held-out score.

Same standard as the paper figures (:mod:`threep_analysis.figures`): project style, Agg
canvas, saved by :func:`threep_analysis.figures._common.save_figure` as ``<name>.png``
(300 dpi), ``<name>.pdf`` and ``<name>.csv`` (the plotted table), atomically and
deterministically, with the figure record and its text/layout problems embedded in the
PNG (checked by :func:`threep_analysis.figures.checks.check_figure_files`).

CSVs: ``residual_map.csv`` = ``observable, frequency_hz, z`` (the diagnosis' residual map)
plus ``row`` (the row label drawn); ``overlay_heldout.csv`` = the held-out table
(``gap/heldout_speeds.csv`` columns) plus ``panel``; ``candidate_ranking.csv`` =
``subsystem, model, kind, T, sqrt_T, baseline_sqrt_T, selected`` (kind ``baseline``,
``candidate`` or ``selected_set``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.colors import SymLogNorm
from matplotlib.figure import Figure

from threep_analysis.figures._common import (
    DOUBLE_COLUMN_IN,
    OKABE_ITO,
    amplitude_label,
    legend_data_first,
    new_figure,
    save_figure,
    style,
    write_placeholder,
)

FIGURE_NAMES: tuple[str, ...] = ("residual_map", "overlay_heldout", "candidate_ranking")
"""Stems of the gap figures (each written as .png, .pdf and .csv)."""
Z_LINEAR: float = 2.0
"""|z| up to which the residual map's colour scale is linear (about the significance level);
beyond it the scale is logarithmic up to the largest |z|, so no cell saturates."""
Z_SIGNIFICANT: float = 2.0
"""|z| beyond which a residual-map cell is significant (caption, colour-bar mark)."""


def row_label(observable: str) -> str:
    """Readable residual-map row: ``speed free a=1`` -> ``speed, free runs, full amplitude``
    (``a`` is the drive amplitude fraction of the diagnosis' observable names)."""
    parts = str(observable).split()
    amp = next((p for p in parts if p.startswith("a=")), None)
    if amp is None or parts[0] != "speed":
        return str(observable)
    setup = [p for p in parts[1:] if p != amp]
    try:
        a = amplitude_label(float(amp[2:]))
    except ValueError:
        return str(observable)
    return f"speed, {' '.join(setup)} runs, {a}"


def residual_map_figure(rmap: pd.DataFrame) -> tuple[Figure, pd.DataFrame]:
    """Residual map (call inside ``style()``): z of measured minus baseline sim per
    observable (row) and frequency (column), on a symmetric colour scale linear to
    ±``Z_LINEAR`` and logarithmic beyond, up to the largest |z| (nothing clipped)."""
    table = rmap.assign(row=[row_label(o) for o in rmap["observable"]])
    piv = table.pivot_table(index="row", columns="frequency_hz", values="z", aggfunc="mean")
    piv = piv.loc[sorted(piv.index, key=lambda r: (not r.startswith("speed"), r))]
    z = piv.to_numpy(float)
    zmax = float(np.ceil(max(6.0, np.nanmax(np.abs(z))) if np.isfinite(z).any() else 6.0))
    fig = new_figure(DOUBLE_COLUMN_IN, 0.32 * len(piv) + 1.5)
    ax = fig.add_subplot(111)
    ax.set_label("map")
    norm = SymLogNorm(linthresh=Z_LINEAR, linscale=1.0, vmin=-zmax, vmax=zmax, base=10)
    im = ax.imshow(z, aspect="auto", cmap="RdBu_r", norm=norm, interpolation="nearest")
    ax.set_yticks(range(len(piv)), piv.index)
    xt = np.arange(0, piv.shape[1], max(1, piv.shape[1] // 10))
    ax.set_xticks(xt, [f"{piv.columns[i]:g}" for i in xt])
    ax.set_xlabel("Drive frequency (Hz)")
    ax.set_title(f"Standardized residual z of the baseline sim per observable (|z| max {np.nanmax(np.abs(z)):.1f})",
                 loc="left")
    ticks = sorted({-zmax, -Z_SIGNIFICANT, 0.0, Z_SIGNIFICANT, zmax} | ({-6.0, 6.0} if zmax > 8 else set()))
    cb = fig.colorbar(im, ax=ax, ticks=ticks)
    cb.ax.set_label("colour bar")
    cb.set_label("z (sd units)")
    cb.ax.set_yticklabels([f"{t:g}" for t in ticks])
    return fig, table


def overlay_figure(heldout: pd.DataFrame) -> Figure:
    """Before/after overlay from the held-out table (``gap/heldout_speeds.csv``: setup,
    amplitude, frequency_hz, mean_speed_mm_s, sd_speed_mm_s, pred_before_mm_s,
    pred_after_mm_s): exactly the predictions that are scored, made at the held-out
    conditions with their measured inputs. Returns the figure (call inside ``style()``)."""
    groups = list(heldout.groupby(["setup", "amplitude"], sort=True))
    fig = new_figure(DOUBLE_COLUMN_IN, 3.0)
    top = float(np.nanmax(heldout[["mean_speed_mm_s", "pred_before_mm_s", "pred_after_mm_s"]].to_numpy(float)))
    top = max(top, float(np.nanmax(heldout["mean_speed_mm_s"] + np.nan_to_num(heldout["sd_speed_mm_s"]))))
    for i, ((setup, amp), g) in enumerate(groups):
        ax = fig.add_subplot(1, len(groups), i + 1)
        ax.set_label(chr(ord("a") + i))
        g = g.sort_values("frequency_hz")
        ax.errorbar(g["frequency_hz"], g["mean_speed_mm_s"], yerr=np.nan_to_num(g["sd_speed_mm_s"]),
                    fmt="o", ms=3, color=OKABE_ITO["black"], elinewidth=0.6, label="Held-out mean ± sd")
        ax.plot(g["frequency_hz"], g["pred_before_mm_s"], ".-", ms=3, color=OKABE_ITO["blue"], label="sim (recalibrated)")
        ax.plot(g["frequency_hz"], g["pred_after_mm_s"], ".-", ms=3, color=OKABE_ITO["vermillion"], label="sim + effects")
        ax.set_title(f"({chr(ord('a') + i)}) {setup} runs, {amplitude_label(float(amp))}", loc="left")
        ax.set_xlabel("Drive frequency (Hz)")
        ax.set_ylim(0, 1.35 * top)
        ax.set_xlim(0, 1.04 * float(heldout["frequency_hz"].max()))  # the last markers whole
        if i == 0:
            ax.set_ylabel("Mean speed (mm/s)")
            legend_data_first(ax, loc="upper left", fontsize=7)
    return fig


def ranking_table(report: Mapping[str, Any]) -> pd.DataFrame:
    """One row per bar of the ranking: the baseline sim, each candidate, and the selected
    set when it has more than one effect, per subsystem, with ``T`` (held-out statistic)
    and ``sqrt_T``."""
    rows = []
    for sub, s in report["subsystems"].items():
        base = float(s["baseline"]["heldout"]["T"])
        sel = list(s.get("selected") or [])
        rows.append({"subsystem": sub, "model": "sim", "kind": "baseline", "T": base, "selected": False})
        for name, c in s["candidates"].items():
            rows.append({"subsystem": sub, "model": f"+{name}", "kind": "candidate",
                         "T": float(c["heldout"]["T"]), "selected": name in sel})
        if len(sel) > 1:
            rows.append({"subsystem": sub, "model": "+" + "+".join(sel), "kind": "selected_set",
                         "T": float(s["final"]["heldout"]["T"]), "selected": True})
    t = pd.DataFrame(rows, columns=["subsystem", "model", "kind", "T", "selected"])
    t["sqrt_T"] = np.sqrt(t["T"].clip(lower=0.0))
    t["baseline_sqrt_T"] = t["subsystem"].map(t[t["kind"] == "baseline"].set_index("subsystem")["sqrt_T"])
    return t[["subsystem", "model", "kind", "T", "sqrt_T", "baseline_sqrt_T", "selected"]]


def ranking_figure(table: pd.DataFrame) -> Figure:
    """Horizontal bars of sqrt(T) on a log axis, one group per subsystem, with the
    subsystem's baseline sim marked by a dashed line through its group; selected effects
    coloured (call inside ``style()``)."""
    n = len(table)
    fig = new_figure(DOUBLE_COLUMN_IN, 0.26 * n + 1.4)
    ax = fig.add_subplot(111)
    ax.set_label("ranking")
    y = np.arange(n)
    colour = np.where(table["kind"] == "baseline", OKABE_ITO["grey"],
                      np.where(table["selected"], OKABE_ITO["vermillion"], OKABE_ITO["blue"]))
    x = table["sqrt_T"].to_numpy(float)
    lo = 10 ** np.floor(np.log10(max(np.nanmin(x[x > 0]) if (x > 0).any() else 1.0, 1e-6)))
    ax.barh(y, x - lo, left=lo, color=colour, height=0.7)
    for c, lab in ((OKABE_ITO["grey"], "baseline sim"), (OKABE_ITO["blue"], "sim + candidate"),
                   (OKABE_ITO["vermillion"], "kept by forward selection")):
        ax.barh([np.nan], [np.nan], color=c, label=lab)
    for _sub, g in table.groupby("subsystem", sort=False):
        i0, i1 = int(g.index.min()), int(g.index.max())
        ax.plot([g["baseline_sqrt_T"].iloc[0]] * 2, [i0 - 0.45, i1 + 0.45], color=OKABE_ITO["black"], ls="--", lw=0.9,
                label="baseline sim level" if i0 == 0 else None)
    ax.set_yticks(y, [f"{s}: {m.replace('_', ' ')}" for s, m in zip(table["subsystem"], table["model"], strict=True)])
    ax.set_ylim(n - 0.4, -0.6 - 0.12 * n)  # top: room for the legend
    ax.set_xscale("log")
    ax.set_xlim(lo, 10 ** np.ceil(np.log10(np.nanmax(x) * 1.05)))
    ax.set_xlabel("√T of the held-out test, lower is better (dimensionless)")
    ax.legend(loc="upper right", ncols=4, fontsize=7, handlelength=1.2, columnspacing=0.8)
    return fig


def write_figures(out: Path, report: dict, rmap: pd.DataFrame, heldout: pd.DataFrame) -> list[str]:
    """Write the three figures (PNG + PDF + CSV each) into ``out``; returns the PNG names.
    ``heldout``: the held-out table of :func:`overlay_figure`."""
    out = Path(out)
    names = []
    with style():
        if not rmap.empty:
            fig, table = residual_map_figure(rmap)
            names.append(save_figure(fig, table, out / "residual_map").png.name)
        else:  # the workflow declares every gap figure: say why this one is empty
            names.append(write_placeholder(out / "residual_map", "residual_map",
                                           "no residuals to map (no condition with a "
                                           "residual)").png.name)
        h = heldout.assign(panel=[chr(ord("a") + k) for k in heldout.groupby(["setup", "amplitude"], sort=True).ngroup()])
        names.append(save_figure(overlay_figure(heldout), h, out / "overlay_heldout").png.name)
        table = ranking_table(report)
        names.append(save_figure(ranking_figure(table), table, out / "candidate_ranking").png.name)
    return names
