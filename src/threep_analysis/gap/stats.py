"""Statistics of the gap diagnosis: absolute goodness-of-fit test on held-out data
(parametric bootstrap from the fitted model itself, with refits), gap closure with a
bootstrap CI, and residual significance helpers.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from threep_analysis.gap import sim
from threep_analysis.gap.effects import LocomotionModel, TransmissionModel, discrepancy_cov
from threep_analysis.gap.split import Split

DEFAULT_N_BOOT_TEST: int = 19
"""Replicates of the parametric-bootstrap test (p-value resolution 1/20)."""


REFIT_NFEV: int = 2
"""Gauss-Newton iterations of a replicate refit (warm start at the fitted parameters)."""
REFIT_NFEV_STOCHASTIC: int = 10
"""The same for a stochastic (claw-slip) model: its five parameters trade off (thrust scale,
resistance ratio, slip thrust, slip-probability scale, engagement loss) and a truncated
refit stays near the fitted values, understating how far the parameters fitted on the
full-amplitude training runs move between replicates, and with them the held-out
predictions (measured on development datasets: the largest of 19 replicate T rose from
34 to 47 between 2 and 20 iterations; 10 and 40 gave the same replicates)."""
MC_REFERENCE_FACTOR: int = 4
"""The replicates of a stochastic model are drawn around its prediction with an independent
stroke sequence of this many times the fits' cycles (Monte-Carlo variance 1/4 of theirs)."""


def _p_value(t_obs: float, t_rep: np.ndarray) -> float:
    return float((1 + np.sum(t_rep >= t_obs)) / (1 + t_rep.size))


def loco_test(model: LocomotionModel, split: Split, n_boot: int = DEFAULT_N_BOOT_TEST,
              seed: int = 0, refit_nfev: int | None = None) -> dict:
    """Absolute test of a fitted locomotion model on the held-out split.

    Statistic T (``LocomotionModel.statistic``) on held-out condition means. Replicates:
    every trial (train and held-out) = fitted prediction + one joint draw of the declared
    discrepancy (``effects.discrepancy_cov``, scaled by the prediction) + per-trial noise
    from the fitted noise model; the model is refitted on the replicate training split (warm start at the
    fitted parameters, ``refit_nfev`` Gauss-Newton iterations) and T recomputed on the
    replicate held-out split. p = (1 + #{T* >= T}) / (1 + B). For a stochastic (claw-slip)
    model the replicate means are its prediction with an independent stroke sequence and
    more cycles (``MC_REFERENCE_FACTOR``), so T* includes the sim's Monte-Carlo error as the
    observed T does; and each replicate trial gets the speed error that the sampling error
    of its measured slip-probability input puts on the prediction
    (``LocomotionModel.input_sd``), which the statistic also allows for. Also returns the strict
    p-value with zero tolerance (noise only) from the same replicates rescaled."""
    rng = np.random.default_rng(seed)
    if refit_nfev is None:
        refit_nfev = REFIT_NFEV_STOCHASTIC if model.state().slip is not None else REFIT_NFEV
    obs_t, obs_h = split.train, split.heldout
    t_obs, t_strict = (s["T"] for s in model.statistics(obs_h, (None, 0.0)))
    s0, r = model.noise_
    key = ["setup", "amplitude", "frequency_hz"]
    allc = sim.condition_means(pd.concat([obs_t.loco, obs_h.loco], ignore_index=True))
    p_all = model.predict_conditions(allc, obs_t.geometry)
    kd = discrepancy_cov(allc, p_all, model.tolerance_rel)
    if model.state().slip is not None:
        # a stochastic model's prediction is a Monte-Carlo estimate (common random
        # numbers): the replicates' truth is its expectation, estimated with an
        # independent stroke sequence and MC_REFERENCE_FACTOR x the cycles, so the refitted
        # common-random-number prediction differs from it by the sim's own Monte-Carlo
        # error, as the real data's truth does
        p_all = model.predict_conditions(
            allc, obs_t.geometry, mc=(1, MC_REFERENCE_FACTOR * sim.N_CYCLES_STOCHASTIC))
    w, v = np.linalg.eigh(kd)
    root = v * np.sqrt(np.clip(w, 0.0, None))
    # per-trial speed error from the sampling error of the slip-probability input (claw
    # slip models; zeros otherwise), as the observed statistic allows for it
    isd = model.input_sd(allc.assign(n=1.0), obs_t.geometry)
    # each trial's condition (row of allc), fixed over the replicates
    row = {x: i for i, x in enumerate(map(tuple, allc[key].to_numpy()))}
    idx = [np.array([row[x] for x in map(tuple, o.loco[key].to_numpy())], dtype=int)
           for o in (obs_t, obs_h)]
    t_rep, t_rep_strict = [], []
    for _ in range(n_boot):
        disc = root @ rng.normal(0.0, 1.0, len(allc))
        reps = []
        for o, ix in zip((obs_t, obs_h), idx, strict=True):
            mu = p_all[ix]
            y = mu + disc[ix] + rng.normal(0.0, 1.0, ix.size) * np.sqrt(s0**2 + (r * mu) ** 2)
            y = y + rng.normal(0.0, 1.0, ix.size) * isd[ix]
            reps.append(replace(o, loco=o.loco.assign(speed_mm_s=y)))
        m2 = LocomotionModel(model.effects, model.ts, model.tolerance_rel, model.fixed_base)
        m2.fit(reps[0], start=model.theta_, max_nfev=refit_nfev, noise=model.noise_)
        st, st_strict = m2.statistics(reps[1], (None, 0.0))
        t_rep.append(st["T"])
        t_rep_strict.append(st_strict["T"])
    t_rep = np.asarray(t_rep)
    return {"statistic": t_obs, "p_value": _p_value(t_obs, t_rep), "n_boot": int(n_boot),
            "replicate_sd": float(np.std(t_rep, ddof=1)) if t_rep.size > 1 else 0.0,
            "statistic_strict": t_strict,
            "p_value_strict_upper_bound": _p_value(t_strict, np.asarray(t_rep_strict)),
            "method": "parametric bootstrap from the fitted model (refit on replicate train, "
                      "T on replicate held-out); T = r' Sigma^-1 r over held-out condition means, "
                      "Sigma = noise^2/n + declared smooth setup-common discrepancy"}


