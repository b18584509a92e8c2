"""Statistics shared by the estimators: bootstrap CIs, two-breakpoint piecewise-linear
fit of speed vs frequency (with a bootstrap over trials), narrow-band dip detection."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize
from scipy import stats as sps


def _percentile_ci(samples: np.ndarray, level: float) -> tuple[float, float]:
    samples = np.asarray(samples, dtype=float)
    samples = samples[np.isfinite(samples)]
    if samples.size == 0:
        return (float("nan"), float("nan"))
    lo, hi = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def bootstrap_distribution(
    values: np.ndarray,
    statistic: Callable[..., np.ndarray] = np.mean,
    n_boot: int = 2000,
    seed: int = 0,
) -> np.ndarray:
    """Bootstrap replicates of ``statistic`` over the first axis of ``values``.

    ``statistic(sample, axis=1)`` must reduce the resampled array of shape
    ``(n_boot, n, ...)`` along axis 1 (numpy reductions such as np.mean, np.median, np.std
    do). Resampling is vectorised: one index matrix ``(n_boot, n)``.
    """
    v = np.asarray(values, dtype=float)
    n = v.shape[0]
    if n == 0:
        return np.full(n_boot, np.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    return np.asarray(statistic(v[idx], axis=1), dtype=float)


def bootstrap_ci(
    values: np.ndarray,
    statistic: Callable[..., np.ndarray] = np.mean,
    n_boot: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``statistic`` of i.i.d. ``values``.

    ``values`` are the resampling units (trials, cycles or peaks), ``statistic`` is a
    numpy-style reduction accepting ``axis``. Returns ``(lo, hi)``; NaN if empty. With a
    single value the interval is degenerate ``(v, v)`` -- callers must report n.
    """
    return _percentile_ci(bootstrap_distribution(values, statistic, n_boot, seed), level)


# --------------------------------------------------------------------------------------
# two-breakpoint continuous piecewise-linear fit


@dataclass(frozen=True)
class TwoBreakpointFit:
    """Continuous piecewise-linear fit y = c + s1 f + (s2-s1)(f-f1)+ + (s3-s2)(f-f2)+.

    ``f1_hz < f2_hz`` breakpoints, ``slopes`` (s1, s2, s3) in y-units per Hz,
    ``intercept`` at f = 0, ``rss`` weighted residual sum of squares over all
    observations (trials), ``n`` number of observations.
    """

    f1_hz: float
    f2_hz: float
    slopes: tuple[float, float, float]
    intercept: float
    rss: float
    n: int

    def predict(self, f_hz: np.ndarray) -> np.ndarray:
        f = np.asarray(f_hz, dtype=float)
        s1, s2, s3 = self.slopes
        return (
            self.intercept
            + s1 * f
            + (s2 - s1) * np.maximum(f - self.f1_hz, 0.0)
            + (s3 - s2) * np.maximum(f - self.f2_hz, 0.0)
        )


def _aggregate(f_hz, y, weights):
    f = np.asarray(f_hz, dtype=float)
    yy = np.asarray(y, dtype=float)
    w = np.ones_like(yy) if weights is None else np.asarray(weights, dtype=float)
    ok = np.isfinite(f) & np.isfinite(yy) & np.isfinite(w) & (w > 0)
    f, yy, w = f[ok], yy[ok], w[ok]
    fu, inv = np.unique(f, return_inverse=True)
    wsum = np.bincount(inv, weights=w, minlength=fu.size)
    ymean = np.bincount(inv, weights=w * yy, minlength=fu.size) / wsum
    within = float(np.sum(w * (yy - ymean[inv]) ** 2))
    return f, yy, w, inv, fu, ymean, wsum, within


def _design(fu, b1, b2):
    """Design matrices for breakpoint pairs: shape (P, K, 4)."""
    fu = fu[None, :]
    b1 = np.asarray(b1, dtype=float)[:, None]
    b2 = np.asarray(b2, dtype=float)[:, None]
    ones = np.ones((b1.shape[0], fu.shape[1]))
    return np.stack([ones, ones * fu, np.maximum(fu - b1, 0.0), np.maximum(fu - b2, 0.0)], axis=-1)


