"""``threep gap diagnose``: where the sim-to-real gap lies, which candidate effect explains
it, and how much of the held-out gap it closes. Reads only measured outputs
(``results/<dataset>/``) and the raw dataset's geometry; writes ``gap/report.json`` and
figures (residual map, before/after overlays, candidate ranking).
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.atomic import write_csv, write_json
from threep_analysis.gap import sim
from threep_analysis.gap import stats as gst
from threep_analysis.gap.effects import (
    LOCOMOTION_EFFECTS,
    TOLERANCE_REL,
    TRANSMISSION_EFFECTS,
    LocomotionModel,
    TransmissionModel,
)
from threep_analysis.gap.observables import (
    NotDiagnosable,
    Observations,
    fold_waveform,
    load_observations,
)
from threep_analysis.gap.split import Split, make_split
from threep_analysis.model.params import TwoAnchorParams
from threep_analysis.model.two_anchor import velocity_trace

PathLike = str | os.PathLike
ALPHA: float = 0.05
"""Level of the absolute test: a model is rejected when its Monte Carlo p <= ALPHA (with
19 replicates the smallest possible p is exactly 0.05)."""
MIN_REL_IMPROVEMENT: float = 0.10
"""Forward selection adds an effect only if it lowers the held-out statistic T by >= 10 %
and its chi-square (``statistic()["chi2"]``, the sum of squared standardized residuals)
by more than ``MIN_CHI2_GAIN``."""
MIN_CHI2_GAIN: float = 4.0
"""Absolute part of the selection rule, on the chi-square scale (about two standard
deviations of a chi-square difference). The locomotion T is that sum; the transmission T
is a mean per observable, so its chi-square is used (before 2026-12-14 the 4 was applied
to the transmission mean, which is O(1): an effect that took T from 2.4 to 0.02 was
rejected as too small)."""
MIN_SETUP_CONTRAST: float = 0.005
"""wall_contact evidence needs tunnel runs >= 0.5 % slower than free runs (CI)."""
MIN_STOCHASTIC_REL_SD: float = 0.005
"""claw_slip evidence: trial-to-trial relative sd of free-run mean speed at high frequency
above 0.5 % (lower 95 % bound), i.e. far above the tracking error of a multi-cycle mean:
stochastic slip. (wall contact is stochastic too but acts in tunnel runs only.)"""
SLIP_P_RANGE: tuple[float, float] = (0.1, 0.9)
"""claw_slip evidence: the trial scatter is pooled over the conditions whose measured
per-stroke slip probability is in this range (stroke outcomes uncertain), when there are
>= 3 such free-run conditions; otherwise over the upper third of frequencies."""
MIN_DRAG_SLOPE_PER_100MM_S: float = 0.015
"""velocity_drag evidence: stopping deceleration rising with the initial speed by more
than 1.5 % per 100 mm/s (and z > 3)."""
MIN_VERTICAL_EXCESS: float = 0.2
"""body_resonance evidence: vertical sd at the fitted mode >= 20 % above its median."""
STRONG_EVIDENCE_Z: float = 6.0
"""An effect whose independent observable is itself a strong gap of the sim, one that
nothing else the sim does can produce, is reported even when its fitted speed change is
below ``MIN_EFFECT_SIZE``: a vertical-sd peak this far above its trend (robust z; the z
scale includes the trial-to-trial error; the sim has no vertical degree of freedom:
``body_resonance``), or a stopping deceleration rising with speed at this z (the sim's
chassis resistance is Coulomb, speed-independent: ``velocity_drag``, not when
``claw_slip`` is selected, see ``CONFOUNDED_EVIDENCE``). Below this z (but above the
gate's 3) the effect still needs the speeds."""


# --------------------------------------------------------------------------------------
# independent evidence


def _evidence(obs: Observations, name: str, base: LocomotionModel | None, fitted: dict) -> dict:
    """Independent observable that should agree with an effect; ``supports`` True/False/None
    (None: the dataset lacks the observable)."""
    rng = np.random.default_rng(1)
    lo = obs.loco
    if name == "wall_contact":
        full = lo[np.isclose(lo["amplitude"], lo["amplitude"].max())]
        missing = sorted({"tunnel", "free"} - set(full["setup"]))
        if missing:
            return {"observable": "tunnel-vs-free speed", "supports": None,
                    "detail": f"dataset has no {' or '.join(missing)} runs at its largest "
                              "drive amplitude to compare with"}
        c = sim.condition_means(full)
        pv = c.pivot_table(index="frequency_hz", columns="setup", values="mean").dropna()
        ratio = (pv["tunnel"] / pv["free"]).to_numpy()
        bs = [np.mean(rng.choice(ratio, ratio.size)) for _ in range(500)]
        ci = [float(np.percentile(bs, 2.5)), float(np.percentile(bs, 97.5))]
        # supports: tunnel runs slower (CI below the contrast floor); contradicts: tunnel
        # runs not slower (CI, or the estimate itself, at or above the floor); otherwise
        # inconclusive (None): with stochastic slip the trial scatter can hide a few-% wall
        # loss, which is not evidence against it
        thr = 1.0 - MIN_SETUP_CONTRAST
        est = float(np.mean(ratio))
        sup = True if ci[1] < thr else (False if ci[0] > thr or est >= thr else None)
        return {"observable": "tunnel-vs-free speed ratio (full amplitude, matched frequencies)",
                "value": est, "ci95": ci, "supports": sup, "gate": True}
    if name == "claw_slip":
        # stochastic slip makes trial means scatter, more so at high frequency; the
        # deterministic sim (and measurement noise of a multi-cycle mean) does not
        c = sim.condition_means(lo)
        c = c[(c["n"] >= 2) & (c["mean"] > 0)]
        free = c[c["setup"] == "free"] if (c["setup"] == "free").any() else c
        fs = np.unique(free["frequency_hz"])
        out = {"observable": "trial-to-trial relative sd of mean speed, free runs if any, at the "
               "frequencies where the measured claw states (claws/fractions.csv) give a per-stroke "
               "slip probability in SLIP_P_RANGE, else the upper third of frequencies "
               "(locomotion/trials.csv); a deterministic gait (and the tracking error of a "
               "multi-cycle mean, ~1e-4) gives far less", "supports": None}
        if fs.size >= 3:
            from scipy.stats import f as f_dist

            rel2 = ((free["sd"] / free["mean"]) ** 2).to_numpy(float)
            dof = (free["n"] - 1).to_numpy(float)
            f = free["frequency_hz"].to_numpy(float)
            hi_m, lo_m = f >= np.quantile(fs, 2 / 3), f <= np.quantile(fs, 1 / 3)
            band = "upper third of frequencies"
            ps = free["claw_p_slip"].to_numpy(float) if "claw_p_slip" in free else np.full(f.size, np.nan)
            mid = np.isfinite(ps) & (ps >= SLIP_P_RANGE[0]) & (ps <= SLIP_P_RANGE[1])
            if np.count_nonzero(mid) >= 3 and np.count_nonzero(lo_m & ~mid) >= 1:
                # where the measured claw states say a stroke's outcome is uncertain: a
                # mean over many strokes scatters most there (binomial in the slip count);
                # where nearly every stroke slips (or none does) the gait is regular again
                hi_m, lo_m = mid, lo_m & ~mid
                band = (f"frequencies where the measured per-stroke slip probability is in "
                        f"[{SLIP_P_RANGE[0]:g}, {SLIP_P_RANGE[1]:g}]")
            v_hi = float(np.sum(rel2[hi_m] * dof[hi_m]) / np.sum(dof[hi_m]))
            v_lo = float(np.sum(rel2[lo_m] * dof[lo_m]) / np.sum(dof[lo_m]))
            d_hi, d_lo = float(np.sum(dof[hi_m])), float(np.sum(dof[lo_m]))
            ratio = v_hi / max(v_lo, 1e-18)
            lower = ratio / float(f_dist.ppf(0.975, d_hi, d_lo))
            from scipy.stats import chi2

            sd_lo95 = float(np.sqrt(v_hi * d_hi / chi2.ppf(0.975, d_hi)))
            out.update({"value": float(np.sqrt(v_hi)), "ci95_lower": sd_lo95,
                        "ratio_high_to_low_f": float(np.sqrt(ratio)),
                        "ratio_ci95_lower": float(np.sqrt(lower)),
                        "method": f"pooled relative variance of trial means, {band} (reference: "
                                  "lower third of frequencies outside it); lower 95 % bound by "
                                  "chi-square",
                        "supports": bool(sd_lo95 > MIN_STOCHASTIC_REL_SD), "gate": True})
        if "claw_slip" in fitted and obs.claws is not None and not obs.claws.empty:
            sc = fitted["claw_slip"]["slip_probability_scale"]
            out["slip_probability_scale"] = {
                "observable": "claws/fractions.csv per-stroke slip probability p_backward / "
                              "(p_stick + p_backward), the candidate's input: fitted scale s "
                              "(1 = the speeds agree with the measured claw states)",
                "value": float(sc), "agrees": bool(0.5 <= sc <= 2.0)}
            if out.get("supports") is True and not (0.5 <= sc <= 2.0):
                out["supports"] = False
                out["detail"] = "fitted slip probability disagrees with the measured claw states"
        if obs.claws is not None and not obs.claws.empty and base is not None:
            cl = obs.claws
            fc = np.unique(cl["frequency_hz"])
            hi = cl[cl["frequency_hz"] >= np.quantile(fc, 2 / 3)]
            pred = _sim_claw_backward(base, obs, np.unique(hi["frequency_hz"]), hi["setup"].iloc[0])
            ex = hi["p_backward"].to_numpy(float) - hi["frequency_hz"].map(pred).to_numpy(float)
            out["claw_backward_excess_over_sim"] = {
                "observable": "claws/fractions.csv p_backward minus the recalibrated sim's "
                              "backward-slip fraction, upper third of frequencies",
                "value": float(np.mean(ex))}
        return out
    if name == "body_resonance":
        pk = _vertical_peak(obs)
        if pk is None:
            return {"observable": "vertical oscillation sd", "supports": None}
        return {"observable": "locomotion/trials.csv vertical_sd_mm at full drive amplitude: "
                "peak above a robust linear trend in f (robust z and relative excess); the "
                "candidate's speed loss is driven by this measured excess",
                "frequency_hz": pk["frequency_hz"], "value": pk["z"],
                "relative_excess": pk["relative_excess"],
                "supports": bool(pk["z"] > 3.0 and pk["relative_excess"] > MIN_VERTICAL_EXCESS),
                "gate": True}
    if name == "velocity_drag":
        st = obs.stopping
        if st is None or len(st) < 2 or np.ptp(st["v0_mm_s"]) < 50:
            return {"observable": "stopping deceleration vs initial speed", "supports": None,
                    "detail": "no stopping tests at different speeds"}
        x = st["v0_mm_s"].to_numpy(float) / 100.0
        y = st["decel_mm_s2"].to_numpy(float)
        se = np.maximum(st["se_decel_mm_s2"].to_numpy(float), 1e-6)
        w = 1 / se**2
        xm = np.sum(w * x) / np.sum(w)
        slope = float(np.sum(w * (x - xm) * y) / np.sum(w * (x - xm) ** 2))
        se_s = float(1 / np.sqrt(np.sum(w * (x - xm) ** 2)))
        rel = slope / float(np.sum(w * y) / np.sum(w))
        return {"observable": "friction/stopping.csv deceleration vs initial speed (weighted LS "
                "slope, relative per 100 mm/s)", "value": rel, "z": slope / se_s,
                "supports": bool(rel > MIN_DRAG_SLOPE_PER_100MM_S and slope / se_s > 3.0), "gate": True}
    if name == "transmission_compliance":
        return {"observable": "transmission bench output vs eq. 3 (rigid link)",
                "supports": obs.bench is not None and not obs.bench.empty}
    if name == "amplitude_rolloff":
        s = obs.sweep
        if s is None or len(s) < 4:
            return {"observable": "sweep amplitude vs frequency", "supports": None}
        # the rigid link's output amplitude is flat in f; a second-order actuator makes it
        # fall above its corner, or rise towards a resonant peak below it (zeta < 0.71),
        # or both within the sweep: the largest relative departure from the lower third's
        # level counts, beyond 1 % and beyond 3 x the sweep's point-to-point noise
        o = np.argsort(s["frequency_hz"].to_numpy(float))
        f, a = s["frequency_hz"].to_numpy(float)[o], s["amplitude_mm"].to_numpy(float)[o]
        low = f <= np.quantile(f, 1 / 3)
        lo_ = a[low].mean()
        dev = a[~low] / lo_ - 1.0
        k = int(np.argmax(np.abs(dev)))
        d2 = np.diff(a, 2)  # second differences: a smooth response cancels, noise does not
        noise = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0) / lo_)
        rel = float(dev[k])
        return {"observable": "sweep amplitude: largest relative departure from the lower "
                "third of frequencies (the rigid link predicts 0)",
                "value": rel, "frequency_hz": float(f[~low][k]), "noise_rel": noise,
                "supports": bool(abs(rel) > max(0.01, 3.0 * noise)), "gate": True}
    return {"observable": None, "supports": None, "detail": "no independent observable"}


