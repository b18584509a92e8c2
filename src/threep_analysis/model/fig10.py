"""Data behind Fig. 10 (b-d): model velocity traces and mean speed vs frequency.

Plain tables for the figures package; nothing here plots. ``write_fig10`` writes them
as CSV plus a JSON with the two-breakpoint shape of every curve.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.atomic import write_csv, write_json
from threep_analysis.model.params import TwoAnchorParams
from threep_analysis.model.regimes import curve_shape
from threep_analysis.model.sweep import sweep
from threep_analysis.model.two_anchor import velocity_trace

GAMMAS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
BETAS: tuple[float, ...] = (0.9, 0.7, 0.5, 0.3, 0.1)
FREQS_HZ: np.ndarray = np.arange(10.0, 251.0, 10.0)


def _traces(specs: list[tuple[str, str, TwoAnchorParams, float]], n_cycles: int,
            samples_per_cycle: int, seed: int) -> pd.DataFrame:
    out = []
    for panel, model, p, f in specs:
        tr = velocity_trace(p, f, n_cycles, samples_per_cycle=samples_per_cycle, seed=seed)
        tr.insert(0, "frequency_hz", f)
        tr.insert(0, "beta", p.beta if p.stochastic else np.nan)
        tr.insert(0, "gamma", p.gamma)
        tr.insert(0, "model", model)
        tr.insert(0, "panel", panel)
        out.append(tr)
    return pd.concat(out, ignore_index=True)


def fig10b_traces(low_hz: float = 50.0, high_hz: float = 250.0, gamma: float = 1.0,
                  n_cycles: int = 3, samples_per_cycle: int = 400) -> pd.DataFrame:
    """Fig. 10(b): deterministic velocity at a low and a high frequency with the no-slip
    reference (columns of :func:`~threep_analysis.model.two_anchor.velocity_trace` plus
    ``panel, model, gamma, beta, frequency_hz``). Steady state (after warm-up)."""
    p = TwoAnchorParams.paper("deterministic", gamma=gamma)
    return _traces([("b_low", "deterministic", p, low_hz), ("b_high", "deterministic", p, high_hz)],
                   n_cycles, samples_per_cycle, 0)


def fig10c_traces(freqs_hz: Sequence[float] = (50.0, 250.0), gamma: float = 1.0, beta: float = 0.3,
                  n_cycles: int = 4, samples_per_cycle: int = 400, seed: int = 0) -> pd.DataFrame:
    """Fig. 10(c): deterministic vs stochastic traces at 50 and 250 Hz, gamma = 1
    (stochastic beta = 0.3, slip draws from ``seed``)."""
    specs = []
    for f in freqs_hz:
        specs.append(("c", "deterministic", TwoAnchorParams.paper("deterministic", gamma=gamma), float(f)))
        specs.append(("c", "stochastic", TwoAnchorParams.paper("stochastic", gamma=gamma, beta=beta), float(f)))
    return _traces(specs, n_cycles, samples_per_cycle, seed)


def fig10d_curves(freqs_hz: np.ndarray = FREQS_HZ, gammas: Sequence[float] = GAMMAS,
                  beta: float = 0.3, betas: Sequence[float] = BETAS, beta_sweep_gamma: float = 1.0,
                  seeds: int = 5, seed: int = 0) -> pd.DataFrame:
    """Fig. 10(d): mean speed vs frequency.

    Rows ``series = "gamma"``: deterministic and stochastic (``beta``) for each gamma;
    ``series = "beta"``: stochastic at gamma = ``beta_sweep_gamma`` for each beta (inset).
    Columns ``series, model, gamma, beta, frequency_hz, mean_speed_mm_s, sd_mm_s,
    n_seeds``.
    """
    rows = []
    for g in gammas:
        for model in ("deterministic", "stochastic"):
            df = sweep(model, g, beta, freqs_hz, seeds=seeds, seed=seed)
            df.insert(0, "beta", beta if model == "stochastic" else np.nan)
            df.insert(0, "gamma", g)
            df.insert(0, "model", model)
            df.insert(0, "series", "gamma")
            rows.append(df)
    for b in betas:
        df = sweep("stochastic", beta_sweep_gamma, b, freqs_hz, seeds=seeds, seed=seed)
        df.insert(0, "beta", b)
        df.insert(0, "gamma", beta_sweep_gamma)
        df.insert(0, "model", "stochastic")
        df.insert(0, "series", "beta")
        rows.append(df)
    return pd.concat(rows, ignore_index=True)


def curve_shapes(curves: pd.DataFrame) -> list[dict]:
    """Two-breakpoint shape (f1, f2, slopes, linear-plateau-linear) of every curve in a
    :func:`fig10d_curves` table."""
    out = []
    for (series, model, gamma, beta), g in curves.groupby(
            ["series", "model", "gamma", "beta"], dropna=False, sort=True):
        sh = curve_shape(g["frequency_hz"].to_numpy(), g["mean_speed_mm_s"].to_numpy())
        out.append({"series": series, "model": model, "gamma": float(gamma),
                    "beta": None if pd.isna(beta) else float(beta),
                    "f1_hz": sh.f1_hz, "f2_hz": sh.f2_hz,
                    "slopes_mm_s_per_hz": list(sh.slopes_mm_s_per_hz), "rss": sh.rss,
                    "linear_plateau_linear": sh.linear_plateau_linear})
    return out


def write_fig10(out_dir: str | os.PathLike, seeds: int = 5, seed: int = 0) -> dict[str, Path]:
    """Write ``fig10b_traces.csv``, ``fig10c_traces.csv``, ``fig10d_curves.csv`` and
    ``fig10d_shapes.json`` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    paths = {"b": out / "fig10b_traces.csv", "c": out / "fig10c_traces.csv",
             "d": out / "fig10d_curves.csv", "shapes": out / "fig10d_shapes.json"}
    write_csv(paths["b"], fig10b_traces(gamma=0.5))  # (c) shows gamma = 1: (b) uses another ratio
    write_csv(paths["c"], fig10c_traces(seed=seed))
    curves = fig10d_curves(seeds=seeds, seed=seed)
    write_csv(paths["d"], curves)
    write_json(paths["shapes"], {"curves": curve_shapes(curves)})
    return paths