def _candidate_pairs(fu, min_seg, n_grid):
    """Grid of (b1, b2) with at least ``min_seg`` distinct frequencies in each segment
    (a breakpoint strictly inside (fu[min_seg-1], fu[-min_seg]) etc.)."""
    k = fu.size
    if k < 3 * min_seg - 2 or k < 4:
        raise ValueError(
            f"two-breakpoint fit needs at least {max(4, 3 * min_seg - 2)} distinct "
            f"frequencies, got {k}"
        )
    grid = np.linspace(fu[0], fu[-1], n_grid)
    # number of distinct frequencies at or below each grid value
    below = np.searchsorted(fu, grid, side="right")
    b1i, b2i = np.meshgrid(np.arange(n_grid), np.arange(n_grid), indexing="ij")
    b1i, b2i = b1i.ravel(), b2i.ravel()
    n1 = below[b1i]  # points in segment 1 (f <= b1)
    n2 = below[b2i] - below[b1i] + 1  # points in [b1, b2] counting the shared ends loosely
    n3 = k - below[b2i]
    ok = (b2i > b1i) & (n1 >= min_seg) & (n3 >= min_seg) & (n2 >= min_seg)
    if not np.any(ok):
        raise ValueError(
            f"two-breakpoint fit: no breakpoint pair leaves {min_seg} distinct frequencies "
            f"in every segment ({k} frequencies)"
        )
    return grid[b1i[ok]], grid[b2i[ok]]


def _profile_rss(fu, wsum, ymat, b1, b2):
    """Weighted RSS of the aggregated means for every pair (columns) and every y row.

    ``ymat`` shape (B, K). Uses a QR per pair: RSS = |W^1/2 y|^2 - |Q' W^1/2 y|^2."""
    X = _design(fu, b1, b2) * np.sqrt(wsum)[None, :, None]  # (P, K, 4)
    Q, _ = np.linalg.qr(X)  # (P, K, 4)
    ys = ymat * np.sqrt(wsum)[None, :]  # (B, K)
    total = np.sum(ys**2, axis=1)  # (B,)
    P = Q.shape[0]
    proj = ys @ Q.transpose(1, 0, 2).reshape(fu.size, P * 4)  # (B, P*4)
    proj = proj.reshape(ys.shape[0], P, 4)
    return total[:, None] - np.sum(proj**2, axis=2)


def _lsq_at(fu, wsum, ymean, b1, b2):
    X = _design(fu, [b1], [b2])[0]
    sw = np.sqrt(wsum)
    beta, *_ = np.linalg.lstsq(X * sw[:, None], ymean * sw, rcond=None)
    rss = float(np.sum(wsum * (ymean - X @ beta) ** 2))
    return beta, rss