def _vertical_peak(obs: Observations) -> dict | None:
    """Peak of the full-amplitude condition-mean vertical sd (setups averaged) above a
    robust (biweight) linear trend in f: frequency (Hz, the body-mode estimate), z and
    relative excess. The z scale is the larger of the residuals' MAD and the trial-to-trial
    standard error of a frequency's mean (pooled within-condition sd), so measurement noise
    of a few trials is never a peak. None without vertical data or with < 4 frequencies."""
    lo = obs.loco
    v = lo[np.isfinite(lo["vertical_sd_mm"])]
    if v.empty:
        return None
    v = v[np.isclose(v["amplitude"], v["amplitude"].max())]
    c = v.groupby("frequency_hz")["vertical_sd_mm"].mean()
    if c.size < 4:
        return None
    # trial-to-trial scale of a frequency's mean: pooled within-condition sd / sqrt(n per f)
    g = v.groupby(["setup", "frequency_hz"])["vertical_sd_mm"]
    var, dof = g.var(ddof=1), g.count() - 1
    ok = dof > 0
    pooled = float(np.sqrt(np.sum(var[ok] * dof[ok]) / np.sum(dof[ok]))) if ok.any() else 0.0
    se_f = pooled / np.sqrt(max(float(v.groupby("frequency_hz").size().median()), 1.0))
    f, y = c.index.to_numpy(float), c.to_numpy(float)
    w = np.ones_like(y)
    for _ in range(5):
        coef = np.polynomial.polynomial.polyfit(f, y, 1, w=np.sqrt(w))
        r = y - np.polynomial.polynomial.polyval(f, coef)
        sc = max(1.4826 * np.median(np.abs(r - np.median(r))), se_f) + 1e-9
        u = r / (4.685 * sc)
        w = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0) + 1e-6
    trend = np.polynomial.polynomial.polyval(f, coef)
    k = int(np.argmax(r / sc))
    return {"frequency_hz": float(f[k]), "z": float(r[k] / sc),
            "relative_excess": float(r[k] / max(trend[k], 1e-9))}


