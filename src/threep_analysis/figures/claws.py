"""Claw figure: Fig. 9 (claw velocity over one period; claw-state fractions vs frequency).

Input column contracts (units in names):

* ``phase_table``: ``frequency_hz, phase, claw_vel_mm_s`` — phase-folded claw velocity
  relative to the ground (``phase`` in [0, 1) of the drive period), any number of samples
  per trial/cycle; the trials nearest to each requested frequency are used.
* ``fractions``: ``frequency_hz, p_stick, p_forward, p_backward`` (mean over trials of
  the fraction of the period in each state) and optional ``p_stick_sd, p_forward_sd,
  p_backward_sd``.
* ``fit``: ``{"p_forward": c, "p_stick": {"a", "b_per_hz", "c"}, "p_backward": {"a",
  "b_per_hz", "c"}}`` with ``P_stick = a e^(-b f) + c``, ``P_backward = -a e^(-b f) + c``
  (``p_backward`` optional: then ``1 - P_forward - P_stick``). Summary entries
  (``{"value": ...}``) and ``claws.``-prefixed keys are accepted too.

CSV beside the figure: ``panel, kind, state, frequency_hz, phase, claw_vel_mm_s,
claw_vel_sd_mm_s, fraction, fraction_sd``. Panel ``a<k>`` rows are phase-binned mean ± sd
of the claw velocity (``kind`` ``data``) and the threshold (``kind`` ``threshold``, phase
NaN); panel ``b`` rows are state fractions (``kind`` ``data``) and fitted curves (``kind``
``fit``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.legend_handler import HandlerTuple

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

STATES: tuple[str, ...] = ("stick", "forward", "backward")
FIT_GRID_POINTS: int = 121
"""Points of each drawn fit curve (between the lowest and highest measured frequency)."""
FRACTION_AXIS_TOP: float = 1.5
"""Top of panel (b)'s fraction axis (ticks stop at 1): room for the legend above the data."""
STATE_COLOR = {"stick": OKABE_ITO["blue"], "forward": OKABE_ITO["green"], "backward": OKABE_ITO["vermillion"]}
STATE_LABEL = {"stick": "Stick", "forward": "Forward slip", "backward": "Backward slip"}


def _val(x: Any) -> Any:
    return x["value"] if isinstance(x, Mapping) and "value" in x else x


def claw_fit_params(fit: Mapping[str, Any]) -> dict[str, Any]:
    """Normalise a claw fit dict (plain, summary-entry or ``claws.``-prefixed keys).

    Returns ``{"p_forward": float, "p_stick": (a, b_per_hz, c), "p_backward": (a,
    b_per_hz, c) or None}``.
    """
    q = fit.get("quantities", fit)
    get = lambda k: _val(q.get(k, q.get(f"claws.{k}")))  # noqa: E731
    pf = float(get("p_forward"))
    ps = get("p_stick")
    pb = get("p_backward")
    tri = lambda d: (float(d["a"]), float(d["b_per_hz"]), float(d["c"]))  # noqa: E731
    return {"p_forward": pf, "p_stick": tri(ps), "p_backward": None if pb is None else tri(pb)}


def claw_fit_curves(fit: Mapping[str, Any], frequency_hz: np.ndarray) -> dict[str, np.ndarray]:
    """Fitted state fractions at ``frequency_hz`` (Hz): keys ``stick, forward, backward``."""
    p = claw_fit_params(fit)
    f = np.asarray(frequency_hz, dtype=float)
    a, b, c = p["p_stick"]
    stick = a * np.exp(-b * f) + c
    forward = np.full_like(f, p["p_forward"])
    if p["p_backward"] is None:
        backward = 1.0 - forward - stick
    else:
        a2, b2, c2 = p["p_backward"]
        backward = -a2 * np.exp(-b2 * f) + c2
    return {"stick": stick, "forward": forward, "backward": backward}


def constancy_text(constancy: Mapping[str, Any] | None) -> str | None:
    """Legend title stating the test of a constant P_forward (``claws.p_forward_constancy``:
    lack-of-fit F test over frequencies), or None without a test."""
    if not constancy:
        return None
    c = constancy
    f_stat, p, df = c.get("f_stat"), c.get("p_value"), c.get("df")
    if f_stat is None or p is None or not df:
        return "P_forward constant? not testable (no replicate trials)"
    verdict = "rejected" if c.get("constant_rejected") else "not rejected"
    p_txt = f"p = {p:.2g}" if p >= 1e-4 else "p < 0.0001"
    return f"P_forward constant? F({df[0]}, {df[1]})\n= {f_stat:.3g}, {p_txt}: {verdict}"


