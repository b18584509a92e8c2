"""What a dataset's trial table lets the workflow build (read by workflow/rules/common.smk).

Optional products have prerequisites in the trial table itself: the Fig. 8a model overlay
fits full-amplitude tunnel runs at several frequencies, the claw-state fit (Fig. 9) needs
several frequencies, the bench figure needs a driven bench trial. Planning them only when
the table allows them lets a valid dataset that lacks them (one frequency, free runs only,
a sweep without a bench test, ...) finish with everything else, instead of failing in the
job that cannot be done. Each product not planned gets a reason, printed by the workflow.
Trials excluded later for data quality are not foreseen here: the job that needs them
stops with a message naming the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

MIN_CLAW_FIT_FREQUENCIES: int = 3
"""The claw-state fit (P_stick = a exp(-b f) + c) needs trials at this many frequencies."""
OVERLAY_FIT_SETUP: tuple[str, float] = ("tunnel", 1.0)
"""The condition the Fig. 8a overlay is fitted to (setup, drive amplitude)."""
MIN_OVERLAY_FREQUENCIES: int = 4
"""Frequencies of the overlay's fit condition needed (three free parameters + 1)."""


@dataclass
class Plan:
    """Products the trial table allows: figure names, and whether the model overlay can be
    fitted; ``reasons`` says why each product left out is left out."""

    experiments: list[str]
    figures: list[str]
    overlay: bool
    reasons: dict[str, str] = field(default_factory=dict)


def _numbers(s: pd.Series) -> np.ndarray:
    return pd.to_numeric(s.astype(str).str.strip(), errors="coerce").to_numpy(float)


def plan_products(trials: pd.DataFrame) -> Plan:
    """The plan for a trial table (columns ``experiment, setup, frequency_hz, amplitude``
    as strings or numbers, one row per trial)."""
    t = trials.copy()
    for c in ("experiment", "setup"):
        t[c] = t[c].astype(str).str.strip() if c in t.columns else ""
    exp = sorted(set(t["experiment"]))
    f = _numbers(t["frequency_hz"]) if "frequency_hz" in t.columns else np.full(len(t), np.nan)
    a = _numbers(t["amplitude"]) if "amplitude" in t.columns else np.full(len(t), np.nan)
    reasons: dict[str, str] = {}
    figs = ["fig4", "fig10"]
    bench = (t["experiment"] == "transmission_bench").to_numpy()
    driven_bench = bool(np.any(bench & (a != 0)))  # NaN amplitude: not declared undriven
    if bench.any() and not driven_bench:
        reasons["fig6"] = "every transmission_bench trial has drive amplitude 0 in trials.csv"
    if driven_bench:
        figs.append("fig6")
    if "transmission_sweep" in exp:
        figs.append("fig13")
    loco = (t["experiment"] == "locomotion").to_numpy()
    overlay = False
    if loco.any():
        figs += ["fig7", "fig8"]
        free = loco & (t["setup"] == "free").to_numpy()
        sel = free if free.any() else loco  # the claws stage fits free runs when there are any
        n_claw = int(np.unique(f[sel & np.isfinite(f)]).size)
        claws_ok = n_claw >= MIN_CLAW_FIT_FREQUENCIES
        if claws_ok:
            figs.append("fig9")
        else:
            reasons["fig9"] = (f"the claw-state fit needs locomotion trials at >= "
                               f"{MIN_CLAW_FIT_FREQUENCIES} frequencies"
                               f"{' (free runs)' if free.any() else ''}, found {n_claw}")
        setup, amp = OVERLAY_FIT_SETUP
        fit = loco & (t["setup"] == setup).to_numpy() & np.isclose(a, amp)
        n_fit = int(np.unique(f[fit & np.isfinite(f)]).size)
        missing = []
        if not driven_bench:
            missing.append("a driven transmission_bench trial (the effective link length)")
        if n_fit < MIN_OVERLAY_FREQUENCIES:
            missing.append(f"{setup} runs at drive amplitude {amp:g} at >= "
                           f"{MIN_OVERLAY_FREQUENCIES} frequencies (found {n_fit})")
        if not claws_ok:
            missing.append("the claw-state fit (see fig9)")
        overlay = not missing
        if missing:
            reasons["model overlay"] = "needs " + "; ".join(missing)
    if {"claw_drag", "claw_self_pull", "stopping"} <= set(exp):
        figs.append("friction")
    figs = sorted(figs, key=lambda n: (len(n), n))
    return Plan(experiments=exp, figures=figs, overlay=overlay, reasons=reasons)
