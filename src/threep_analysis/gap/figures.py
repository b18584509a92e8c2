"""Figures of the gap diagnosis: residual map (observable x frequency), before/after
overlays on held-out conditions, candidate ranking by held-out score. Project style,
Agg canvas, deterministic PNG saves through ``threep_analysis.atomic``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.atomic import atomic_path, write_csv
from threep_analysis.figures._common import new_figure, style

_META = {"Software": None}


def _save(fig, path: Path) -> str:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=150, metadata=_META)
    return path.name


def overlay_figure(heldout: pd.DataFrame):
    """Before/after overlay from the held-out table (``gap/heldout_speeds.csv``: setup,
    amplitude, frequency_hz, mean_speed_mm_s, sd_speed_mm_s, pred_before_mm_s,
    pred_after_mm_s): exactly the predictions that are scored, made at the held-out
    conditions with their measured inputs. Returns the figure (call inside ``style()``)."""
    fig = new_figure(7.0, 3.2)
    groups = list(heldout.groupby(["setup", "amplitude"], sort=True))
    for i, ((setup, amp), g) in enumerate(groups):
        ax = fig.add_subplot(1, len(groups), i + 1)
        g = g.sort_values("frequency_hz")
        ax.errorbar(g["frequency_hz"], g["mean_speed_mm_s"], yerr=np.nan_to_num(g["sd_speed_mm_s"]),
                    fmt="o", ms=3, color="k", label="held-out")
        ax.plot(g["frequency_hz"], g["pred_before_mm_s"], ".-", ms=3, label="sim (recalibrated)")
        ax.plot(g["frequency_hz"], g["pred_after_mm_s"], ".-", ms=3, label="sim + effects")
        ax.set_title(f"{setup}, a = {amp:g}", fontsize=8)
        ax.set_xlabel("frequency (Hz)")
        if i == 0:
            ax.set_ylabel("speed (mm/s)")
            ax.legend(fontsize=6)
    return fig


def write_figures(out: Path, report: dict, rmap: pd.DataFrame, heldout: pd.DataFrame) -> list[str]:
    """Write the three figures (+ the residual-map table) into ``out``; returns file names.
    ``heldout``: the held-out table of :func:`overlay_figure`."""
    names = []
    with style():
        # residual map
        if not rmap.empty:
            write_csv(out / "residual_map.csv", rmap)
            piv = rmap.pivot_table(index="observable", columns="frequency_hz", values="z", aggfunc="mean")
            fig = new_figure(7.0, 0.4 * len(piv) + 1.6)
            ax = fig.add_subplot(111)
            z = np.clip(piv.to_numpy(float), -6, 6)
            im = ax.imshow(z, aspect="auto", cmap="RdBu_r", vmin=-6, vmax=6, interpolation="nearest")
            ax.set_yticks(range(len(piv)), piv.index)
            xt = np.arange(0, piv.shape[1], max(1, piv.shape[1] // 10))
            ax.set_xticks(xt, [f"{piv.columns[i]:g}" for i in xt])
            ax.set_xlabel("drive frequency (Hz)")
            ax.set_title("sim residual / uncertainty (z, clipped at 6)")
            fig.colorbar(im, ax=ax, label="z")
            names.append(_save(fig, out / "residual_map.png"))
        # before/after overlays on held-out conditions
        names.append(_save(overlay_figure(heldout), out / "overlay_heldout.png"))
        # candidate ranking
        rows = []
        for sub, s in report["subsystems"].items():
            rows.append((f"{sub}: sim", np.sqrt(s["baseline"]["heldout"]["T"])))
            for name, c in s["candidates"].items():
                rows.append((f"{sub}: +{name}", np.sqrt(c["heldout"]["T"])))
            if len(s["selected"]) > 1:
                rows.append((f"{sub}: +{'+'.join(s['selected'])}", np.sqrt(s["final"]["heldout"]["T"])))
        fig = new_figure(6.0, 0.3 * len(rows) + 1.2)
        ax = fig.add_subplot(111)
        ax.barh(range(len(rows)), [r[1] for r in rows], color="0.4")
        ax.set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=7)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel("sqrt of held-out statistic T (lower is better)")
        names.append(_save(fig, out / "candidate_ranking.png"))
    return names