def _sim_claw_backward(model: LocomotionModel, obs: Observations, freqs: np.ndarray,
                       setup: str) -> dict[float, float]:
    """Backward-slip fraction (both claws pooled, ground velocity < -35 mm/s) of the
    recalibrated deterministic sim at full amplitude."""
    ls = model.state()
    out = {}
    for f in freqs:
        A = float(sim.claw_amplitude_mm(obs.geometry, model.ts, np.array([1.0]), np.array([f]))[0])
        p = TwoAnchorParams(amplitude_mm=A, a_plus_mm_s2=ls.a_plus_mm_s2, gamma=ls.gamma)
        tr = velocity_trace(p, float(f), n_cycles=2, n_warmup=30, samples_per_cycle=200)
        th = 2 * np.pi * tr["cycle_phase"].to_numpy()
        v = tr["speed_mm_s"].to_numpy()
        aw = A * 2 * np.pi * f
        c1, c2 = v - aw * np.sin(th), v + aw * np.sin(th)
        out[float(f)] = float(np.mean(np.concatenate([c1, c2]) < -obs.claw_threshold_mm_s))
    return out


# --------------------------------------------------------------------------------------
# where


def _where(obs: Observations, lm: LocomotionModel, tm: TransmissionModel | None) -> dict:
    """Residuals of the recalibrated sim for every observable, with uncertainty, and the
    significant conditions / bands / phases (|z| > 1.96 where z = residual / sqrt(se^2 +
    (tol * prediction)^2))."""
    out: dict = {}
    cond, sp, rows = _speed_where(obs, lm)
    out["speed_vs_frequency"] = {"observable": "locomotion/trials.csv mean_speed_mm_s (condition means)",
                                 "conditions": sp, "residuals": cond.to_dict("records")}
    # vertical oscillation: the sim has no vertical mode; reference = linear trend in f
    v = obs.loco[np.isfinite(obs.loco["vertical_sd_mm"])]
    if not v.empty:
        vc = sim.condition_means(v, "vertical_sd_mm")
        vc = vc[np.isclose(vc["amplitude"], vc["amplitude"].max())].groupby("frequency_hz").agg(
            mean=("mean", "mean"), sd=("sd", "mean"), n=("n", "sum")).reset_index()
        f = vc["frequency_hz"].to_numpy(float)
        coef = np.polynomial.polynomial.polyfit(f, vc["mean"], 1)
        res = vc["mean"] - np.polynomial.polynomial.polyval(f, coef)
        mad = np.median(np.abs(res - np.median(res))) * 1.4826 + 1e-12
        zz = (res / mad).to_numpy()
        out["vertical_oscillation"] = {
            "observable": "locomotion/trials.csv vertical_sd_mm vs a linear trend in f (the sim has "
                          "no vertical mode); robust z", "bands_hz": gst.significant_bands(f, zz, 3.0),
            "peak_frequency_hz": float(f[int(np.argmax(zz))])}
        rows += [{"observable": "vertical sd", "frequency_hz": ff, "z": x} for ff, x in zip(f, zz, strict=True)]
    # claw fractions
    if obs.claws is not None and not obs.claws.empty:
        c = obs.claws.groupby("frequency_hz")["p_backward"].agg(["mean", "std", "count"]).reset_index()
        pred = _sim_claw_backward(lm, obs, c["frequency_hz"].to_numpy(float), obs.claws["setup"].iloc[0])
        pr = c["frequency_hz"].map(pred).to_numpy(float)
        se_c = np.nan_to_num(c["std"].to_numpy(float), nan=0.02) / np.sqrt(c["count"]) + 0.01
        zc = (c["mean"].to_numpy(float) - pr) / se_c
        out["claw_backward_fraction"] = {
            "observable": "claws/fractions.csv p_backward vs the sim's backward-slip fraction "
                          f"({obs.claw_threshold_mm_s:g} mm/s threshold, as the claw states)",
            "bands_hz": gst.significant_bands(c["frequency_hz"], zc),
            "residuals": [{"frequency_hz": float(a), "measured": float(b), "sim": float(d)}
                          for a, b, d in zip(c["frequency_hz"], c["mean"], pr, strict=True)]}
        rows += [{"observable": "claw p_backward", "frequency_hz": ff, "z": x}
                 for ff, x in zip(c["frequency_hz"], zc, strict=True)]
    # waveform
    if obs.waveform is not None and not obs.waveform.empty:
        wf = obs.waveform.merge(obs.loco[["trial", "setup", "amplitude", "frequency_hz"]], on="trial")
        wf = wf[np.isclose(wf["amplitude"], wf["amplitude"].max())]
        wcols = [c for c in wf.columns if c.startswith("w") and c[1:].isdigit()]
        ls = lm.state()
        sig_phase = np.zeros(len(wcols))
        zmax = []
        for f, g in wf.groupby("frequency_hz", sort=True):
            A = float(sim.claw_amplitude_mm(obs.geometry, lm.ts, np.array([1.0]), np.array([f]))[0])
            tr = velocity_trace(TwoAnchorParams(amplitude_mm=A, a_plus_mm_s2=ls.a_plus_mm_s2,
                                                gamma=ls.gamma), float(f), n_cycles=2, n_warmup=30,
                                samples_per_cycle=400)
            ws = fold_waveform(tr["time_s"].to_numpy(), tr["speed_mm_s"].to_numpy(), float(f), len(wcols))
            m = g[wcols].to_numpy(float)
            with warnings.catch_warnings():  # all-NaN / single-trial bins give NaN, handled below
                warnings.simplefilter("ignore", RuntimeWarning)
                mu = np.nanmean(m, axis=0)
                sd = np.nanstd(m, axis=0, ddof=1) if len(m) > 1 else np.full(len(wcols), 0.05)
            zz = (mu - ws) / np.sqrt((np.nan_to_num(sd, nan=0.05) / np.sqrt(len(m))) ** 2 + 0.1**2)
            sig_phase += np.abs(zz) > 1.96
            zmax.append(float(np.nanmax(np.abs(zz))))
            rows.append({"observable": "waveform (max over phase)", "frequency_hz": f,
                         "z": float(np.nanmax(np.abs(zz)))})
        n_f = wf["frequency_hz"].nunique()
        phases = [[i / len(wcols), (i + 1) / len(wcols)] for i in range(len(wcols)) if sig_phase[i] > n_f / 3]
        out["velocity_waveform"] = {
            "observable": "locomotion/kinematics.parquet body_vel_kf_mm_s folded on the stroke phase "
                          "(normalized by the trial mean, aligned to |sin|; tolerance 0.1 of the mean)",
            "gait_phases_significant": phases,
            "note": "stroke phase 0 = minimum of the |sin| reference (claw reversal)"}
    if tm is not None:
        out["transmission"], tr_rows = _transmission_where(obs, tm)
        rows += tr_rows
    out["_map"] = rows
    return out


def _speed_where(obs: Observations, lm: LocomotionModel) -> tuple[pd.DataFrame, list[dict], list[dict]]:
    """Condition-mean speed residuals of a fitted locomotion model at every condition
    (train and held-out): z = residual / sqrt(se^2 + (tol * prediction)^2), se from the
    fitted trial-noise model and, for a claw-slip model, the sampling error of its measured
    slip-probability inputs (``LocomotionModel.input_sd``; 0 otherwise). Returns the
    condition table (with ``pred, resid, se, z``), per setup and amplitude the significant
    bands (|z| > 1.96) and the residual-map rows."""
    tol = lm.tolerance_rel
    cond = sim.condition_means(obs.loco)
    p = lm.predict_conditions(cond, obs.geometry)
    s0, r = lm.noise_
    se = np.sqrt((s0**2 + (r * p) ** 2) / cond["n"].to_numpy(float) + lm.input_sd(cond, obs.geometry) ** 2)
    z = (cond["mean"].to_numpy(float) - p) / np.sqrt(se**2 + (tol * p) ** 2)
    cond = cond.assign(pred=p, resid=cond["mean"] - p, se=se, z=z)
    sp, rows = [], []
    for (setup, amp), g in cond.groupby(["setup", "amplitude"], sort=True):
        bands = gst.significant_bands(g["frequency_hz"], g["z"])
        sp.append({"setup": setup, "amplitude": float(amp), "bands_hz": bands,
                   "max_abs_resid_mm_s": float(np.max(np.abs(g["resid"])))})
        rows += [{"observable": f"speed {setup} a={amp:g}", "frequency_hz": f, "z": zz}
                 for f, zz in zip(g["frequency_hz"], g["z"], strict=True)]
    return cond, sp, rows


