"""Transmission estimators: effective link length from the bench test (eq. 3), output
amplitude per drive cycle, and the flatness of amplitude vs frequency over the sweep."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from threep_analysis.measure.stats import _percentile_ci

try:  # the model engineer's implementation of eq. 3, when present
    from threep_analysis.model.kinematics import (
        output_displacement_mm as _model_output_displacement_mm,
    )
except ImportError:  # pragma: no cover - depends on the model package state
    _model_output_displacement_mm = None


def output_displacement_mm(
    input_mm: np.ndarray, link_length_mm: float, alpha0_deg: float
) -> np.ndarray:
    """Eq. 3: Lo = sqrt(L^2 sin^2 a0 + 2 L Li cos a0 - Li^2) - L sin a0 (mm).

    ``input_mm`` Li (mm, positive = towards the transmission centre), ``link_length_mm`` L,
    ``alpha0_deg`` the initial link angle. Where the square-root argument is negative
    (input beyond the linkage's reach) the result is NaN.
    """
    if _model_output_displacement_mm is not None:
        return np.asarray(
            _model_output_displacement_mm(input_mm, link_length_mm, alpha0_deg), dtype=float
        )
    return _eq3(np.asarray(input_mm, dtype=float), float(link_length_mm), float(alpha0_deg))


def _eq3(
    li: np.ndarray, link: np.ndarray | float, alpha0_deg: float, clip: bool = False
) -> np.ndarray:
    """Eq. 3; outside the reachable input range NaN, or (``clip``) the boundary value
    (a continuous extension used inside the fit so noisy samples near the limit do not
    break the iteration)."""
    a0 = np.deg2rad(alpha0_deg)
    s, c = np.sin(a0), np.cos(a0)
    arg = link**2 * s**2 + 2.0 * link * li * c - li**2
    root = np.sqrt(np.maximum(arg, 0.0)) - link * s
    if clip:
        return root
    return np.where(arg >= 0, root, np.nan)


def _eq3_dlink(li: np.ndarray, link: np.ndarray, alpha0_deg: float) -> np.ndarray:
    a0 = np.deg2rad(alpha0_deg)
    s, c = np.sin(a0), np.cos(a0)
    arg = link**2 * s**2 + 2.0 * link * li * c - li**2
    root = np.sqrt(np.maximum(arg, 1e-30))
    return (link * s**2 + li * c) / root - s


class EffectiveLengthFit:
    """Least-squares fit of the effective link length L_eff in eq. 3.

    Model: ``output = Lo(input; L_eff, alpha0) + offset_g`` with one unknown output offset
    per group (trial) ``g``; ``alpha0_deg`` is fixed at the design value. Solved by
    Gauss-Newton (analytic Jacobian).

    CI (``ci95_``): moving-block residual bootstrap (``n_boot`` resamples; blocks of
    ``block_len`` samples, default ``max(5, round(n^(1/3)))``, drawn within each group) so
    that serially correlated tracking residuals do not make the interval too narrow; every
    replicate is refitted (vectorised Gauss-Newton over replicates). ``se_ratio_ls_`` is the
    ordinary LS standard error, for comparison.

    Fitted: ``link_eff_mm_``, ``ratio_`` (= L_eff / L), ``ci95_``, ``offsets_mm_`` (per
    group), ``rmse_mm_``, ``n_``.
    """

    def __init__(
        self,
        alpha0_deg: float = 10.0,
        link_length_mm: float = 5.0,
        n_boot: int = 1000,
        seed: int = 0,
        block_len: int | None = None,
        max_iter: int = 50,
    ) -> None:
        self.alpha0_deg = alpha0_deg
        self.link_length_mm = link_length_mm
        self.n_boot = n_boot
        self.seed = seed
        self.block_len = block_len
        self.max_iter = max_iter

    def _gauss_newton(self, li, yb, gidx, n_groups, link0):
        """Vectorised GN over replicate rows of ``yb`` (B, n). Returns (B,) L and (B, G)."""
        b = yb.shape[0]
        li = li if li.ndim == 2 else li
        link = np.full(b, float(link0))
        counts = np.bincount(gidx, minlength=n_groups).astype(float)
        off = np.zeros((b, n_groups))
        for _ in range(self.max_iter):
            pred = _eq3(li, link[:, None], self.alpha0_deg, clip=True)
            # offsets by group given L (closed form), then a GN step for L
            res0 = yb - pred
            off = (
                np.stack([np.bincount(gidx, weights=r, minlength=n_groups) for r in res0])
                / counts[None, :]
            )
            res = res0 - off[:, gidx]
            jac = _eq3_dlink(li, link[:, None], self.alpha0_deg)
            # project the Jacobian off the group-offset columns
            jmean = (
                np.stack([np.bincount(gidx, weights=j, minlength=n_groups) for j in jac])
                / counts[None, :]
            )
            jc = jac - jmean[:, gidx]
            step = np.sum(jc * res, axis=1) / np.maximum(np.sum(jc * jc, axis=1), 1e-300)
            link_new = np.clip(link + step, 1e-3 * self.link_length_mm, 10 * self.link_length_mm)
            done = np.all(np.abs(link_new - link) < 1e-10 * self.link_length_mm)
            link = link_new
            if done:
                break
        pred = _eq3(li, link[:, None], self.alpha0_deg, clip=True)
        off = (
            np.stack([np.bincount(gidx, weights=r, minlength=n_groups) for r in (yb - pred)])
            / counts[None, :]
        )
        return link, off

    def fit(
        self,
        input_mm: np.ndarray,
        output_mm: np.ndarray,
        groups: np.ndarray | None = None,
        time_s: np.ndarray | None = None,
        frequency_hz: np.ndarray | float | None = None,
    ) -> EffectiveLengthFit:
        """Fit on paired input/output displacements (mm); NaN pairs are ignored.

        ``groups`` (e.g. trial ids, same length) gives each trial its own output offset;
        default: one common offset. If ``time_s`` and ``frequency_hz`` (scalar or per
        sample) are given, the tracked input of each group is replaced by its periodic fit
        (:func:`periodic_fit`, ``n_harmonics`` = 5) to remove the errors-in-variables bias,
        and the bootstrap resamples the input residuals too (same blocks) and repeats the
        periodic fit in every replicate, so the input noise is propagated into the CI.
        """
        li = np.asarray(input_mm, dtype=float)
        yo = np.asarray(output_mm, dtype=float)
        g = np.zeros(li.size, dtype=int) if groups is None else np.asarray(groups)
        ok = np.isfinite(li) & np.isfinite(yo)
        denoise = time_s is not None and frequency_hz is not None
        if denoise:
            tt = np.asarray(time_s, dtype=float)[ok]
            ff = np.broadcast_to(np.asarray(frequency_hz, dtype=float), ok.shape)[ok]
        li, yo, g = li[ok], yo[ok], g[ok]
        if li.size < 5:
            raise ValueError(f"effective-length fit needs >= 5 valid samples, got {li.size}")
        labels, gidx = np.unique(g, return_inverse=True)
        ng = labels.size
        li_raw = li
        proj = []
        if denoise:
            li = np.empty_like(li_raw)
            for gi in range(ng):  # per-trial loop
                idx = np.flatnonzero(gidx == gi)
                X = _harmonic_design(tt[idx], float(ff[idx][0]), 5)
                proj.append((X, np.linalg.pinv(X)))  # periodic-fit projection X pinv(X)
                li[idx] = X @ (proj[-1][1] @ li_raw[idx])
        in_resid = li_raw - li
        link, off = self._gauss_newton(li, yo[None, :], gidx, ng, 0.6 * self.link_length_mm)
        link_hat = float(link[0])
        fitted = _eq3(li, link_hat, self.alpha0_deg, clip=True) + off[0][gidx]
        resid = yo - fitted
        n = li.size
        dof = max(n - 1 - ng, 1)
        s2 = float(np.sum(resid**2) / dof)
        jac = _eq3_dlink(li, np.array(link_hat), self.alpha0_deg)
        jmean = np.bincount(gidx, weights=jac, minlength=ng) / np.bincount(gidx, minlength=ng)
        jc = jac - jmean[gidx]
        se_link = float(np.sqrt(s2 / np.sum(jc**2)))
        # moving-block residual bootstrap within groups
        rng = np.random.default_rng(self.seed)
        blen = self.block_len or max(5, int(round(n ** (1.0 / 3.0))))
        yb = np.empty((self.n_boot, n))
        lib = np.empty((self.n_boot, n)) if denoise else None
        for gi in range(ng):  # per-trial loop, vectorised over replicates and blocks
            idx = np.flatnonzero(gidx == gi)
            m = idx.size
            bl = min(blen, m)
            n_blocks = int(np.ceil(m / bl))
            starts = rng.integers(0, m - bl + 1, size=(self.n_boot, n_blocks))
            take = (starts[:, :, None] + np.arange(bl)[None, None, :]).reshape(self.n_boot, -1)
            take = take[:, :m]
            yb[:, idx] = fitted[idx][None, :] + resid[idx][take]
            if denoise:
                xb = li[idx][None, :] + in_resid[idx][take]
                X, Xp = proj[gi]
                lib[:, idx] = (xb @ Xp.T) @ X.T
        links, _ = self._gauss_newton(lib if denoise else li, yb, gidx, ng, link_hat)
        self.link_eff_mm_ = link_hat
        self.ratio_ = link_hat / self.link_length_mm
        lo, hi = _percentile_ci(links / self.link_length_mm, 0.95)
        self.ci95_ = (lo, hi)
        self.se_ratio_ls_ = se_link / self.link_length_mm
        self.offsets_mm_ = dict(zip(labels.tolist(), off[0].tolist(), strict=True))
        self.rmse_mm_ = float(np.sqrt(np.mean(resid**2)))
        self.block_len_ = blen
        self.n_ = n
        self.method_ = (
            "Gauss-Newton LS fit of eq. 3 (alpha0 fixed, per-trial output offset); CI: "
            f"moving-block residual bootstrap, block {blen} samples, {self.n_boot} resamples"
        )
        return self

    def predict(self, input_mm: np.ndarray, offset_mm: float = 0.0) -> np.ndarray:
        """Output displacement (mm) at the fitted effective length, plus ``offset_mm``."""
        return _eq3(np.asarray(input_mm, dtype=float), self.link_eff_mm_, self.alpha0_deg) + (
            offset_mm
        )

    def score(self, input_mm: np.ndarray, output_mm: np.ndarray) -> float:
        """R^2 on held-out data; the held-out output offset is re-estimated (its mean)."""
        li = np.asarray(input_mm, dtype=float)
        yo = np.asarray(output_mm, dtype=float)
        ok = np.isfinite(li) & np.isfinite(yo)
        pred = self.predict(li[ok])
        resid = yo[ok] - pred
        resid = resid - resid.mean()
        return float(1.0 - np.sum(resid**2) / np.sum((yo[ok] - yo[ok].mean()) ** 2))


# --------------------------------------------------------------------------------------
# periodic smoothing and output amplitude per cycle


def _harmonic_design(t_s: np.ndarray, frequency_hz: float, n_harmonics: int) -> np.ndarray:
    theta = 2.0 * np.pi * frequency_hz * np.asarray(t_s, dtype=float)
    cols = [np.ones_like(theta)]
    for h in range(1, n_harmonics + 1):
        cols += [np.cos(h * theta), np.sin(h * theta)]
    return np.stack(cols, axis=1)


def periodic_fit(
    t_s: np.ndarray, y_mm: np.ndarray, frequency_hz: float, n_harmonics: int = 5
) -> np.ndarray:
    """Least-squares fit of a stationary periodic signal (constant + ``n_harmonics``
    harmonics of ``frequency_hz``) over a whole trial, evaluated at every ``t_s``.

    Used to denoise the prescribed (periodic) bench input before the eq. 3 fit: regressing
    on the raw tracked input would bias L_eff low (errors in variables: the input noise is
    amplified ~cot(alpha0) ~ 5.7x through eq. 3). The fitted input has noise variance
    reduced by ~(2 n_harmonics + 1) / n. NaN samples are ignored in the fit but get values.
    """
    y = np.asarray(y_mm, dtype=float)
    X = _harmonic_design(t_s, frequency_hz, n_harmonics)
    ok = np.isfinite(y)
    if ok.sum() < X.shape[1] + 2:
        raise ValueError("periodic fit needs more valid samples than parameters")
    beta, *_ = np.linalg.lstsq(X[ok], y[ok], rcond=None)
    return X @ beta


def output_amplitude(
    t_s: np.ndarray, y_mm: np.ndarray, frequency_hz: float, n_harmonics: int = 5
) -> np.ndarray:
    """Half peak-to-peak output amplitude (mm) of each complete drive cycle.

    Each cycle ``k`` (``floor(t f)``) is fitted by least squares with a constant plus
    ``n_harmonics`` harmonics of the drive frequency (the transmission output is periodic
    but asymmetric, eq. 3), and the amplitude is half the peak-to-peak of the fitted
    curve on a fine phase grid. Fitting instead of taking raw max - min removes the
    upward bias that tracking noise gives to extremes. Truncation bias for the eq. 3
    output of a (1 - cos) input: -0.2 % with 3 harmonics, -0.02 % with 5 (the default;
    needs >= 10 samples per cycle). NaN samples are ignored; a cycle
    with fewer than ``2 n_harmonics + 4`` valid samples, or incomplete at either end of
    the trial, gives NaN. Vectorised over cycles (batched normal equations).
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y_mm, dtype=float)
    phase = t * frequency_hz
    cyc = np.floor(phase).astype(np.int64)
    ok = np.isfinite(y) & np.isfinite(t)
    if not np.any(ok):
        return np.empty(0)
    c0 = cyc[ok].min()
    n_cyc = int(cyc[ok].max() - c0 + 1)
    p = 2 * n_harmonics + 1
    theta = 2.0 * np.pi * (phase[ok] - cyc[ok])
    cols = [np.ones_like(theta)]
    for h in range(1, n_harmonics + 1):
        cols += [np.cos(h * theta), np.sin(h * theta)]
    X = np.stack(cols, axis=1)  # (m, p)
    ci = cyc[ok] - c0
    xtx = np.zeros((n_cyc, p * p))
    np.add.at(xtx, ci, (X[:, :, None] * X[:, None, :]).reshape(-1, p * p))
    xty = np.zeros((n_cyc, p))
    np.add.at(xty, ci, X * y[ok][:, None])
    cnt = np.bincount(ci, minlength=n_cyc)
    # complete cycles only: the first (last) cycle counts only if the trial's first (last)
    # valid sample lies within one sample interval of the cycle's start (end)
    dphase = frequency_hz * float(np.median(np.diff(t))) if t.size > 1 else 1.0
    ph_ok = phase[ok]
    good = cnt >= p + 3
    if ph_ok.min() - c0 > 1.01 * dphase:
        good[0] = False
    if (c0 + n_cyc) - ph_ok.max() > 1.01 * dphase:
        good[-1] = False
    amp = np.full(n_cyc, np.nan)
    if np.any(good):
        A = xtx[good].reshape(-1, p, p)
        beta = np.linalg.solve(A + 1e-12 * np.eye(p)[None], xty[good][:, :, None])[:, :, 0]
        grid = 2.0 * np.pi * np.arange(256) / 256.0
        G = [np.ones_like(grid)]
        for h in range(1, n_harmonics + 1):
            G += [np.cos(h * grid), np.sin(h * grid)]
        curve = beta @ np.stack(G, axis=0)  # (n_good, 256)
        amp[good] = 0.5 * (curve.max(axis=1) - curve.min(axis=1))
    return amp