def transmission_test(model: TransmissionModel, split: Split, n_boot: int = DEFAULT_N_BOOT_TEST,
                      seed: int = 0) -> dict:
    """Absolute test of a fitted transmission model on held-out bench cycles and sweep
    frequencies (same construction as :func:`loco_test`: replicate = prediction + a
    per-trial relative gain discrepancy N(0, tol^2) + measurement noise; refit; T)."""
    rng = np.random.default_rng(seed)
    t_obs = model.statistic(split.heldout)["T"]
    t_strict = model.statistic(split.heldout, tol=0.0)["T"]
    n = model.noise_
    t_rep, t_rep_s = [], []
    for _ in range(n_boot):
        reps = []
        for o in (split.train, split.heldout):
            bp, sp, _ = sim.transmission_baseline_predict(o.geometry, model.state(), o, model.offsets_)
            ch = {}
            if bp is not None:
                trials = o.bench["trial"].to_numpy()
                g = {t: rng.normal(0.0, model.tolerance_rel) for t in sorted(set(trials))}
                gain = np.array([g[t] for t in trials])
                y = bp + gain * (bp - np.mean(bp)) + rng.normal(0.0, n["bench_output_mm"], bp.size)
                ch["bench"] = o.bench.assign(output_mm=y)
            if sp is not None:
                y = sp * (1 + rng.normal(0.0, model.tolerance_rel, sp.size)) + rng.normal(0.0, n["sweep_mm"], sp.size)
                ch["sweep"] = o.sweep.assign(amplitude_mm=y)
            reps.append(replace(o, **ch))
        m2 = TransmissionModel(model.effects, model.tolerance_rel)
        m2.noise_ = dict(model.noise_)
        m2.fit(reps[0], start=model.theta_ if model.theta_.size else None, max_nfev=5)
        t_rep.append(m2.statistic(reps[1])["T"])
        t_rep_s.append(m2.statistic(reps[1], tol=0.0)["T"])
    return {"statistic": t_obs, "p_value": _p_value(t_obs, np.asarray(t_rep)), "n_boot": int(n_boot),
            "replicate_sd": float(np.std(t_rep, ddof=1)) if len(t_rep) > 1 else 0.0,
            "statistic_strict": t_strict,
            "p_value_strict_upper_bound": _p_value(t_strict, np.asarray(t_rep_s)),
            "method": "parametric bootstrap from the fitted model (refit on replicate train); T = "
                      "mean squared standardized residual of held-out bench samples + that of "
                      "held-out sweep trials"}