def _transmission_where(obs: Observations, tm: TransmissionModel,
                        against: tuple[str, str] = ("eq. 3 (rigid link)", "the rigid link (flat)"),
                        ) -> tuple[dict, list[dict]]:
    """Residuals of a fitted transmission model: bench output by input quintile (and
    whether its RMSE exceeds 1.96 noise sd), sweep amplitude bands (|z| > 1.96).
    ``against`` names the model in the bench and sweep observables' labels."""
    tr_out: dict = {}
    rows: list[dict] = []
    if obs.bench is not None and not obs.bench.empty:
        bp, _ = tm.predict(obs)
        res = obs.bench["output_mm"].to_numpy(float) - bp
        sb, _ = tm._sig()
        bins = pd.qcut(obs.bench["input_mm"], 5, duplicates="drop")
        g = pd.DataFrame({"res": res, "b": bins}).groupby("b", observed=True)["res"].mean()
        tr_out["bench_output"] = {
            "observable": f"transmission/bench.csv output_mm vs {against[0]}",
            "rmse_mm": float(np.sqrt(np.mean(res**2))),
            "significant": bool(np.sqrt(np.mean(res**2)) > 1.96 * sb),
            "mean_residual_by_input_quintile_mm": [float(x) for x in g.to_numpy()]}
    if obs.sweep is not None and not obs.sweep.empty:
        _, spp = tm.predict(obs)
        res = obs.sweep["amplitude_mm"].to_numpy(float) - spp
        _, ss = tm._sig()
        zz = res / ss
        tr_out["sweep_amplitude"] = {
            "observable": f"transmission/sweep.csv amplitude_mm vs {against[1]}",
            "bands_hz": gst.significant_bands(obs.sweep["frequency_hz"], zz),
            "max_abs_resid_mm": float(np.max(np.abs(res)))}
        rows += [{"observable": "sweep amplitude", "frequency_hz": ff, "z": x}
                 for ff, x in zip(obs.sweep["frequency_hz"], zz, strict=True)]
    return tr_out, rows


# --------------------------------------------------------------------------------------
# which


def _select(subsystem: str, candidates: tuple[str, ...], split: Split, fit_fn, test_fn,
            evidence_fn) -> dict:
    """Fit the baseline and each candidate on train, score on held-out, test; forward
    selection until the absolute test passes or nothing more helps (with evidence gate)."""
    base = fit_fn(())
    st0 = base.statistic(split.heldout)
    test0 = test_fn(base)
    per = {}
    fitted_models = {(): base}
    for name in candidates:
        m = fit_fn((name,))
        fitted_models[(name,)] = m
        ev = evidence_fn(name, base, m.params_)
        per[name] = {"heldout_score": m.score(split.heldout), "heldout": m.statistic(split.heldout),
                     "params": m.params_, "evidence": ev}
    steps = []
    chosen: tuple[str, ...] = ()
    cur, cur_stat, cur_test = base, st0, test0
    supported = {n for n in candidates if per[n]["evidence"].get("supports") is True}
    while True:
        failing = cur_test["p_value"] <= ALPHA
        best = None
        for name in candidates:
            if name in chosen or (per[name]["evidence"].get("gate") and per[name]["evidence"].get("supports") is False):
                continue
            if not failing and (name not in supported
                                or any(c in chosen for c in CONFOUNDED_EVIDENCE.get(name, ()))):
                continue
            key = chosen + (name,)
            m = fitted_models.get(key) or fit_fn(key, cur)
            fitted_models[key] = m
            s = m.statistic(split.heldout)
            if best is None or s["T"] < best[1]["T"]:
                best = (name, s, m)
        if best is None:
            break
        name, s, m = best
        gain = cur_stat["T"] - s["T"]
        alone = (name not in supported
                 or any(c in chosen for c in CONFOUNDED_EVIDENCE.get(name, ())))
        need = UNSUPPORTED_GAIN_SD * float(cur_test.get("replicate_sd", 0.0)) if alone else 0.0
        enough = (cur_stat["chi2"] - s["chi2"] > MIN_CHI2_GAIN
                  and gain >= MIN_REL_IMPROVEMENT * cur_stat["T"])
        if not (enough and gain > need):
            why = "held-out improvement too small"
            if enough:  # large enough with support, not without
                why += (f" (no independent support: needs > {need:.1f}, "
                        f"{UNSUPPORTED_GAIN_SD:g} sd of the current model's replicate T)")
            steps.append({"tried": name, "heldout_T": s["T"], "accepted": False, "reason": why})
            break
        chosen = chosen + (name,)
        before = cur_stat
        cur, cur_stat = m, s
        cur_test = test_fn(m)
        steps.append({"added": name, "heldout_T": s["T"], "p_value": cur_test["p_value"],
                      "accepted": True, **_heldout_change(before, s)})
    zero_cost: list[str] = []  # reported on their own observable, not part of the final model
    # an effect whose independent observable contradicts the sim (the sim predicts none of
    # it: equal tunnel/free speeds, no trial scatter, speed-independent stopping
    # deceleration, no vertical peak, flat sweep) is added when the held-out speeds do not
    # contradict it (its chi-square rises by at most 10 % + 4): the gap is then located in that
    # observable, not in the speeds
    for name in candidates:
        ev = per[name]["evidence"]
        if name in chosen or not (ev.get("gate") and ev.get("supports") is True):
            continue
        conf = [c for c in CONFOUNDED_EVIDENCE.get(name, ()) if c in chosen]
        if conf:
            steps.append({"tried": name, "accepted": False,
                          "reason": f"its observable ({ev.get('observable')}) is also explained by "
                                    f"the selected {', '.join(conf)}; not added on it alone"})
            continue
        key = chosen + (name,)
        m = fitted_models.get(key) or fit_fn(key, cur)
        fitted_models[key] = m
        s = m.statistic(split.heldout)
        change = _effect_size(m, name, split)
        own_gap = _gap_in_own_observable(name, ev)
        fits_speeds = s["chi2"] <= 1.1 * cur_stat["chi2"] + MIN_CHI2_GAIN
        own = (f"gap in its own observable: {ev.get('observable')} (z >= {STRONG_EVIDENCE_Z:g}); "
               if own_gap else "")
        if own_gap and not fits_speeds:  # the effect is there, its fitted speed cost is not
            zero_cost.append(name)
            steps.append({"added": name, "heldout_T": cur_stat["T"], "p_value": cur_test["p_value"],
                          "accepted": True, **_heldout_change(cur_stat, cur_stat),
                          "reason": own + "its fitted speed cost is contradicted "
                          f"by the held-out speeds (T {s['T']:.1f} vs {cur_stat['T']:.1f}): "
                          "reported with zero speed cost"})
        elif not own_gap and change is not None and change < MIN_EFFECT_SIZE:
            steps.append({"tried": name, "heldout_T": s["T"], "accepted": False,
                          "reason": f"supported by its observable but the fitted effect changes "
                                    f"the predicted speeds by only {100 * change:.2f} %"})
        elif fits_speeds:
            chosen = key
            before = cur_stat
            cur, cur_stat = m, s
            cur_test = test_fn(m)
            steps.append({"added": name, "heldout_T": s["T"], "p_value": cur_test["p_value"],
                          "accepted": True, **_heldout_change(before, s), "reason": (
                              own + f"fitted speed change {100 * (change or 0.0):.2f} %" if own_gap
                              else f"independent observable: {ev.get('observable')}")})
        else:
            steps.append({"tried": name, "heldout_T": s["T"], "accepted": False,
                          "reason": "supported by its observable but contradicted by held-out speeds"})
    for name in candidates:  # per-candidate absolute tests
        per[name]["test"] = test_fn(fitted_models[(name,)]) if (name,) != chosen else cur_test
    named = list(chosen) + zero_cost
    attribution = {}
    for name in named:
        step = next(st for st in steps if st.get("added") == name)
        sup = per[name]["evidence"].get("supports")
        attribution[name] = {
            "own_evidence_supports": sup,
            "heldout_T_before": step["heldout_T_before"], "heldout_T_after": step["heldout_T"],
            "heldout_chi2_gain": step["heldout_chi2_gain"],
            "improves_heldout": step["improves_heldout"],
            "established": bool(sup is True and step["improves_heldout"]),
            "route": ("own observable, reported at zero speed cost" if name in zero_cost else
                      "forward selection on the held-out statistic"
                      if "reason" not in step else "own observable, held-out data do not contradict")}
    status = subsystem_status(test0["p_value"], cur_test["p_value"], named,
                              [n for n in named if attribution[n]["established"]])
    # share of the gap closed by each chosen effect (sequential, in order of selection)
    shares = {}
    prev = st0["T"]
    for i, name in enumerate(chosen):
        T_i = fitted_models[chosen[:i + 1]].statistic(split.heldout)["T"]
        shares[name] = (prev - T_i) / st0["T"] if st0["T"] > 0 else 0.0
        prev = T_i
    shares.update({name: 0.0 for name in zero_cost})
    return {"status": status,
            "effects": named if status in ("explained", "partially_explained") else [],
            "selected": named, "attribution": attribution,
            "reported_at_zero_speed_cost": zero_cost, "baseline": {"heldout": st0, "test": test0, "params": base.params_},
            "final": {"heldout": cur_stat, "test": cur_test, "params": cur.params_},
            "candidates": per, "selection_steps": steps,
            "share_of_statistic_closed": shares, "_models": (base, cur)}