# --------------------------------------------------------------------------------------
# flatness of amplitude vs frequency


@dataclass(frozen=True)
class FlatnessResult:
    """Flatness of amplitude vs frequency.

    ``rel_slope_per_100hz``: LS slope of trial amplitude vs frequency divided by the mean
    amplitude, times 100 Hz. ``max_rel_deviation``: max over frequencies of
    |mean amplitude at f - grand mean| / grand mean. ``mean_amplitude_mm``: grand mean.
    CIs are percentile bootstraps over trials (pairs bootstrap). Note the max deviation is
    biased upward by noise (a max of absolute values), so it is an upper-side measure.
    """

    rel_slope_per_100hz: float
    rel_slope_ci95: tuple[float, float]
    max_rel_deviation: float
    max_rel_deviation_ci95: tuple[float, float]
    mean_amplitude_mm: float
    mean_amplitude_ci95: tuple[float, float]
    n_trials: int
    method: str


def _flatness_stats(f, a, fu_idx, n_f, w=None):
    """Vectorised over rows: f, a, w shape (B, n) (w = resampling multiplicity)."""
    if w is None:
        w = np.ones_like(a)
    sw = w.sum(axis=1)
    fm = (w * f).sum(axis=1) / sw
    am = (w * a).sum(axis=1) / sw
    sxx = (w * (f - fm[:, None]) ** 2).sum(axis=1)
    sxy = (w * (f - fm[:, None]) * (a - am[:, None])).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = sxy / sxx
        rel_slope = 100.0 * slope / am
    # per-frequency means
    b = a.shape[0]
    num = np.zeros((b, n_f))
    den = np.zeros((b, n_f))
    for j in range(n_f):  # per-frequency loop (tens), vectorised over replicates
        sel = fu_idx == j
        num[:, j] = (w[:, sel] * a[:, sel]).sum(axis=1)
        den[:, j] = w[:, sel].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        fmean = num / den
        dev = np.abs(fmean - am[:, None]) / am[:, None]
    dev = np.where(den > 0, dev, -np.inf)
    return rel_slope, np.max(dev, axis=1), am