def rmse_closure(loco_heldout: pd.DataFrame, pred_before: np.ndarray, pred_after: np.ndarray,
                 cond: pd.DataFrame, n_boot: int = 500, seed: int = 0,
                 noise: tuple[float, float] | None = None) -> dict:
    """Held-out speed-vs-frequency RMSE (mm/s, over condition means) before and after, the
    closed fraction 1 - after/before, and its 95 % CI by bootstrap over held-out trials
    within conditions (predictions held fixed), and the same bootstrap's 95 % CI of the
    after RMSE (``after_ci95``: how much of the gap remains).

    With ``noise`` = (s0, r) of the trial-noise model (sigma^2 = s0^2 + (r v)^2) also the
    noise-corrected RMSE sqrt(max(MSE - mean(sigma^2 / n), 0)): an estimate of the RMSE
    between the *true* condition means and the prediction (the raw RMSE cannot fall below
    the sampling error of the held-out means, which for a stochastic gait with few trials
    is a large part of it), and its closed fraction (same bootstrap)."""
    key = ["setup", "amplitude", "frequency_hz"]
    lo = loco_heldout.merge(cond.assign(_pb=pred_before, _pa=pred_after)[key + ["_pb", "_pa"]], on=key)
    gid = lo.groupby(key, sort=True).ngroup().to_numpy()
    y = lo["speed_mm_s"].to_numpy(float)
    pb = lo.groupby(gid)["_pb"].first().to_numpy()
    pa = lo.groupby(gid)["_pa"].first().to_numpy()
    ng = gid.max() + 1 if gid.size else 0

    cnt = np.bincount(gid, minlength=ng).astype(float)

    def metric(yy, corrected=False):
        m = np.bincount(gid, yy, ng) / cnt
        mb, ma = float(np.mean((m - pb) ** 2)), float(np.mean((m - pa) ** 2))
        if corrected:
            s0, r = noise
            v = float(np.mean((s0**2 + (r * m) ** 2) / cnt))
            mb, ma = max(mb - v, 0.0), max(ma - v, 0.0)
        return float(np.sqrt(mb)), float(np.sqrt(ma))

    b, a = metric(y)
    rng = np.random.default_rng(seed)
    idx_by_g = [np.flatnonzero(gid == g) for g in range(ng)]
    fr, frc, af, afc = [], [], [], []
    for _ in range(n_boot):
        take = np.concatenate([rng.choice(ix, ix.size) for ix in idx_by_g])
        yy = np.empty_like(y)
        yy[np.concatenate(idx_by_g)] = y[take]
        bb, aa = metric(yy)
        fr.append(1.0 - aa / bb if bb > 0 else np.nan)
        af.append(aa)
        if noise is not None:
            bb, aa = metric(yy, True)
            frc.append(1.0 - aa / bb if bb > 0 else np.nan)
            afc.append(aa)

    def ci95(x):
        x = np.asarray(x, float)
        return ([float(np.nanpercentile(x, 2.5)), float(np.nanpercentile(x, 97.5))]
                if np.isfinite(x).any() else [None, None])

    extra = {}
    if noise is not None:
        bc, ac = metric(y, True)
        extra = {"noise_corrected": {
            "before": bc, "after": ac, "after_ci95": ci95(afc),
            "closed_fraction": (1.0 - ac / bc) if bc > 0 else 0.0,
            "closed_fraction_ci95": ci95(frc),
            "method": "sqrt(max(MSE - mean(sigma^2/n), 0)) with the fitted trial-noise model"}}
    return {"before": b, "after": a, "after_ci95": ci95(af),
            "closed_fraction": (1.0 - a / b) if b > 0 else 0.0,
            "closed_fraction_ci95": ci95(fr), "units": "mm/s", **extra,
            "method": "RMSE over held-out conditions of condition-mean speed vs prediction; CI: "
                      f"bootstrap over held-out trials within conditions ({n_boot} resamples)"}


def significant_bands(freqs: np.ndarray, z: np.ndarray, thr: float = 1.96) -> list[list[float]]:
    """Contiguous runs of frequencies with |z| > thr, as [first, last] edges (Hz)."""
    f = np.asarray(freqs, float)
    s = np.abs(np.asarray(z, float)) > thr
    out, start = [], None
    for i in range(f.size):
        if s[i] and start is None:
            start = i
        if start is not None and (not s[i] or i == f.size - 1):
            end = i if s[i] else i - 1
            out.append([float(f[start]), float(f[end])])
            start = None
    return out