def _heldout_change(before: dict, after: dict) -> dict:
    """How adding an effect changed the held-out statistic: T before, the chi-square gain
    and whether the gain passes forward selection's own rule (chi-square gain >
    ``MIN_CHI2_GAIN`` and T lowered by >= ``MIN_REL_IMPROVEMENT``): ``improves_heldout``."""
    gain = float(before["chi2"] - after["chi2"])
    return {"heldout_T_before": float(before["T"]), "heldout_chi2_gain": gain,
            "improves_heldout": bool(gain > MIN_CHI2_GAIN
                                     and before["T"] - after["T"] >= MIN_REL_IMPROVEMENT * before["T"])}


STATUSES: tuple[str, ...] = ("no_gap", "explained", "partially_explained", "unexplained")
"""The verdict statuses (docs/gap.md, "Which: selection and independent evidence", item 4)."""


def subsystem_status(p_baseline: float, p_final: float, named: list[str],
                     established: list[str]) -> str:
    """Status of one subsystem from its absolute tests and its named effects.

    ``no_gap``: nothing named and the recalibrated sim passes the absolute test
    (p > ``ALPHA``). ``explained``: effects named and the final model (sim + named effects)
    passes. ``partially_explained``: the final model fails, but at least one named effect
    is *established*: supported by its own evidence test and improving the held-out
    statistic by forward selection's rule (:func:`_heldout_change`). ``unexplained``: a gap
    that no named effect both evidences and improves (or nothing named)."""
    if not named:
        return "no_gap" if p_baseline > ALPHA else "unexplained"
    if p_final > ALPHA:
        return "explained"
    return "partially_explained" if established else "unexplained"


def combine_statuses(statuses: list[str], effects: list[str]) -> str:
    """Overall status from the subsystems' statuses and the union of their effects:
    ``no_gap`` if every subsystem has none; ``explained`` if effects are named and every
    subsystem is ``no_gap`` or ``explained``; ``partially_explained`` if effects are named
    and some subsystem keeps a significant residual (``partially_explained`` or
    ``unexplained``); ``unexplained`` if nothing is named and some subsystem has a gap."""
    if all(s == "no_gap" for s in statuses):
        return "no_gap"
    if not effects:
        return "unexplained"
    return "explained" if all(s in ("no_gap", "explained") for s in statuses) else "partially_explained"


def design_notes(n_frequencies: int, n_heldout: int) -> list[str]:
    """Notes on a locomotion design too small for a firm verdict: fewer than
    :data:`MIN_FREQUENCIES_FOR_A_VERDICT` drive frequencies, or fewer than
    :data:`MIN_HELDOUT_CONDITIONS` held-out conditions."""
    s_h = "" if n_heldout == 1 else "s"
    if n_frequencies < MIN_FREQUENCIES_FOR_A_VERDICT:
        return [f"locomotion at {n_frequencies} frequenc{'y' if n_frequencies == 1 else 'ies'} "
                f"only ({n_heldout} held-out condition{s_h}): the sim's parameters and any "
                "effect are fitted on too few frequencies to locate a gap in frequency; "
                "treat the locomotion verdict as weak"]
    if n_heldout < MIN_HELDOUT_CONDITIONS:
        return [f"only {n_heldout} held-out locomotion condition{s_h}: the held-out test and "
                "the gap metric rest on very few numbers; treat the locomotion verdict as weak"]
    return []


def gap_notes(effects: list[str], rmse_before_mm_s: float, rmse_after_mm_s: float) -> list[str]:
    """A note when the named locomotion effects raise the held-out speed RMSE (mm/s): they
    were added on their own observables, and the gap's closed fraction is negative."""
    if not effects or not rmse_after_mm_s > rmse_before_mm_s:
        return []
    return [f"the named locomotion effects ({', '.join(effects)}) raise the held-out speed "
            f"RMSE ({rmse_before_mm_s:.1f} -> {rmse_after_mm_s:.1f} mm/s): they rest on their "
            "own observables (selection_steps), not on the held-out speeds, whose "
            "closed_fraction is negative"]


def _gap_in_own_observable(name: str, ev: dict) -> bool:
    """True when the effect's independent observable is itself a strong discrepancy of the
    sim that nothing else in it produces (see :data:`STRONG_EVIDENCE_Z`)."""
    if ev.get("supports") is not True:
        return False
    z = {"body_resonance": ev.get("value"), "velocity_drag": ev.get("z")}.get(name)
    return z is not None and float(z) >= STRONG_EVIDENCE_Z


MIN_HELDOUT_CONDITIONS: int = 5
"""Below this many held-out locomotion conditions the report notes a weak verdict."""
MIN_FREQUENCIES_FOR_A_VERDICT: int = 4
"""Below this many locomotion drive frequencies the report notes that the locomotion
verdict rests on too few frequencies (the sim has two parameters, effects up to three)."""
UNSUPPORTED_GAIN_SD: float = 2.0
"""Forward selection of an effect without independent support (its observable is
inconclusive, or explained by an already selected effect) needs a held-out T gain above
this many standard deviations of the current model's replicate T (its parametric
bootstrap): a structural misfit of the current model lowers T for any flexible addition,
by an amount of the order of T's own sampling spread."""


