"""Claw-ground interaction: claw velocity along the heading, stick / forward / backward
states at a velocity threshold, state fractions, and the constrained fit of the three
state-probability curves vs frequency (P_forward constant, P_stick = a e^(-b f) + c,
P_backward = 1 - P_forward - P_stick)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from numba import njit

from threep_analysis.measure.kalman import median_exact, smooth_ca
from threep_analysis.measure.stats import _percentile_ci

STICK = np.int8(0)
FORWARD = np.int8(1)
BACKWARD = np.int8(-1)
UNKNOWN = np.int8(-128)


def claw_along_path_mm(
    claw_xy_mm: np.ndarray,
    path_xy_mm: np.ndarray,
    heading_xy: np.ndarray,
    path_s_mm: np.ndarray,
) -> np.ndarray:
    """Claw position along the body's path (mm): ``s_path(t) + (claw(t) - path(t)) . h(t)``.

    ``claw_xy_mm`` (n, 2) claw position, ``path_xy_mm`` (n, 2) the cycle-averaged body path
    point at the same frame, ``heading_xy`` (n, 2) unit heading (or (2,) constant),
    ``path_s_mm`` (n,) arc length of the path. Its time derivative is the claw's ground
    velocity along the heading, up to a curvature term (claw offset from the path, a few mm,
    times the heading's rate of turn) that vanishes for straight (tunnel) runs.
    """
    claw = np.asarray(claw_xy_mm, dtype=float)
    path = np.asarray(path_xy_mm, dtype=float)
    s = np.asarray(path_s_mm, dtype=float)
    h = np.asarray(heading_xy, dtype=float)
    if h.ndim == 1:
        h = np.broadcast_to(h, claw.shape)
    if claw.ndim == 2 and claw.shape[1] == 2 and path.shape == claw.shape and h.shape == claw.shape:
        return _along_path_kernel(claw, path, h, s)  # compiled, no temporaries
    h = np.broadcast_to(h, claw.shape)
    return s + np.sum((claw - path) * h, axis=1)


@njit(cache=True)
def _along_path_kernel(claw, path, h, s):  # pragma: no cover - compiled
    n = claw.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = s[i] + ((claw[i, 0] - path[i, 0]) * h[i, 0] + (claw[i, 1] - path[i, 1]) * h[i, 1])
    return out


def claw_velocity(claw_s_mm: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Ground velocity (mm/s) of a claw along the heading and its sd, by the Kalman/RTS
    smoother with data-driven noise (:func:`threep_analysis.measure.kalman.smooth_ca`).

    A raw finite difference would have noise sd ~ sigma / (sqrt(2) dt): at 20 samples per
    cycle and pixel-level sigma this is comparable to the 35 mm/s threshold, so states
    would flicker; the smoother's noise is several times lower and it bridges dropouts."""
    res = smooth_ca(claw_s_mm, dt_s, compute_loglik=False)
    return res.velocity_mm_s, res.velocity_sd_mm_s


def classify_states(
    velocity_mm_s: np.ndarray,
    threshold_mm_s: float = 35.0,
    velocity_sd_mm_s: np.ndarray | None = None,
    max_sd_ratio: float = 2.0,
) -> np.ndarray:
    """States per frame (int8): |v| < threshold -> STICK (0), v >= threshold -> FORWARD
    (1), v <= -threshold -> BACKWARD (-1); UNKNOWN (-128) where v is NaN or, when
    ``velocity_sd_mm_s`` is given, where the velocity sd exceeds ``max_sd_ratio`` times
    its median over the trial -- i.e. inside tracking gaps, where the smoother only
    interpolates and the state cannot be observed."""
    v = np.ascontiguousarray(velocity_mm_s, dtype=float).ravel()
    if velocity_sd_mm_s is None:
        sd = np.zeros(v.shape)
        limit = np.inf
    else:
        sd = np.ascontiguousarray(velocity_sd_mm_s, dtype=float).ravel()
        fin = np.isfinite(sd)
        ref = median_exact(sd if fin.all() else sd[fin]) if fin.any() else np.inf
        limit = max_sd_ratio * ref
    out = _classify_kernel(v, float(threshold_mm_s), sd, float(limit))
    return out.reshape(np.shape(velocity_mm_s))


@njit(cache=True)
def _classify_kernel(v, thr, sd, limit):  # pragma: no cover - compiled
    n = v.shape[0]
    out = np.empty(n, dtype=np.int8)
    for i in range(n):
        x = v[i]
        if not np.isfinite(x) or not (sd[i] <= limit):
            out[i] = -128
        elif x >= thr:
            out[i] = 1
        elif x <= -thr:
            out[i] = -1
        else:
            out[i] = 0
    return out


STATE_CATEGORIES = ["stick", "forward", "backward", ""]
STATE_DTYPE = pd.CategoricalDtype(STATE_CATEGORIES)


def state_labels(codes: np.ndarray) -> pd.Categorical:
    """Labels 'stick', 'forward', 'backward' ('' for unknown) of state codes, as a pandas
    Categorical (cheap to build and dictionary-encoded in Parquet; compares to strings)."""
    c = np.asarray(codes, dtype=np.int8)
    idx = np.take(_LABEL_LUT, c.view(np.uint8))  # int8 code -> category index (table)
    return pd.Categorical.from_codes(idx, dtype=STATE_DTYPE, validate=False)


_LABEL_LUT = np.full(256, 3, dtype=np.int8)  # indexed by the code's unsigned byte
_LABEL_LUT[np.uint8(0)] = 0  # STICK
_LABEL_LUT[np.uint8(1)] = 1  # FORWARD
_LABEL_LUT[np.uint8(255)] = 2  # BACKWARD (-1)


def state_fractions(codes: np.ndarray) -> dict[str, float]:
    """Fractions of known frames in each state, and ``n_known`` (number of known frames)."""
    c = np.asarray(codes, dtype=np.int8)
    cnt = np.bincount(c.view(np.uint8).ravel(), minlength=256)
    n = int(cnt[0] + cnt[1] + cnt[255])
    if n == 0:
        return {
            "forward": float("nan"),
            "stick": float("nan"),
            "backward": float("nan"),
            "n_known": 0,
        }
    return {
        "forward": float(cnt[1] / n),
        "stick": float(cnt[0] / n),
        "backward": float(cnt[255] / n),
        "n_known": n,
    }


# --------------------------------------------------------------------------------------
# constrained fit of the state probabilities vs frequency


def _profile_fit(f, pf, ps, pb, w, b_grid):
    """Closed-form WLS of (P, a, c) for every b on the grid, for every weight row.

    Residual blocks per observation: pf - P, ps - (a e + c), pb - (1 - P - a e - c), with
    e = exp(-b f). ``w`` shape (B, n); returns rss (B, G) and theta (B, G, 3)."""
    E = np.exp(-np.outer(f, b_grid))  # (n, G)
    yb = pb - 1.0
    sw = w.sum(axis=1)[:, None]  # (B,1)
    swe = w @ E
    swe2 = w @ (E * E)
    u1 = (w @ (pf - yb))[:, None]
    u3 = (w @ (ps - yb))[:, None]
    u2 = w @ (E * (ps - yb)[:, None])
    yy = (w @ (pf**2 + ps**2 + yb**2))[:, None]
    B, G = swe.shape
    A = np.empty((B, G, 3, 3))
    A[..., 0, 0] = 2 * sw
    A[..., 0, 1] = A[..., 1, 0] = swe
    A[..., 0, 2] = A[..., 2, 0] = sw
    A[..., 1, 1] = 2 * swe2
    A[..., 1, 2] = A[..., 2, 1] = 2 * swe
    A[..., 2, 2] = 2 * sw
    rhs = np.stack([np.broadcast_to(u1, (B, G)), u2, np.broadcast_to(u3, (B, G))], axis=-1)
    theta = np.linalg.solve(A + 1e-12 * np.eye(3), rhs[..., None])[..., 0]
    rss = yy - np.sum(theta * rhs, axis=-1)
    return rss, theta


class ClawStateFit:
    """Joint weighted least-squares fit of the three claw-state probability curves.

    Model: P_forward = p, P_stick = a exp(-b f) + c, P_backward = 1 - p - a exp(-b f) - c
    (so P_backward = -a exp(-b f) + c_back with c_back = 1 - p - c). All three observed
    series enter the residual vector; for fixed b the problem is linear in (p, a, c), so b
    is profiled on a grid (``b_max_per_hz`` / ``n_grid``) with parabolic refinement.

    CIs: pairs bootstrap over trials (rows resampled with replacement, ``n_boot``
    replicates, percentile intervals), vectorised through the closed-form profile.

    Fitted: ``p_forward_``, ``a_``, ``b_per_hz_``, ``c_``, ``c_backward_``, ``ci95_``
    (dict of the same keys), ``n_trials_``.
    """

    def __init__(
        self,
        n_boot: int = 2000,
        seed: int = 0,
        b_max_per_hz: float = 0.2,
        n_grid: int = 400,
    ) -> None:
        self.n_boot = n_boot
        self.seed = seed
        self.b_max_per_hz = b_max_per_hz
        self.n_grid = n_grid

    def _grid(self):
        # denser near 0 (quadratic spacing); b = 0 makes a and c collinear, so start above
        u = np.linspace(0.0, 1.0, self.n_grid + 1)[1:]
        return self.b_max_per_hz * u**2

    def _best(self, rss, theta, grid):
        j = np.argmin(rss, axis=1)
        rows = np.arange(rss.shape[0])
        b = grid[j].astype(float)
        # parabolic refinement on the (non-uniform) grid
        inner = (j > 0) & (j < grid.size - 1)
        jj = np.clip(j, 1, grid.size - 2)
        x0, x1, x2 = grid[jj - 1], grid[jj], grid[jj + 1]
        y0, y1, y2 = rss[rows, jj - 1], rss[rows, jj], rss[rows, jj + 1]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        with np.errstate(invalid="ignore", divide="ignore"):
            aa = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
            bb = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / den
            xv = -bb / (2 * aa)
        ok = inner & np.isfinite(xv) & (aa > 0) & (xv > x0) & (xv < x2)
        b = np.where(ok, xv, b)
        return b, theta[rows, j]

    def fit(
        self,
        f_hz: np.ndarray,
        p_forward: np.ndarray,
        p_stick: np.ndarray,
        p_backward: np.ndarray,
        weights: np.ndarray | None = None,
    ) -> ClawStateFit:
        """Fit per-trial fractions at drive frequencies ``f_hz`` (Hz). ``weights``:
        optional per-trial weights (e.g. known-frame counts); default equal."""
        f = np.asarray(f_hz, dtype=float)
        pf = np.asarray(p_forward, dtype=float)
        ps = np.asarray(p_stick, dtype=float)
        pb = np.asarray(p_backward, dtype=float)
        w = np.ones_like(f) if weights is None else np.asarray(weights, dtype=float)
        ok = np.isfinite(f) & np.isfinite(pf) & np.isfinite(ps) & np.isfinite(pb) & (w > 0)
        f, pf, ps, pb, w = f[ok], pf[ok], ps[ok], pb[ok], w[ok]
        if np.unique(f).size < 3:
            raise ValueError("claw-state fit needs trials at >= 3 distinct frequencies")
        w = w / w.mean()
        grid = self._grid()
        rss, theta = _profile_fit(f, pf, ps, pb, w[None, :], grid)
        b, th = self._best(rss, theta, grid)
        # re-solve the linear part at the refined b
        rss1, th1 = _profile_fit(f, pf, ps, pb, w[None, :], np.array([b[0]]))
        self.b_per_hz_ = float(b[0])
        self.p_forward_, self.a_, self.c_ = (float(v) for v in th1[0, 0])
        self.c_backward_ = 1.0 - self.p_forward_ - self.c_
        self.rss_ = float(rss1[0, 0])
        # pairs bootstrap over trials
        rng = np.random.default_rng(self.seed)
        n = f.size
        draw = rng.integers(0, n, size=(self.n_boot, n))
        mult = np.zeros((self.n_boot, n))
        np.add.at(mult, (np.repeat(np.arange(self.n_boot), n), draw.ravel()), 1.0)
        wb = mult * w[None, :]
        reps = np.empty((self.n_boot, 4))
        chunk = 250
        for s in range(0, self.n_boot, chunk):
            rb, tb = _profile_fit(f, pf, ps, pb, wb[s : s + chunk], grid)
            bb, thb = self._best(rb, tb, grid)
            reps[s : s + chunk, 0] = thb[:, 0]
            reps[s : s + chunk, 1] = thb[:, 1]
            reps[s : s + chunk, 2] = bb
            reps[s : s + chunk, 3] = thb[:, 2]
        self.replicates_ = reps
        self.ci95_ = {
            "p_forward": _percentile_ci(reps[:, 0], 0.95),
            "a": _percentile_ci(reps[:, 1], 0.95),
            "b_per_hz": _percentile_ci(reps[:, 2], 0.95),
            "c": _percentile_ci(reps[:, 3], 0.95),
            "c_backward": _percentile_ci(1.0 - reps[:, 0] - reps[:, 3], 0.95),
        }
        self.n_trials_ = int(n)
        self.method_ = (
            "joint WLS of P_forward, P_stick, P_backward (b profiled on a grid); CI: pairs "
            f"bootstrap over trials ({self.n_boot} resamples)"
        )
        return self

    def predict(self, f_hz: np.ndarray) -> np.ndarray:
        """(n, 3) fitted (P_forward, P_stick, P_backward) at ``f_hz``."""
        f = np.asarray(f_hz, dtype=float)
        ps = self.a_ * np.exp(-self.b_per_hz_ * f) + self.c_
        pf = np.full_like(f, self.p_forward_)
        return np.stack([pf, ps, 1.0 - pf - ps], axis=1)

    def score(
        self,
        f_hz: np.ndarray,
        p_forward: np.ndarray,
        p_stick: np.ndarray,
        p_backward: np.ndarray,
    ) -> float:
        """Negative mean squared residual of the three series on held-out trials."""
        pred = self.predict(f_hz)
        obs = np.stack([p_forward, p_stick, p_backward], axis=1).astype(float)
        return float(-np.nanmean((obs - pred) ** 2))


# --------------------------------------------------------------------------------------
# is P_forward constant over frequency? (the fit above assumes it)

CONSTANCY_ALPHA: float = 0.05
"""Significance level of the lack-of-fit test of a constant P_forward."""


def forward_slip_constancy(
    f_hz: np.ndarray, p_forward: np.ndarray, n_boot: int = 2000, seed: int = 0,
) -> dict:
    """Test the assumption of :class:`ClawStateFit` that P_forward does not depend on f.

    Two tests on the per-trial forward-slip fractions at drive frequencies ``f_hz`` (Hz):

    * linear trend: least-squares slope of P_forward vs f (1/Hz) with a 95 % pairs-
      bootstrap CI over trials (``n_boot`` resamples, ``seed``); a CI excluding 0 is a
      trend;
    * lack of fit of the constant (one-way ANOVA over frequencies, replicate trials as
      the pure error): F = between-frequency mean square / within-frequency mean square
      on (k - 1, n - k) degrees of freedom. A small p says the frequency means differ by
      more than trial-to-trial scatter allows, whatever the shape (a rise-and-fall such
      as 0.37 -> 0.71 -> 0.60 has a slope near 0 but fails this test).

    Returns ``slope_per_hz``, ``slope_ci95``, ``f_stat``, ``df`` ([k - 1, n - k]),
    ``p_value`` (None without replicates), ``constant_rejected`` (p < ``CONSTANCY_ALPHA``
    or slope CI excluding 0), and the lowest/highest frequency mean with its frequency.
    """
    from scipy import stats as sps

    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(p_forward, dtype=float)
    ok = np.isfinite(f) & np.isfinite(p)
    f, p = f[ok], p[ok]
    if np.unique(f).size < 2:
        raise ValueError("P_forward constancy test needs trials at >= 2 distinct frequencies")
    fc = f - f.mean()
    slope = float(np.sum(fc * (p - p.mean())) / np.sum(fc * fc))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, f.size, size=(n_boot, f.size))
    fb, pb = f[idx], p[idx]
    fbc = fb - fb.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        reps = np.sum(fbc * (pb - pb.mean(axis=1, keepdims=True)), axis=1) / np.sum(fbc * fbc, axis=1)
    ci = _percentile_ci(reps, 0.95)
    freqs, inv = np.unique(f, return_inverse=True)
    k, n = freqs.size, f.size
    cnt = np.bincount(inv).astype(float)
    means = np.bincount(inv, weights=p) / cnt
    ss_between = float(np.sum(cnt * (means - p.mean()) ** 2))
    ss_within = float(np.sum((p - means[inv]) ** 2))
    f_stat = p_value = None
    if n > k and ss_within > 0:
        f_stat = (ss_between / (k - 1)) / (ss_within / (n - k))
        p_value = float(sps.f.sf(f_stat, k - 1, n - k))
    trend = bool(np.isfinite(ci[0]) and (ci[0] > 0 or ci[1] < 0))
    lo, hi = int(np.argmin(means)), int(np.argmax(means))
    return {
        "slope_per_hz": slope,
        "slope_ci95": [float(ci[0]), float(ci[1])],
        "f_stat": None if f_stat is None else float(f_stat),
        "df": [int(k - 1), int(n - k)],
        "p_value": p_value,
        "alpha": CONSTANCY_ALPHA,
        "constant_rejected": bool(trend or (p_value is not None and p_value < CONSTANCY_ALPHA)),
        "min_mean": float(means[lo]), "min_mean_frequency_hz": float(freqs[lo]),
        "max_mean": float(means[hi]), "max_mean_frequency_hz": float(freqs[hi]),
        "n_trials": int(n), "n_frequencies": int(k),
    }