def amplitude_flatness(
    freq_hz: np.ndarray,
    amplitude_mm: np.ndarray,
    trial_ids: np.ndarray,
    n_boot: int = 2000,
    seed: int = 0,
) -> FlatnessResult:
    """Flatness of output amplitude vs drive frequency over a sweep.

    ``freq_hz``, ``amplitude_mm`` and ``trial_ids`` are per observation (e.g. per cycle);
    observations are first averaged per trial (the resampling unit). Bootstrap resamples
    trials with replacement (multiplicity weights, vectorised).
    """
    f = np.asarray(freq_hz, dtype=float)
    a = np.asarray(amplitude_mm, dtype=float)
    tid = np.asarray(trial_ids)
    ok = np.isfinite(f) & np.isfinite(a)
    f, a, tid = f[ok], a[ok], tid[ok]
    labels, ti = np.unique(tid, return_inverse=True)
    nt = labels.size
    if nt < 3:
        raise ValueError(f"amplitude flatness needs >= 3 trials, got {nt}")
    cnt = np.bincount(ti, minlength=nt)
    a_t = np.bincount(ti, weights=a, minlength=nt) / cnt
    f_t = np.bincount(ti, weights=f, minlength=nt) / cnt
    fu, fu_idx = np.unique(f_t, return_inverse=True)
    rs, md, am = _flatness_stats(f_t[None], a_t[None], fu_idx, fu.size)
    rng = np.random.default_rng(seed)
    draw = rng.integers(0, nt, size=(n_boot, nt))
    w = np.zeros((n_boot, nt))
    np.add.at(w, (np.repeat(np.arange(n_boot), nt), draw.ravel()), 1.0)
    brs, bmd, bam = _flatness_stats(
        np.broadcast_to(f_t, (n_boot, nt)), np.broadcast_to(a_t, (n_boot, nt)), fu_idx, fu.size, w
    )
    return FlatnessResult(
        rel_slope_per_100hz=float(rs[0]),
        rel_slope_ci95=_percentile_ci(brs, 0.95),
        max_rel_deviation=float(md[0]),
        max_rel_deviation_ci95=_percentile_ci(bmd, 0.95),
        mean_amplitude_mm=float(am[0]),
        mean_amplitude_ci95=_percentile_ci(bam, 0.95),
        n_trials=int(nt),
        method=f"per-trial mean amplitude; LS slope / mean; percentile bootstrap over trials "
        f"({n_boot} resamples)",
    )