CONFOUNDED_EVIDENCE: dict[str, tuple[str, ...]] = {"velocity_drag": ("claw_slip",)}
"""Independent observables that another selected effect also explains: a stopping
deceleration rising with speed is also what claws dragging over asperities produce (the
claw-ground contact that ``claw_slip`` is about), so once ``claw_slip`` is selected the
stopping tests no longer count as support for ``velocity_drag``: it is added only while
the current model fails the absolute test (on the held-out speeds)."""
MIN_EFFECT_SIZE: float = 0.005
"""An effect added on its independent evidence alone must change the predicted speeds by at
least 0.5 % (max over train and held-out conditions, the effect switched off at the fitted
values of everything else); a fitted effect of zero size is not an explanation."""


def _effect_size(model, name: str, split: Split) -> float | None:
    """Max relative change of a fitted locomotion model's condition-mean predictions (train
    and held-out conditions) when effect ``name`` is switched off at the fitted values of
    everything else (None for transmission models)."""
    if not hasattr(model, "without"):
        return None
    cond = sim.condition_means(pd.concat([split.train.loco, split.heldout.loco], ignore_index=True))
    pa = model.predict_conditions(cond, split.train.geometry, model.without(name))
    pb = model.predict_conditions(cond, split.train.geometry)
    return float(np.max(np.abs(pb - pa) / np.maximum(np.abs(pa), 1e-6)))


def diagnose(results_dir: PathLike, raw_dir: PathLike, out_dir: PathLike, *,
             tolerance_rel: float = TOLERANCE_REL, n_boot_test: int = gst.DEFAULT_N_BOOT_TEST,
             figures: bool = True, seed: int = 0) -> dict:
    """Run the whole diagnosis of one dataset; writes ``out_dir/report.json`` (+ figures).

    ``results_dir`` = results/<dataset> (measured tables), ``raw_dir`` = the raw dataset
    folder (geometry only). Returns the report dict."""
    t0 = time.perf_counter()
    try:
        obs = load_observations(results_dir, raw_dir)
        split = make_split(obs)
        if split.train.loco.empty or split.heldout.loco.empty:
            raise NotDiagnosable(
                "locomotion/trials.csv: too few usable trials for a train/"
                f"held-out split ({len(obs.loco)} used trial(s) at "
                f"{obs.loco['frequency_hz'].nunique()} frequency(ies); the split needs a "
                "trial on each side)")
    except NotDiagnosable as exc:
        report = write_not_diagnosed(out_dir, Path(raw_dir).name, str(exc), figures=figures)
        report["timing_s"] = round(time.perf_counter() - t0, 1)
        return report
    report: dict = {"dataset": obs.name, "split": split.rule, "tolerance_rel": tolerance_rel,
                    "alpha": ALPHA, "notes": list(obs.notes), "subsystems": {}}
    report["notes"] += design_notes(int(obs.loco["frequency_hz"].nunique()),
                                    int(len(sim.condition_means(split.heldout.loco))))
    # ---- transmission
    has_tr = (obs.bench is not None and not obs.bench.empty) or (obs.sweep is not None and not obs.sweep.empty)
    tm_final = None
    ts = sim.TransmissionState()
    if has_tr:
        def fit_t(effs, warm=None):
            m = TransmissionModel(effs, tolerance_rel).set_noise(split.train)
            return m.fit(split.train)

        sel_t = _select("transmission", TRANSMISSION_EFFECTS, split, fit_t,
                        lambda m: gst.transmission_test(m, split, n_boot_test, seed),
                        lambda n, b, p: _evidence(obs, n, None, p))
        tm_base, tm_final = sel_t.pop("_models")
        ts = tm_final.state()
        b0, b1 = sel_t["baseline"]["heldout"], sel_t["final"]["heldout"]
        gap_t = {"metric": "held-out bench-output RMSE (mm)", "before": b0["bench_rmse_mm"],
                 "after": b1["bench_rmse_mm"],
                 "closed_fraction": (1 - b1["bench_rmse_mm"] / b0["bench_rmse_mm"])
                 if b0["bench_rmse_mm"] and np.isfinite(b0["bench_rmse_mm"]) else None,
                 "sweep_rmse_mm_before": b0["sweep_rmse_mm"], "sweep_rmse_mm_after": b1["sweep_rmse_mm"],
                 "closed_fraction_ci95": None,
                 "note": "bench CI not computed (measurement noise << gap); see statistic"}
        sel_t["gap"] = gap_t
        sel_t["parameter_gap"] = {"note": "the rigid link has no free parameter besides per-trial "
                                  "offsets: the whole transmission gap is structural"}
        report["subsystems"]["transmission"] = sel_t
    else:
        report["notes"].append("no transmission bench or sweep: transmission not diagnosed, rigid link assumed")
    # ---- locomotion
    def fit_l(effs, warm=None):
        return LocomotionModel(effs, ts, tolerance_rel).fit(split.train, warm=warm)

    paper = LocomotionModel((), ts, tolerance_rel, fixed_base=(sim.PAPER_A_PLUS_MM_S2, sim.PAPER_GAMMA))
    paper.fit(split.train)
    sel_l = _select("locomotion", LOCOMOTION_EFFECTS, split, fit_l,
                    lambda m: gst.loco_test(m, split, n_boot_test, seed),
                    lambda n, b, p: _evidence(obs, n, b, p))
    lm_base, lm_final = sel_l.pop("_models")
    cond_h = sim.condition_means(split.heldout.loco)
    p_paper = paper.predict_conditions(cond_h, obs.geometry)
    p_base = lm_base.predict_conditions(cond_h, obs.geometry)
    p_fin = lm_final.predict_conditions(cond_h, obs.geometry)
    gap_l = gst.rmse_closure(split.heldout.loco, p_base, p_fin, cond_h, seed=seed,
                             noise=lm_base.noise_)
    gap_l["metric"] = "held-out locomotion speed-vs-frequency RMSE (mm/s), recalibrated sim -> sim + effects"
    par = gst.rmse_closure(split.heldout.loco, p_paper, p_base, cond_h, n_boot=200, seed=seed)
    sel_l["parameter_gap"] = {"paper_default_params": paper.params_["sim"],
                              "recalibrated_params": lm_base.params_["sim"],
                              "heldout_rmse_mm_s_paper_default": par["before"],
                              "heldout_rmse_mm_s_recalibrated": par["after"],
                              "closed_by_recalibration": par["closed_fraction"],
                              "closed_by_recalibration_ci95": par["closed_fraction_ci95"],
                              "observable": "locomotion/trials.csv mean_speed_mm_s"}
    sel_l["structural_gap"] = {"heldout_rmse_mm_s": gap_l["before"],
                               "observable": "locomotion/trials.csv mean_speed_mm_s"}
    sel_l["gap"] = gap_l
    report["subsystems"]["locomotion"] = sel_l
    # ---- where
    where = _where(obs, lm_base, tm_base if has_tr else None)
    rmap = pd.DataFrame(where.pop("_map"))
    report["where"] = where
    # ---- verdict
    subs = report["subsystems"]
    effs = [e for s in subs.values() for e in s["effects"]]
    status = combine_statuses([s["status"] for s in subs.values()], effs)
    per_res = {"locomotion": _locomotion_residual(obs, split, sel_l, lm_final, where)}
    if has_tr:
        per_res = {"transmission": _transmission_residual(obs, subs["transmission"], tm_final),
                   **per_res}
    shift = _parameter_shift(sel_l, lm_final, obs)
    report["verdict"] = {"status": status, "effects": effs,
                         "per_subsystem": {k: v["status"] for k, v in subs.items()},
                         "residual": {"significant": any(r["significant"] for r in per_res.values()),
                                      "per_subsystem": per_res},
                         "parameter_shift": shift,
                         "summary": _summary(status, subs, per_res, shift),
                         "claims": _claims(report)}
    report["gap"] = {k: v for k, v in gap_l.items()}
    report["notes"] += gap_notes(sel_l["effects"], gap_l["before"], gap_l["after"])
    out = Path(out_dir)
    # the numbers behind the before/after overlay: one row per held-out condition
    heldout = (cond_h[["setup", "amplitude", "frequency_hz", "n", "mean", "sd"]]
               .rename(columns={"mean": "mean_speed_mm_s", "sd": "sd_speed_mm_s"})
               .assign(pred_before_mm_s=p_base, pred_after_mm_s=p_fin, pred_paper_mm_s=p_paper))
    write_csv(out / "heldout_speeds.csv", heldout)
    if figures:
        from threep_analysis.gap.figures import write_figures

        report["figures"] = write_figures(out, report, rmap, heldout)
    write_json(out / "report.json", _clean(report))
    # wall time is returned (and logged by the CLI), never written: report.json must be
    # byte-identical between runs
    report["timing_s"] = round(time.perf_counter() - t0, 1)
    return report