def _phase_bins(phase: np.ndarray, vel: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and sd of ``vel`` in ``n_bins`` phase bins centred on k / n_bins.

    The number of bins is reduced to the number of distinct sampled phases (video at 20x
    the drive frequency samples only 20 phases), so no bin is empty by construction.
    The first bin is repeated at phase 1 so the curve closes over the period.
    """
    ph = np.mod(phase, 1.0)
    n = int(max(2, min(n_bins, np.unique(np.round(ph, 6)).size)))
    idx = np.floor(ph * n + 0.5).astype(int) % n
    cnt = np.bincount(idx, minlength=n).astype(float)
    s1 = np.bincount(idx, weights=vel, minlength=n)
    s2 = np.bincount(idx, weights=vel * vel, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / cnt
        sd = np.sqrt(np.maximum(s2 / cnt - mean**2, 0.0))
    centers = np.arange(n + 1) / n
    return centers, np.r_[mean, mean[0]], np.r_[sd, sd[0]]


def fig9(
    phase_table: pd.DataFrame,
    fractions: pd.DataFrame,
    fit: Mapping[str, Any],
    out_stem: str | Path,
    frequencies_hz: Sequence[float] = (30.0, 130.0, 230.0),
    threshold_mm_s: float = 35.0,
    n_bins: int = 40,
    constancy: Mapping[str, Any] | None = None,
) -> FigureResult:
    """Fig. 9: (a) claw velocity (mm/s) over one period at ~30/130/230 Hz with the stick
    threshold ±``threshold_mm_s``; (b) claw-state fractions vs frequency (Hz) with fits.

    Panel (a) shows the phase-binned mean ± sd over all samples of the frequency nearest
    to each requested one, each panel on its own velocity axis (the swing grows ~8x from
    30 to 230 Hz). Panel (b) draws the fits over the measured frequency range, in the
    state colours. ``constancy`` is the claws stage's ``claws.p_forward_constancy`` entry
    (:func:`threep_analysis.measure.claws.forward_slip_constancy`): its lack-of-fit test
    of the constant P_forward is printed as the title of panel (b)'s legend.
    """
    require_columns(phase_table, ["frequency_hz", "phase", "claw_vel_mm_s"], "fig9 phase table")
    require_columns(fractions, ["frequency_hz", "p_stick", "p_forward", "p_backward"], "fig9 fractions table")
    pt = phase_table[np.isfinite(phase_table["claw_vel_mm_s"].to_numpy(float))]
    avail = np.unique(pt["frequency_hz"].to_numpy(float))
    if avail.size == 0:
        from threep_analysis.io.errors import DataError

        raise DataError("fig9 phase table: column claw_vel_mm_s: no finite claw velocities")
    chosen = [float(avail[np.argmin(np.abs(avail - f))]) for f in frequencies_hz]
    rows = []
    for k, f in enumerate(chosen):
        g = pt[np.isclose(pt["frequency_hz"].to_numpy(float), f)]
        c, m, s = _phase_bins(g["phase"].to_numpy(float), g["claw_vel_mm_s"].to_numpy(float), n_bins)
        rows.append(pd.DataFrame({"panel": f"a{k + 1}", "kind": "data", "state": "", "frequency_hz": f, "phase": c,
                                  "claw_vel_mm_s": m, "claw_vel_sd_mm_s": s}))
        rows.append(pd.DataFrame({"panel": f"a{k + 1}", "kind": "threshold", "state": "", "frequency_hz": f,
                                  "phase": np.nan, "claw_vel_mm_s": [-threshold_mm_s, threshold_mm_s]}))
    fr = fractions.sort_values("frequency_hz")
    ff = fr["frequency_hz"].to_numpy(float)
    fgrid = np.linspace(float(ff.min()), float(ff.max()), FIT_GRID_POINTS)  # the fit's support, no extrapolation
    curves = claw_fit_curves(fit, fgrid)
    for st in STATES:
        sdc = f"p_{st}_sd"
        rows.append(pd.DataFrame({"panel": "b", "kind": "data", "state": st, "frequency_hz": ff,
                                  "fraction": fr[f"p_{st}"].to_numpy(float),
                                  "fraction_sd": fr[sdc].to_numpy(float) if sdc in fr.columns else np.nan}))
        rows.append(pd.DataFrame({"panel": "b", "kind": "fit", "state": st, "frequency_hz": fgrid,
                                  "fraction": curves[st]}))
    table = pd.concat(rows, ignore_index=True)[
        ["panel", "kind", "state", "frequency_hz", "phase", "claw_vel_mm_s", "claw_vel_sd_mm_s", "fraction", "fraction_sd"]
    ]
    with style():
        fig = new_figure(DOUBLE_COLUMN_IN, 3.0)
        gs = fig.add_gridspec(1, 4, width_ratios=[1, 1, 1, 1.5])
        axa = [fig.add_subplot(gs[0, k]) for k in (0, 1, 2)]  # own y-axes: see the docstring
        axb = fig.add_subplot(gs[0, 3])
        for k, (ax, f) in enumerate(zip(axa, chosen, strict=True)):
            g = table[(table["panel"] == f"a{k + 1}") & (table["kind"] == "data")]
            sd_g = g["claw_vel_sd_mm_s"].fillna(0)
            vlo = min(float(np.nanmin(g["claw_vel_mm_s"] - sd_g)), -threshold_mm_s)
            vhi = max(float(np.nanmax(g["claw_vel_mm_s"] + sd_g)), threshold_mm_s)
            ax.fill_between(g["phase"], g["claw_vel_mm_s"] - g["claw_vel_sd_mm_s"], g["claw_vel_mm_s"] + g["claw_vel_sd_mm_s"],
                            color=OKABE_ITO["sky"], alpha=0.35, lw=0, label="± sd")
            ax.plot(g["phase"], g["claw_vel_mm_s"], color=OKABE_ITO["blue"], label="Claw velocity")
            for j, sgn in enumerate((1.0, -1.0)):
                ax.axhline(sgn * threshold_mm_s, color=OKABE_ITO["vermillion"], ls="--", lw=0.9,
                           label=f"± {threshold_mm_s:g} mm/s threshold" if j == 0 else None)
            ax.set_xlim(0, 1)
            ax.set_xticks([0.0, 0.5, 1.0], ["0", "0.5", "1"])
            ax.set_ylim(vlo - 0.05 * (vhi - vlo), vhi + (0.75 if k == 0 else 0.1) * (vhi - vlo))  # room for the legend in a1
            ax.set_xlabel("Phase (cycles)")
            panel_tag(ax, f"a{k + 1}", f"{f:g} Hz")
        axa[0].set_ylabel("Claw velocity (mm/s)")
        axa[0].legend(loc="upper left", fontsize=7, handlelength=1.2)
        fit_lines = []
        for st in STATES:
            d = table[(table["panel"] == "b") & (table["kind"] == "data") & (table["state"] == st)]
            ft = table[(table["panel"] == "b") & (table["kind"] == "fit") & (table["state"] == st)]
            axb.errorbar(d["frequency_hz"], d["fraction"], yerr=d["fraction_sd"], fmt="o", ms=3, elinewidth=0.6,
                         color=STATE_COLOR[st], label=STATE_LABEL[st])
            fit_lines.append(axb.plot(ft["frequency_hz"], ft["fraction"], color=STATE_COLOR[st], lw=1.0)[0])
        tb = table[table["panel"] == "b"]
        low = float(np.nanmin(tb["fraction"] - tb["fraction_sd"].fillna(0.0)))
        axb.set_ylim(min(0.0, low - 0.03) if low < 0 else 0.0, FRACTION_AXIS_TOP)  # below 0 shown, not clipped
        axb.set_yticks(np.linspace(0.0, 1.0, 6))
        axb.set_xlim(0, float(np.ceil(ff.max() / 50.0) * 50.0))
        axb.set_xlabel("Drive frequency (Hz)")
        axb.set_ylabel("Time in state (fraction of frames)")
        handles, labels = axb.get_legend_handles_labels()
        handles.append(tuple(fit_lines))  # one "Fits" entry drawn in the three state colours
        labels.append("Fits (P_forward const.)")
        axb.legend(handles, labels, handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)},
                   loc="upper right", fontsize=7, handlelength=1.8,
                   title=constancy_text(constancy), title_fontsize=7)
        panel_tag(axb, "b", "claw states")
        return save_figure(fig, table, out_stem)
