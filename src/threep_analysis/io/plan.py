"""What a dataset's trial table lets the workflow build (read by workflow/rules/common.smk).

Optional products have prerequisites in the trial table itself: the Fig. 8a model overlay
fits full-amplitude tunnel runs at several frequencies, the claw-state fit (Fig. 9) needs
several frequencies, the bench figure needs a driven bench trial. Planning them only when
the table allows them lets a valid dataset that lacks them (one frequency, free runs only,
a sweep without a bench test, ...) finish with everything else, instead of failing in the
job that cannot be done. Each product not planned gets a reason, printed by the workflow
(also when the experiment it needs is absent altogether).

What is decided here is only what the trial table shows (experiments, setups,
frequencies, amplitudes). Whether a trial is *usable* (enough cycles tracked, a stop that
is a stop, ...) is known only after the measurement stages, so the jobs that draw, fit or
diagnose from them decide that themselves and degrade instead of failing: a planned
figure whose data turn out unusable is a "not drawn: reason" placeholder listed in
``figures/skipped.json``; an overlay that cannot be fitted writes ``params.json`` with
status ``not_fitted``; a gap diagnosis without enough usable trials writes
``gap/report.json`` with status ``not_diagnosed`` (docs/data-format.md, "Partial
datasets").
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


FRICTION_FIGURE_EXPERIMENTS: tuple[str, ...] = ("claw_drag", "claw_self_pull", "stopping")
"""The friction figure's three panels: drag trace, self-pull trace, a stopping fit."""
NO_LOCOMOTION_PRODUCTS: str = "fig7, fig8, fig9, model overlay, viewer, gap diagnosis"
"""The products a dataset without locomotion trials leaves out (one reason for all)."""
NO_CLAW_PRODUCTS: str = "fig9, model overlay, gap diagnosis"
"""The products locomotion without claw tracks leaves out (one reason for all)."""


@dataclass
class Plan:
    """Products the trial table allows: figure names, whether the model overlay can be
    fitted and whether the gap diagnosis is run; ``reasons`` says why each product left
    out is left out."""

    experiments: list[str]
    figures: list[str]
    overlay: bool
    reasons: dict[str, str] = field(default_factory=dict)
    gap: bool = False


def claw_tracks(meta: object) -> bool:
    """Whether dataset.yaml (``meta``, parsed) names claw points for locomotion (both claw
    roles of ``points.locomotion``; the validator refuses one without the other)."""
    pm = (meta.get("points") or {}).get("locomotion") if isinstance(meta, dict) else None
    return isinstance(pm, dict) and "claw_front" in pm and "claw_rear" in pm


def _numbers(s: pd.Series) -> np.ndarray:
    return pd.to_numeric(s.astype(str).str.strip(), errors="coerce").to_numpy(float)


def plan_products(trials: pd.DataFrame, claws: bool = True) -> Plan:
    """The plan for a trial table (columns ``experiment, setup, frequency_hz, amplitude``
    as strings or numbers, one row per trial); ``claws``: whether the locomotion trials
    have claw tracks (:func:`claw_tracks`; without them the claw-state fit and what needs
    it, and the gap diagnosis, are left out)."""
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
    if not bench.any():
        reasons["fig6"] = "no transmission_bench trial in trials.csv"
    if driven_bench:
        figs.append("fig6")
    if "transmission_sweep" in exp:
        figs.append("fig13")
    else:
        reasons["fig13"] = "no transmission_sweep trial in trials.csv"
    loco = (t["experiment"] == "locomotion").to_numpy()
    overlay = False
    if not loco.any():
        reasons[NO_LOCOMOTION_PRODUCTS] = "no locomotion trial in trials.csv"
    if loco.any():
        figs += ["fig7", "fig8"]
        free = loco & (t["setup"] == "free").to_numpy()
        sel = free if free.any() else loco  # the claws stage fits free runs when there are any
        n_claw = int(np.unique(f[sel & np.isfinite(f)]).size)
        claws_ok = claws and n_claw >= MIN_CLAW_FIT_FREQUENCIES
        if claws_ok:
            figs.append("fig9")
        elif not claws:
            reasons[NO_CLAW_PRODUCTS] = ("no claw tracks: dataset.yaml points.locomotion "
                                         "names no claw_front / claw_rear (body speeds only)")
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
        if missing and claws:
            reasons["model overlay"] = "needs " + "; ".join(missing)
    missing_fr = [e for e in FRICTION_FIGURE_EXPERIMENTS if e not in exp]
    if not missing_fr:
        figs.append("friction")
    else:
        reasons["friction"] = ("the friction figure needs " + ", ".join(FRICTION_FIGURE_EXPERIMENTS)
                               + " trials; trials.csv has no " + ", no ".join(missing_fr))
    if ("claw_self_pull" in exp) != ("stopping" in exp):
        lacking = "stopping" if "stopping" not in exp else "claw_self_pull"
        reasons["force ratio mu+/mu-"] = ("needs claw_self_pull (mu+) and stopping (mu-) "
                                          f"trials; trials.csv has no {lacking} trial")
    figs = sorted(figs, key=lambda n: (len(n), n))
    return Plan(experiments=exp, figures=figs, overlay=overlay, reasons=reasons,
                gap=bool(loco.any()) and claws)