NOT_DIAGNOSED: str = "not_diagnosed"
"""``verdict.status`` of a report written without a diagnosis (the reason in
``verdict.reason``)."""
HELDOUT_COLUMNS: tuple[str, ...] = ("setup", "amplitude", "frequency_hz", "n", "mean_speed_mm_s",
                                    "sd_speed_mm_s", "pred_before_mm_s", "pred_after_mm_s",
                                    "pred_paper_mm_s")
"""Columns of ``heldout_speeds.csv``."""


def write_not_diagnosed(out_dir: PathLike, dataset: str, reason: str, *,
                        figures: bool = True) -> dict:
    """The report of a dataset the diagnosis cannot be run on: ``report.json`` with
    ``verdict.status`` :data:`NOT_DIAGNOSED` and the reason, a header-only
    ``heldout_speeds.csv`` and (with ``figures``) "not drawn" placeholders of the gap
    figures, so a workflow that planned the diagnosis completes. Returns the report."""
    out = Path(out_dir)
    report = {"dataset": dataset, "notes": [f"not diagnosed: {reason}"], "subsystems": {},
              "verdict": {"status": NOT_DIAGNOSED, "reason": reason, "effects": [],
                          "per_subsystem": {}, "claims": []}}
    write_csv(out / "heldout_speeds.csv", pd.DataFrame(columns=list(HELDOUT_COLUMNS)))
    if figures:
        from threep_analysis.figures._common import write_placeholder
        from threep_analysis.gap.figures import FIGURE_NAMES

        report["figures"] = [write_placeholder(out / n, n, f"not diagnosed: {reason}").png.name
                             for n in FIGURE_NAMES]
    write_json(out / "report.json", report)
    return report


OTHER_OBSERVABLES: dict[str, str] = {"vertical_oscillation": "body_resonance",
                                     "claw_backward_fraction": "claw_slip"}
"""Observables of ``report.where`` (residuals of the recalibrated sim) and the library
effect that models each; the velocity waveform is modelled by none."""


def _locomotion_residual(obs: Observations, split: Split, sel: dict, final: LocomotionModel,
                         where: dict) -> dict:
    """What the final locomotion model (recalibrated sim + named effects) leaves: the
    absolute test (significance), the held-out RMSE raw and noise-corrected with their
    bootstrap CIs and the fraction of the structural gap that remains, the speed bands of
    the final model's residuals (every condition, |z| > 1.96 as in ``where``) and the
    other observables of ``where`` whose gap no named effect models."""
    test, gap = sel["final"]["test"], sel["gap"]
    nc = gap.get("noise_corrected") or {}
    cond, bands, _ = _speed_where(obs, final)
    key = ["setup", "amplitude", "frequency_hz"]
    held = sim.condition_means(split.heldout.loco)[key].merge(cond[key + ["z"]], on=key)
    ci = nc.get("closed_fraction_ci95") or [None, None]
    other = {}
    for name, effect in OTHER_OBSERVABLES.items():
        w = where.get(name) or {}
        if w.get("bands_hz"):
            other[name] = {"bands_hz": w["bands_hz"],
                           "modelled_by": effect if effect in sel["effects"] else None}
    wf = where.get("velocity_waveform") or {}
    if wf.get("gait_phases_significant"):
        other["velocity_waveform"] = {"gait_phases_significant": wf["gait_phases_significant"],
                                      "modelled_by": None,
                                      "note": "against the recalibrated sim's waveform; no library "
                                              "effect models the waveform"}
    return {"significant": bool(test["p_value"] <= ALPHA), "absolute_test_p": test["p_value"],
            "absolute_test_n_boot": test.get("n_boot"),
            "p_strict_upper_bound": test.get("p_value_strict_upper_bound"),
            "heldout_T": sel["final"]["heldout"]["T"],
            "rmse_mm_s": gap["after"], "rmse_mm_s_ci95": gap.get("after_ci95"),
            "noise_corrected_rmse_mm_s": nc.get("after"),
            "noise_corrected_rmse_mm_s_ci95": nc.get("after_ci95"),
            "noise_corrected_rmse_mm_s_before_effects": nc.get("before"),
            "fraction_of_gap_remaining": (nc["after"] / nc["before"]) if nc and nc["before"] > 0 else None,
            "fraction_of_gap_remaining_ci95": ([None if c is None else 1.0 - c for c in ci[::-1]]
                                               if nc and nc["before"] > 0 else [None, None]),
            "where": {"speed_vs_frequency": bands,
                      "heldout_conditions": int(len(held)),
                      "heldout_conditions_beyond_1_96": int(np.sum(np.abs(held["z"]) > 1.96)),
                      "other_observables": other},
            "method": "final model = recalibrated sim + named effects; significance = its "
                      "absolute test on held-out data (p <= alpha); RMSE over held-out condition "
                      "means, noise-corrected sqrt(max(MSE - mean(sigma^2/n), 0)), CIs by bootstrap "
                      "over held-out trials; fraction remaining = noise-corrected RMSE after / "
                      "before the effects; bands: |z| > 1.96 of the final model at every condition"}


def _transmission_residual(obs: Observations, sel: dict, final: TransmissionModel) -> dict:
    """What the final transmission model leaves: its absolute test, the held-out bench and
    sweep RMSE before and after the named effects, and where (bench quintiles, sweep bands)."""
    test, gap = sel["final"]["test"], sel["gap"]
    label = "eq. 3" + "".join(f" + {e}" for e in sel["effects"]) if sel["effects"] else "eq. 3 (rigid link)"
    where, _ = _transmission_where(obs, final, (label, label))
    before, after = gap.get("before"), gap.get("after")
    frac = (after / before if before and np.isfinite(before) and after is not None
            and np.isfinite(after) else None)
    return {"significant": bool(test["p_value"] <= ALPHA), "absolute_test_p": test["p_value"],
            "absolute_test_n_boot": test.get("n_boot"),
            "p_strict_upper_bound": test.get("p_value_strict_upper_bound"),
            "heldout_T": sel["final"]["heldout"]["T"],
            "bench_rmse_mm": after, "bench_rmse_mm_before_effects": before,
            "fraction_of_gap_remaining": frac,
            "sweep_rmse_mm": gap.get("sweep_rmse_mm_after"),
            "sweep_rmse_mm_before_effects": gap.get("sweep_rmse_mm_before"), "where": where,
            "note": "bench measurement noise << the gap: no CI (see the absolute test)"}