def fit_two_breakpoints(
    f_hz: np.ndarray,
    y: np.ndarray,
    weights: np.ndarray | None = None,
    min_seg: int = 3,
    n_grid: int = 121,
) -> TwoBreakpointFit:
    """Least-squares continuous piecewise-linear fit with two breakpoints.

    ``f_hz`` and ``y`` are per-observation (e.g. per-trial mean speed, repeated
    frequencies allowed); ``weights`` optional positive per-observation weights. For fixed
    breakpoints the model is linear, so the RSS is profiled exactly over a grid of
    ``n_grid`` values per breakpoint spanning the frequency range (vectorised QR over all
    admissible pairs, each segment containing at least ``min_seg`` distinct frequencies)
    and then refined continuously with Nelder-Mead from the best grid pair.
    """
    f, yy, w, inv, fu, ymean, wsum, within = _aggregate(f_hz, y, weights)
    b1, b2 = _candidate_pairs(fu, min_seg, n_grid)
    rss = _profile_rss(fu, wsum, ymean[None, :], b1, b2)[0]
    j = int(np.argmin(rss))
    lo1, hi2 = fu[min_seg - 1], fu[-min_seg]

    def obj(p):
        a, b = p
        if not (fu[0] < a < b < fu[-1]) or a < lo1 - 1e-9 or b > hi2 + 1e-9:
            return np.inf
        return _lsq_at(fu, wsum, ymean, a, b)[1]

    step = (fu[-1] - fu[0]) / (n_grid - 1)
    res = optimize.minimize(
        obj,
        x0=[b1[j], b2[j]],
        method="Nelder-Mead",
        options={
            "xatol": 1e-3 * step,
            "fatol": 1e-12,
            "initial_simplex": [[b1[j], b2[j]], [b1[j] + step, b2[j]], [b1[j], b2[j] + step]],
        },
    )
    if np.isfinite(res.fun) and res.fun <= rss[j]:
        f1, f2 = float(res.x[0]), float(res.x[1])
    else:
        f1, f2 = float(b1[j]), float(b2[j])
    beta, rss_means = _lsq_at(fu, wsum, ymean, f1, f2)
    c, s1, d2, d3 = (float(v) for v in beta)
    return TwoBreakpointFit(
        f1_hz=f1,
        f2_hz=f2,
        slopes=(s1, s1 + d2, s1 + d2 + d3),
        intercept=c,
        rss=rss_means + within,
        n=int(f.size),
    )


@dataclass(frozen=True)
class BreakpointBootstrap:
    """Bootstrap of the two-breakpoint fit: replicates (n_boot, 2) of (f1, f2) and CIs."""

    fit: TwoBreakpointFit
    replicates_hz: np.ndarray
    f1_ci95: tuple[float, float]
    f2_ci95: tuple[float, float]
    method: str
    singletons: int = field(default=0)


