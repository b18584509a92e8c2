"""Transmission figures: Fig. 4 (eq. 3 kinematics), Fig. 6 (bench test), Fig. 13 (sweep).

Input column contracts (units in names):

* :func:`fig4` takes no data; it evaluates eq. 3,
  ``Lo = sqrt(L^2 sin^2 a0 + 2 L Li cos a0 - Li^2) - L sin a0``.
* :func:`fig6` ``bench``: ``time_s, input_mm, output_mm, output_rigid_mm, output_fit_mm``
  (measured input, measured output, eq. 3 with the design L, eq. 3 with the fitted
  effective length), one row per frame of one bench trial.
* :func:`fig13` ``amplitude``: ``frequency_hz, claw, amplitude_mm`` and ``sd_mm`` (or
  ``sd``), one row per claw and drive frequency: mean output amplitude (half
  peak-to-peak) and its sd over cycles/trials.

CSV beside each figure (tidy, one row per plotted point):

* fig4: ``panel, alpha0_deg, input_um, output_mm`` (panel ``a``: curves; panel ``b``:
  maximum output at the largest input vs alpha0, ``input_um`` constant).
* fig6: ``panel, series, time_s, displacement_mm`` with series ``measured``, ``rigid``,
  ``fit`` (panel ``a`` input, ``b`` output).
* fig13: ``panel, series, claw, frequency_hz, amplitude_mm, sd_mm, n`` with series
  ``measured`` (per claw and frequency: mean, sd over ``n`` trials) and, when the model's
  claw amplitude is given, ``model_A`` (one row per panel, frequency NaN).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.figures._common import (
    DOUBLE_COLUMN_IN,
    OKABE_ITO,
    SEQUENCE,
    SINGLE_COLUMN_IN,
    FigureResult,
    legend_data_first,
    new_figure,
    panel_tag,
    require_columns,
    save_figure,
    style,
)
from threep_analysis.model.kinematics import output_displacement_mm as _model_eq3
from threep_analysis.units import MM_TO_UM, UM_TO_MM

PAPER_LINK_LENGTH_MM: float = 5.0
PAPER_ALPHAS_DEG: tuple[float, ...] = (10.0, 20.0, 30.0, 40.0, 50.0)
PAPER_INPUT_MAX_UM: float = 250.0


def output_displacement_mm(input_mm: np.ndarray | float, alpha0_deg: np.ndarray | float, length_mm: float) -> np.ndarray:
    """Eq. 3: transmission output Lo (mm) for input Li (mm), initial angle alpha0 (deg).

    Ideal pin-joint quarter linkage of link length ``length_mm``; positive root, NaN where
    the linkage cannot reach the input. Delegates to
    :func:`threep_analysis.model.kinematics.output_displacement_mm` (argument order here:
    input, alpha0, length).
    """
    return _model_eq3(input_mm, link_length_mm=length_mm, alpha0_deg=alpha0_deg)


def fig4_table(
    alphas_deg: Sequence[float] = PAPER_ALPHAS_DEG,
    length_mm: float = PAPER_LINK_LENGTH_MM,
    input_max_um: float = PAPER_INPUT_MAX_UM,
    n_points: int = 101,
) -> pd.DataFrame:
    """Tidy table of Fig. 4: eq. 3 curves (panel a) and max output vs alpha0 (panel b)."""
    li_um = np.linspace(0.0, input_max_um, n_points)
    a = np.asarray(alphas_deg, dtype=float)
    lo = output_displacement_mm(li_um[None, :] * UM_TO_MM, a[:, None], length_mm)
    pa = pd.DataFrame(
        {
            "panel": "a",
            "alpha0_deg": np.repeat(a, n_points),
            "input_um": np.tile(li_um, a.size),
            "output_mm": lo.ravel(),
        }
    )
    ab = np.linspace(1.0, 60.0, 60)
    pb = pd.DataFrame(
        {
            "panel": "b",
            "alpha0_deg": ab,
            "input_um": input_max_um,
            "output_mm": output_displacement_mm(input_max_um * UM_TO_MM, ab, length_mm),
        }
    )
    return pd.concat([pa, pb], ignore_index=True)


def fig4(
    out_stem: str | Path,
    alphas_deg: Sequence[float] = PAPER_ALPHAS_DEG,
    length_mm: float = PAPER_LINK_LENGTH_MM,
    input_max_um: float = PAPER_INPUT_MAX_UM,
) -> FigureResult:
    """Fig. 4: eq. 3 output (mm) vs input (um) per alpha0, and max output vs alpha0."""
    table = fig4_table(alphas_deg, length_mm, input_max_um)
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 2.5)
        ax1, ax2 = fig.subplots(1, 2)
        pa = table[table["panel"] == "a"]
        for i, (a0, g) in enumerate(pa.groupby("alpha0_deg", sort=True)):
            ax1.plot(g["input_um"], g["output_mm"], color=SEQUENCE[i % len(SEQUENCE)], label=f"α0 = {a0:g}°")
        ax1.set_xlabel("Input displacement Li (µm)")
        ax1.set_ylabel("Output displacement Lo (mm)")
        ax1.set_xlim(0, input_max_um)
        ax1.set_ylim(bottom=0)
        ax1.legend(loc="upper left")
        panel_tag(ax1, "a", f"eq. 3, L = {length_mm:g} mm")
        pb = table[table["panel"] == "b"]
        ax2.plot(pb["alpha0_deg"], pb["output_mm"], color=OKABE_ITO["black"], label="eq. 3")
        sel = output_displacement_mm(input_max_um * UM_TO_MM, np.asarray(alphas_deg, float), length_mm)
        ax2.plot(alphas_deg, sel, "o", color=OKABE_ITO["vermillion"], label="α0 of panel (a)")
        ax2.set_xlabel("Initial angle α0 (°)")
        ax2.set_ylabel(f"Max output at Li = {input_max_um:g} µm (mm)")
        ax2.set_ylim(bottom=0)
        ax2.legend(loc="upper right")
        panel_tag(ax2, "b", "maximum output")
        return save_figure(fig, table, out_stem)


def fig6(bench: pd.DataFrame, out_stem: str | Path, effective_length_ratio: float | None = None,
         length_mm: float | None = None, alpha0_deg: float | None = None) -> FigureResult:
    """Fig. 6(b): bench input and output displacement (mm) vs time (s).

    Measured output is compared with eq. 3 for the design link length ("rigid-link
    model"; ``length_mm`` L and rest angle ``alpha0_deg`` shown in the legend when given)
    and for the fitted effective length (ratio L_eff/L, shown in the legend when given).
    """
    require_columns(bench, ["time_s", "input_mm", "output_mm", "output_rigid_mm", "output_fit_mm"], "fig6 bench table")
    b = bench.sort_values("time_s")
    t = b["time_s"].to_numpy(float)
    series = [
        ("a", "measured", b["input_mm"]),
        ("b", "measured", b["output_mm"]),
        ("b", "rigid", b["output_rigid_mm"]),
        ("b", "fit", b["output_fit_mm"]),
    ]
    table = pd.concat(
        [pd.DataFrame({"panel": p, "series": s, "time_s": t, "displacement_mm": v.to_numpy(float)}) for p, s, v in series],
        ignore_index=True,
    )
    fit_label = "Effective-length fit" if effective_length_ratio is None else f"Effective-length fit (L_eff = {effective_length_ratio:.2f} L)"
    with style():
        fig = new_figure(SINGLE_COLUMN_IN, 3.8)
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(t, b["input_mm"] * MM_TO_UM, color=OKABE_ITO["black"], label="Measured input")
        ax1.set_ylabel("Input Li (µm)")
        ilo, ihi = float(np.nanmin(b["input_mm"])) * MM_TO_UM, float(np.nanmax(b["input_mm"])) * MM_TO_UM
        ax1.set_ylim(ilo - 0.05 * (ihi - ilo), ihi + 0.35 * (ihi - ilo))
        ax1.legend(loc="upper left")
        panel_tag(ax1, "a", "transmission input")
        ax2.plot(t, b["output_mm"], color=OKABE_ITO["black"], lw=1.4, label="Measured output")
        geo = ", ".join(x for x in (None if length_mm is None else f"L = {length_mm:g} mm",
                                    None if alpha0_deg is None else f"α0 = {alpha0_deg:g}°") if x)
        ax2.plot(t, b["output_rigid_mm"], color=OKABE_ITO["blue"], ls="--",
                 label=f"Rigid-link model (eq. 3{', ' + geo if geo else ''})")
        ax2.plot(t, b["output_fit_mm"], color=OKABE_ITO["vermillion"], ls="-", lw=0.9, label=fit_label)
        lo, hi = float(np.nanmin(table["displacement_mm"][table["panel"] == "b"])), float(np.nanmax(table["displacement_mm"][table["panel"] == "b"]))
        ax2.set_ylim(lo - 0.05 * (hi - lo), hi + 0.55 * (hi - lo))
        ax2.set_ylabel("Output Lo (mm)")
        ax2.set_xlabel("Time (s)")
        ax2.legend(loc="upper left", ncols=1)
        panel_tag(ax2, "b", "transmission output")
        return save_figure(fig, table, out_stem)


def measured_label(n_trials: np.ndarray) -> str:
    """Legend label of the measured points: 'mean ± sd over n trials' only when a point
    averages more than one trial (a single trial has no sd, so no error bar)."""
    n = np.asarray(n_trials, float)
    n = n[np.isfinite(n)]
    if n.size == 0:
        return "Measured"
    lo, hi = int(n.min()), int(n.max())
    if hi <= 1:
        return "Measured (one trial per frequency)"
    return f"Measured (mean ± sd, {lo if lo == hi else f'{lo}-{hi}'} trials)"


def fig13(amplitude: pd.DataFrame, out_stem: str | Path, model_amplitude_mm: float | None = None) -> FigureResult:
    """Fig. 13: output amplitude (mm) vs drive frequency (Hz), one panel per claw.

    Error bars are the given sd (none for a single trial; the legend says which); the
    dashed line is the claw's mean over the sweep. ``model_amplitude_mm`` (the overlay's
    ``amplitude_mm_full``: the claw stroke relative to the body in the locomotion tracks,
    the model's A) is drawn dotted when given, so the reader sees that it is not the
    transmission output shown by the points.
    """
    sd_col = "sd_mm" if "sd_mm" in amplitude.columns else "sd"
    require_columns(amplitude, ["frequency_hz", "claw", "amplitude_mm", sd_col], "fig13 amplitude table")
    claws = sorted(amplitude["claw"].astype(str).unique())
    parts = []
    for i, c in enumerate(claws):
        g = amplitude[amplitude["claw"].astype(str) == c].sort_values("frequency_hz")
        parts.append(
            pd.DataFrame(
                {
                    "panel": chr(ord("a") + i),
                    "series": "measured",
                    "claw": c,
                    "frequency_hz": g["frequency_hz"].to_numpy(float),
                    "amplitude_mm": g["amplitude_mm"].to_numpy(float),
                    "sd_mm": g[sd_col].to_numpy(float),
                    "n": g["n"].to_numpy(float) if "n" in g.columns else np.nan,
                }
            )
        )
        if model_amplitude_mm is not None:
            parts.append(pd.DataFrame({"panel": [chr(ord("a") + i)], "series": "model_A", "claw": c, "frequency_hz": np.nan,
                                       "amplitude_mm": float(model_amplitude_mm), "sd_mm": np.nan, "n": np.nan}))
    table = pd.concat(parts, ignore_index=True)
    meas = table[table["series"] == "measured"]
    with style():
        fig = new_figure(SINGLE_COLUMN_IN, 1.2 + 1.5 * len(claws))
        axes = np.atleast_1d(fig.subplots(len(claws), 1, sharex=True, sharey=True))
        top = float(np.nanmax(table["amplitude_mm"] + table["sd_mm"].fillna(0)))
        for i, (ax, c) in enumerate(zip(axes, claws, strict=True)):
            g = meas[meas["claw"] == c]
            lab = measured_label(g["n"].to_numpy(float))
            if g["sd_mm"].notna().any():
                ax.errorbar(g["frequency_hz"], g["amplitude_mm"], yerr=g["sd_mm"], fmt="o", color=SEQUENCE[i], label=lab)
            else:  # no sd to show: plain markers, no error-bar glyph in the legend
                ax.plot(g["frequency_hz"], g["amplitude_mm"], "o", color=SEQUENCE[i], label=lab)
            ax.axhline(float(g["amplitude_mm"].mean()), color=OKABE_ITO["grey"], ls="--", lw=0.8, label="Sweep mean")
            if model_amplitude_mm is not None:
                ax.axhline(float(model_amplitude_mm), color=OKABE_ITO["black"], ls=":", lw=1.0,
                           label=f"Model A = {float(model_amplitude_mm):.3g} mm (claw stroke)")
            ax.set_ylim(0, 1.7 * top)
            ax.set_ylabel("Output amplitude (mm)")
            legend_data_first(ax, loc="upper right", ncols=1, fontsize=7)
            panel_tag(ax, chr(ord("a") + i), c.replace("_", " "))
        axes[-1].set_xlabel("Drive frequency (Hz)")
        return save_figure(fig, table, out_stem)