def _braking_check(obs: Observations, params: dict[str, dict[str, float]]) -> dict | None:
    """The sim's braking bound gamma * F+max/m (the deceleration when both claws slide
    forward, eq. 14) against the dataset's independent stopping tests (the unactuated
    robot sliding to rest on its claws), for each parameter set in ``params`` (name ->
    {a_plus_mm_s2, gamma}). None without stopping tests. The measured value is the mean
    deceleration over the stopping trials, its se the larger of the trial-to-trial
    standard error and the fits' pooled se."""
    st = obs.stopping
    if st is None or st.empty:
        return None
    d = st["decel_mm_s2"].to_numpy(float)
    se_fit = float(np.sqrt(np.mean(st["se_decel_mm_s2"].to_numpy(float) ** 2)) / np.sqrt(d.size))
    se = max(float(np.std(d, ddof=1) / np.sqrt(d.size)) if d.size > 1 else 0.0, se_fit)
    m = float(np.mean(d))
    out = {"observable": "friction/stopping.csv decel_mm_s2 (mean over stopping trials) vs the "
                         "sim's braking bound gamma * F+max/m", "measured_mm_s2": m,
           "measured_se_mm_s2": se, "n_trials": int(d.size)}
    for k, q in params.items():
        b = float(q["gamma"] * q["a_plus_mm_s2"])
        out[f"{k}_mm_s2"] = b
        out[f"ratio_{k}_to_measured"] = b / m if m > 0 else None
    return out


def _parameter_shift(sel: dict, final: LocomotionModel, obs: Observations) -> dict:
    """How far recalibration moved the sim's own parameters: paper default ->
    recalibrated (train fit of the plain sim) -> final (fitted with the named effects),
    as values and ratios, with the held-out RMSE of the paper-parameter sim against the
    recalibrated one. ``significant``: the closure by recalibration has a 95 % CI above 0
    (the paper's parameters miss the held-out speeds); ``only_explanation``: significant
    and the locomotion subsystem is ``no_gap``, i.e. a parameter shift is all that the
    diagnosis found. ``independent_checks``: the braking bound of each parameter set
    against the stopping tests (:func:`_braking_check`; reported, not a gate)."""
    pg = sel["parameter_gap"]
    paper, rec, fin = pg["paper_default_params"], pg["recalibrated_params"], final.params_["sim"]
    params = {k: {"paper": float(paper[k]), "recalibrated": float(rec[k]), "final": float(fin[k]),
                  "ratio_recalibrated_to_paper": float(rec[k] / paper[k]) if paper[k] else None,
                  "ratio_final_to_recalibrated": float(fin[k] / rec[k]) if rec[k] else None}
              for k in paper}
    ci = pg.get("closed_by_recalibration_ci95") or [None, None]
    sig = ci[0] is not None and ci[0] > 0
    return {"parameters": params,
            "heldout_rmse_mm_s_paper_default": pg["heldout_rmse_mm_s_paper_default"],
            "heldout_rmse_mm_s_recalibrated": pg["heldout_rmse_mm_s_recalibrated"],
            "closed_by_recalibration": pg["closed_by_recalibration"],
            "closed_by_recalibration_ci95": ci, "significant": bool(sig),
            "only_explanation": bool(sig and sel["status"] == "no_gap"),
            "independent_checks": {"braking_vs_stopping": _braking_check(
                obs, {"paper": paper, "recalibrated": rec, "final": fin})}}


def _fmt(x, spec: str = ".3g") -> str:
    return "n/a" if x is None or not np.isfinite(x) else format(float(x), spec)


def _summary(status: str, subs: dict, residual: dict, shift: dict) -> str:
    """The verdict in one paragraph: what was found, how much remains and where."""
    parts = []
    found = [f"{', '.join(s['effects'])} ({k})" for k, s in subs.items() if s["effects"]]
    parts.append({"no_gap": "No gap beyond noise and the declared tolerance",
                  "explained": "Explained",
                  "partially_explained": "Partially explained",
                  "unexplained": "Unexplained: a significant gap that no library effect both "
                                 "evidences and improves"}[status]
                 + (f": found {'; '.join(found)}" if found else "") + ".")
    for k, r in residual.items():
        p = f"absolute test p = {_fmt(r['absolute_test_p'], '.3f')}"
        if k == "locomotion":
            amount = (f"noise-corrected held-out RMSE {_fmt(r['noise_corrected_rmse_mm_s'])} mm/s "
                      f"(95 % CI {_fmt((r['noise_corrected_rmse_mm_s_ci95'] or [None])[0])}-"
                      f"{_fmt((r['noise_corrected_rmse_mm_s_ci95'] or [None, None])[1])}), "
                      f"{_fmt(100 * r['fraction_of_gap_remaining'] if r['fraction_of_gap_remaining'] is not None else None, '.0f')} % "
                      "of the recalibrated sim's")
            bands = [f"{c['setup']} @ {c['amplitude']:g}: "
                     + ", ".join(f"{b[0]:g}" if b[0] == b[1] else f"{b[0]:g}-{b[1]:g}" for b in c["bands_hz"]) + " Hz"
                     for c in r["where"]["speed_vs_frequency"] if c["bands_hz"]]
            other = [n for n, o in r["where"]["other_observables"].items() if o["modelled_by"] is None]
            loc = (("; condition means beyond |z| 1.96 at " + "; ".join(bands)) if bands
                   else "; no condition mean beyond |z| 1.96") + (
                f"; unmodelled gaps in {', '.join(other)}" if other else "")
        else:
            amount = (f"held-out bench RMSE {_fmt(r['bench_rmse_mm'])} mm "
                      f"(from {_fmt(r['bench_rmse_mm_before_effects'])})")
            loc = ""
        sig = "a significant residual remains" if r["significant"] else "the residual is not significant"
        parts.append(f"{k}: {sig} ({p}): {amount}{loc}.")
    if shift["significant"]:
        moved = ", ".join(f"{n} x{_fmt(v['ratio_recalibrated_to_paper'])}"
                          for n, v in shift["parameters"].items())
        parts.append(("The only explanation is a parameter shift: " if shift["only_explanation"]
                      else "Recalibration moved the sim's parameters: ")
                     + f"{moved} from the paper's (held-out RMSE {_fmt(shift['heldout_rmse_mm_s_paper_default'])}"
                     f" -> {_fmt(shift['heldout_rmse_mm_s_recalibrated'])} mm/s).")
        br = (shift.get("independent_checks") or {}).get("braking_vs_stopping")
        if br:
            parts.append(f"Its braking bound gamma F+max/m is {_fmt(br['recalibrated_mm_s2'])} mm/s^2 "
                         f"(x{_fmt(br['ratio_recalibrated_to_measured'])} the stopping tests' "
                         f"{_fmt(br['measured_mm_s2'])} +- {_fmt(br['measured_se_mm_s2'], '.2g')}).")
    return " ".join(parts)


def _claims(report: dict) -> list[str]:
    out = []
    word = {True: "supports", False: "contradicts", None: "inconclusive or absent"}
    for name, s in report["subsystems"].items():
        speeds = ("held-out bench/sweep (observable: transmission/bench.csv, sweep.csv)"
                  if name == "transmission" else
                  "held-out speed-vs-frequency (observable: locomotion/trials.csv mean_speed_mm_s)")
        for e in s["selected"]:
            ev = s["candidates"][e]["evidence"]
            step = next((st for st in s["selection_steps"] if st.get("added") == e), {})
            on = (f"its independent observable ({step['reason']})" if step.get("reason") else speeds)
            out.append(f"{name}: {e} selected on {on}; independent evidence: "
                       f"{ev.get('observable')}: {word.get(ev.get('supports'), ev.get('supports'))}")
        out.append(f"{name}: status {s['status']} (absolute test p = {s['final']['test']['p_value']:.3f} "
                   "on held-out data)")
    return out


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