def bootstrap_breakpoints(
    f_hz: np.ndarray,
    y: np.ndarray,
    n_boot: int = 1000,
    seed: int = 0,
    level: float = 0.95,
    min_seg: int = 3,
    n_grid: int = 121,
) -> BreakpointBootstrap:
    """Breakpoint CIs by resampling trials within each frequency (percentile bootstrap).

    Each replicate draws, at every distinct frequency, as many trials as were measured
    there (with replacement; the trials' deviations from their frequency's mean are
    rescaled by sqrt(n/(n-1)) first, so a replicate mean has the sampling variance s^2/n
    instead of the plain bootstrap's (n-1)/n of it; on synthetic curves with 2 trials at
    10 Hz spacing this lifted the coverage of f1/f2 from 0.77/0.85 to 0.93/0.97) and
    refits on the grid (resolution
    ``range / (n_grid - 1)`` Hz; the point estimate itself is continuously refined).
    Frequencies with a single trial cannot be resampled within; for those a residual
    drawn from the pooled within-frequency deviations (rescaled by sqrt(n/(n-1))) is added
    to their value, so they still carry noise (counted in ``singletons``).
    """
    fit = fit_two_breakpoints(f_hz, y, None, min_seg, n_grid)
    f, yy, w, inv, fu, ymean, wsum, within = _aggregate(f_hz, y, None)
    rng = np.random.default_rng(seed)
    k = fu.size
    counts = np.bincount(inv, minlength=k)
    # pooled within-frequency deviations for singleton frequencies
    dev = yy - ymean[inv]
    multi = counts[inv] > 1
    pooled = dev[multi] * np.sqrt(counts[inv][multi] / (counts[inv][multi] - 1.0))
    boot_means = np.empty((n_boot, k))
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    for g in range(k):  # per-frequency loop (tens of groups), vectorised over replicates
        members = yy[order[starts[g] : starts[g] + counts[g]]]
        if counts[g] > 1:
            # resample the deviations from the frequency's mean, rescaled by sqrt(n/(n-1))
            # so the replicates' variance is s^2/n (a plain resample of n trials has
            # (n-1)/n of it: too narrow CIs with the 2-3 trials per frequency of a
            # locomotion experiment)
            m0 = members.mean()
            d = (members - m0) * np.sqrt(counts[g] / (counts[g] - 1.0))
            draw = d[rng.integers(0, counts[g], size=(n_boot, counts[g]))]
            boot_means[:, g] = m0 + draw.mean(axis=1)
        elif pooled.size > 0:
            boot_means[:, g] = members[0] + pooled[rng.integers(0, pooled.size, n_boot)]
        else:
            boot_means[:, g] = members[0]
    b1, b2 = _candidate_pairs(fu, min_seg, n_grid)
    reps = np.empty((n_boot, 2))
    chunk = max(1, int(2e7 // (b1.size * 4 * k + 1)))
    for s in range(0, n_boot, chunk):
        rss = _profile_rss(fu, counts.astype(float), boot_means[s : s + chunk], b1, b2)
        j = np.argmin(rss, axis=1)
        reps[s : s + chunk, 0] = b1[j]
        reps[s : s + chunk, 1] = b2[j]
    return BreakpointBootstrap(
        fit=fit,
        replicates_hz=reps,
        f1_ci95=_percentile_ci(reps[:, 0], level),
        f2_ci95=_percentile_ci(reps[:, 1], level),
        method=(
            f"two-breakpoint continuous piecewise-linear LS fit (profile grid + Nelder-Mead); "
            f"CI: percentile bootstrap over trials within frequency ({n_boot} resamples)"
        ),
        singletons=int(np.sum(counts == 1)),
    )


# --------------------------------------------------------------------------------------
# narrow-band dips


def _relative_depths(f: np.ndarray, m: np.ndarray, s: np.ndarray, n: np.ndarray) -> pd.DataFrame:
    """Relative depth r = 1 - mean_i / line_i at each interior frequency of one curve,
    with the three variance components of r (delta method) and their degrees of freedom.

    line_i is the line through the two neighbours at f_i. Var(r) ~ (Var(m_i) + r'^2
    Var(line_i)) / line_i^2 with r' = m_i / line_i; Var of a condition mean = sd^2 / n."""
    o = np.argsort(f)
    f, m, s, n = f[o], m[o], s[o], n[o]
    se2 = np.where((n >= 2) & (s > 0), s**2 / np.maximum(n, 1), np.nan)
    i = np.arange(1, f.size - 1)
    lam = (f[i] - f[i - 1]) / (f[i + 1] - f[i - 1])
    line = (1 - lam) * m[i - 1] + lam * m[i + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        q = m[i] / line
        r = 1.0 - q
        return pd.DataFrame(
            {
                "frequency_hz": f[i],
                "mean": m[i],
                "line": line,
                "rel_depth": np.where(line > 0, r, np.nan),
                "v_mid": se2[i] / line**2,
                "v_left": q**2 * (1 - lam) ** 2 * se2[i - 1] / line**2,
                "v_right": q**2 * lam**2 * se2[i + 1] / line**2,
                "dof_mid": n[i] - 1.0,
                "dof_left": n[i - 1] - 1.0,
                "dof_right": n[i + 1] - 1.0,
            }
        )


def detect_dips_pooled(
    curves: dict[str, pd.DataFrame],
    alpha: float = 0.05,
    min_rel_depth: float = 0.05,
) -> pd.DataFrame:
    """Narrow-band dips that several speed-vs-frequency curves share (e.g. the full-
    amplitude tunnel and free runs): a dip as a property of the robot, not of one setup.

    ``curves``: name -> DataFrame with ``frequency_hz, mean, sd, n`` (condition means,
    sds and trial counts; speed in any unit). For every curve and interior frequency the
    relative depth r = 1 - mean / (line through the two neighbours) and its variance
    (delta method, sd^2/n per condition) are computed; at each frequency the curves that
    have it are pooled with equal weights, r_pool = mean of r, Var = sum Var / k^2,
    Welch-Satterthwaite degrees of freedom over all components. A frequency is a dip when

    * r_pool is significantly > 0 (one-sided t, level ``alpha / m``, Bonferroni over the m
      testable frequencies),
    * it has the shape of a narrow dip: both neighbours' pooled r < 0 where defined
      (at a convex kink of a piecewise-linear trend they sit on straight segments), and
    * r_pool >= ``min_rel_depth`` (effect size: a few-% depression that is statistically
      clear with precise data is not called a resonance dip).

    Equal weights make r_pool an estimate of the setup-averaged relative depth, the same
    quantity whatever the per-setup noise. A dip wider than one frequency step is not
    detected (single-frequency test, like the paper's 50 Hz resonance).

    Returns one row per (curve, frequency) plus rows with ``curve = "pooled"``: columns
    ``curve, frequency_hz, mean, line, rel_depth, se, t, dof, p, dip`` (``dip`` only on
    the pooled rows; per-curve rows carry their own t and p, not Bonferroni-corrected).
    """
    comp = ["v_mid", "v_left", "v_right"]
    dofc = ["dof_mid", "dof_left", "dof_right"]
    parts = []
    for name, c in curves.items():
        c = c[np.isfinite(c["mean"].astype(float))]
        if len(c) < 3:
            continue
        r = _relative_depths(*(c[k].to_numpy(float) for k in ("frequency_hz", "mean", "sd", "n")))
        r.insert(0, "curve", str(name))
        parts.append(r)
    cols = ["curve", "frequency_hz", "mean", "line", "rel_depth", "se", "t", "dof", "p", "dip"]
    if not parts:
        return pd.DataFrame(columns=cols)
    per = pd.concat(parts, ignore_index=True)
    ok = np.isfinite(per["rel_depth"]) & np.isfinite(per[comp]).all(axis=1) & (per[dofc] > 0).all(axis=1)
    per = per[ok].copy()
    if per.empty:  # nothing testable (single trials, zero spread or too few frequencies)
        return pd.DataFrame(columns=cols).astype({"dip": bool})
    with np.errstate(invalid="ignore", divide="ignore"):
        v = per[comp].sum(axis=1)
        per["se"] = np.sqrt(v)
        per["dof"] = v**2 / sum(per[c] ** 2 / per[d] for c, d in zip(comp, dofc, strict=True))
        per["t"] = per["rel_depth"] / per["se"]
        per["p"] = sps.t.sf(per["t"], per["dof"])
    per["dip"] = False
    # pooled, equal weights over the curves present at each frequency
    k2 = per.groupby("frequency_hz")["curve"].transform("size") ** 2
    w = per[comp].div(k2, axis=0)  # variance components of the equal-weight mean
    per["_var"] = w.sum(axis=1)
    per["_den"] = sum(w[c] ** 2 / per[d] for c, d in zip(comp, dofc, strict=True))
    g = per.groupby("frequency_hz", sort=True)
    pool = g[["mean", "line", "rel_depth"]].mean()
    var = g["_var"].sum()
    den = g["_den"].sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        pool["se"] = np.sqrt(var)
        pool["dof"] = var**2 / den
        pool["t"] = pool["rel_depth"] / pool["se"]
        pool["p"] = sps.t.sf(pool["t"], pool["dof"])
    pool = pool.reset_index()
    rd = pool["rel_depth"].to_numpy()
    # shape: the neighbouring tested frequencies must not themselves be depressed
    left = np.r_[np.nan, rd[:-1]]
    right = np.r_[rd[1:], np.nan]
    shape = np.where(np.isfinite(left), left < 0, True) & np.where(np.isfinite(right), right < 0, True)
    m_tests = int(np.isfinite(pool["p"]).sum())
    pool["dip"] = (
        (np.nan_to_num(pool["p"].to_numpy(), nan=1.0) < alpha / max(m_tests, 1))
        & shape
        & (rd >= min_rel_depth)
    )
    pool.insert(0, "curve", "pooled")
    out = pd.concat([per[cols], pool[cols]], ignore_index=True)
    out["dip"] = out["dip"].astype(bool)
    return out
