"""Friction estimators: stick-slip peaks of the claw-drag trace, per-cycle peaks of the
self-pull trace, mu+ = peak / weight, constant-deceleration stopping fit (mu-), and the
force asymmetry ratio with a propagated bootstrap CI."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal
from scipy import stats as sps

from threep_analysis.measure.stats import _percentile_ci
from threep_analysis.units import G_MM_S2, force_mN, weight_mN


def noise_sd(y: np.ndarray) -> float:
    """Robust white-noise sd of a sampled trace: 1.4826 MAD(diff y) / sqrt(2).

    Sudden drops (slips) are outliers of the first difference and do not inflate it."""
    d = np.diff(np.asarray(y, dtype=float))
    d = d[np.isfinite(d)]
    if d.size < 3:
        return float("nan")
    return float(1.482602218505602 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))


def _noise_range_k(n: int) -> float:
    """Expected range of ``n`` white-noise samples in units of their sd, ~2 sqrt(2 ln n)
    (at least 3): no noise wiggle on a flat stretch of an ``n``-sample trace has a larger
    prominence than the noise's range."""
    return float(max(3.0, 2.0 * np.sqrt(2.0 * np.log(max(n, 2)))))


@dataclass(frozen=True)
class PeakSet:
    """Peaks of a force trace: times (s), forces (mN), summary and the detection
    threshold that was used (mN), with the trace's noise sd (mN)."""

    time_s: np.ndarray
    force_mN: np.ndarray
    threshold_mN: float
    noise_sd_mN: float

    @property
    def n(self) -> int:
        return int(self.force_mN.size)

    @property
    def mean_mN(self) -> float:
        return float(np.mean(self.force_mN)) if self.n else float("nan")

    @property
    def sd_mN(self) -> float:
        return float(np.std(self.force_mN, ddof=1)) if self.n > 1 else float("nan")


def drag_peaks(
    time_s: np.ndarray,
    force_mN_: np.ndarray,
    noise_k: float | None = None,
    rel_prominence: float = 0.3,
) -> PeakSet:
    """Stick-slip peaks of a slow-drag trace (slow rise, then a sudden drop).

    A peak is a local maximum whose topographic prominence (height above the higher of the
    two lowest points separating it from higher peaks, scipy's definition) exceeds a
    data-driven threshold ``max(noise_k * sigma, rel_prominence * F95)``: ``sigma`` is the
    trace's robust noise sd (MAD of first differences, insensitive to the slips) and
    ``F95`` its 95th-percentile force, the typical peak level. The first rule rejects
    noise wiggles: by default ``noise_k = 2 sqrt(2 ln n)`` (at least 3), the expected
    range of ``n`` white-noise samples in sd units, because a wiggle on a flat stretch can
    have a prominence up to the noise's range (with a fixed 3 sigma, traces that rest on a
    sliding-friction plateau between sparse slips -- F95 near the plateau -- gave dozens of
    noise "peaks" and a mean 40-65 % low on randomized virtual-lab sets); the second
    rejects micro-slips that release less than
    a fraction of the typical peak force, so no threshold is a fixed mN value. Sensitivity:
    on virtual-lab traces the mean peak moves by about +-5 % for ``rel_prominence`` between
    0.2 and 0.4 -- the definition of "a peak" is a convention and is stated in the method.
    A slip peak far below its predecessor can have a small prominence and be missed, which
    truncates the low tail (mean slightly up, sd down).

    Peak values are the sampled maxima. Noise biases a maximum upward, by up to ~2 noise
    sd when the rise is slow compared with the noise (``noise_sd_mN`` is reported);
    smoothing or local fits were tried and bias the peaks downward instead, because rises
    are often concave near the peak (a local linear fit was ~10 % low on virtual-lab
    traces, the raw maxima within 0.2 % of the noise-free ones).
    """
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_mN_, dtype=float)
    ok = np.isfinite(t) & np.isfinite(f)
    t, f = t[ok], f[ok]
    sigma = noise_sd(f)
    if f.size < 5 or not np.isfinite(sigma):
        return PeakSet(np.empty(0), np.empty(0), float("nan"), sigma)
    k = _noise_range_k(f.size) if noise_k is None else float(noise_k)
    thr = max(k * max(sigma, 1e-12), rel_prominence * float(np.percentile(f, 95)))
    idx, props = signal.find_peaks(f, prominence=thr)
    if idx.size == 0:
        return PeakSet(np.empty(0), np.empty(0), float(thr), sigma)
    value = f[idx]
    return PeakSet(t[idx], value, float(thr), sigma)


@dataclass(frozen=True)
class CyclePeaks:
    """Per-cycle peaks of a self-pull trace: ``start_s`` (start of each cycle window),
    ``time_s`` (time of the maximum), ``force_mN`` (the maximum) and the nominal cut phase
    of the windows (``cut_phase``, fraction of a drive period after ``t = 0``)."""

    start_s: np.ndarray
    time_s: np.ndarray
    force_mN: np.ndarray
    cut_phase: float


def _fold(phase: np.ndarray, f: np.ndarray, n_bins: int) -> tuple[float, np.ndarray]:
    """Periodic fold of a trace (mean per phase bin, ``n_bins`` bins, empty bins filled
    circularly) and its cut phase: the centre of the quietest quarter period (fold
    smoothed circularly over a quarter period, then its minimum), so a noise wiggle in a
    flat low region cannot put the cut next to a spike. Returns (cut phase in [0, 1),
    fold)."""
    b = np.minimum((np.mod(phase, 1.0) * n_bins).astype(np.int64), n_bins - 1)
    cnt = np.bincount(b, minlength=n_bins).astype(float)
    tot = np.bincount(b, weights=f, minlength=n_bins)
    good = np.flatnonzero(cnt > 0)
    fold = np.interp(np.arange(n_bins), good, tot[good] / cnt[good], period=n_bins)
    w = max(1, n_bins // 4)
    sm = np.convolve(np.r_[fold, fold, fold], np.ones(w) / w, mode="same")[n_bins: 2 * n_bins]
    return (int(np.argmin(sm)) + 0.5) / n_bins, fold


def cycle_peak_set(
    time_s: np.ndarray,
    force_mN_: np.ndarray,
    frequency_hz: float,
    windows: str = "drive",
) -> CyclePeaks:
    """Peak force (mN) and its time (s) in every actuation cycle of a self-pull trace.

    ``windows="drive"`` (default): one window per drive period, ``floor((t - t0) f)``
    with the first sample as phase origin (the recording starts with the drive); windows
    with fewer than 90 % of a period's samples (partial first/last) are dropped. The
    estimand is the maximum force within each actuation period -- the lab truth's and the
    issue's "peak force per actuation cycle". When pulls straddle a period boundary, one
    pull sets the maximum of two periods (its peak in one, a shoulder value in the other),
    so not every window maximum is a local maximum of the trace.

    ``windows="quiet"``: whole-spike windows. Cycle windows are cut once per drive period
    at the phase where the force is lowest on
    average (periodic fold of the trace at the known ``frequency_hz``, smoothed over a
    quarter period; phase from ``t = 0``); each cut is then moved to the lowest sample
    within +-1/4 period of its nominal position, so a spike that strays across the
    nominal cut (phase jitter) stays whole in one window. (Cutting at the first sample's
    phase split spikes that straddle a boundary into a boundary value and a partial peak:
    6-7 of 30 marked peaks on virtual-lab traces were not local maxima.) The edge windows
    (before the first and after the last cut) are kept only when they cover the whole
    phase range where the fold exceeds half its range (the spike phases); windows
    containing a sampling gap (> 1.5 median steps) are dropped. Samples must be
    time-ordered; NaN samples are ignored. Vectorised.

    Every "quiet" peak is a local maximum and each pull is counted once; a cycle in which
    the claw did not pull contributes its own (low) maximum; if pulls are not
    phase-locked, one window can hold two pulls (the larger counts) next to an empty one.
    The two conventions agree when pulls are phase-locked away from the period boundary;
    on the virtual lab's traces (pulls clustered at drive phase 0, ~20 % of cycles without
    a pull) "quiet" is 16-25 % lower than "drive" (docs/validation.md).
    """
    if windows not in ("drive", "quiet"):
        raise ValueError(f"windows must be 'drive' or 'quiet', got {windows!r}")
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_mN_, dtype=float)
    ok = np.isfinite(t) & np.isfinite(f)
    t, f = t[ok], f[ok]
    empty = CyclePeaks(np.empty(0), np.empty(0), np.empty(0), float("nan"))
    if t.size < 8 or not (frequency_hz > 0):
        return empty
    dt = float(np.median(np.diff(t)))
    spc = 1.0 / (dt * frequency_hz)  # samples per cycle
    if not np.isfinite(spc) or spc < 4:
        return empty
    if windows == "drive":
        ph = (t - t[0]) * frequency_hz
        cyc = np.floor(ph + 1e-9).astype(np.int64)
        starts = np.flatnonzero(np.r_[True, np.diff(cyc) != 0])
        order = np.lexsort((f, cyc))
        imax = order[np.r_[np.diff(cyc[order]) != 0, True]]
        counts = np.diff(np.r_[starts, t.size])
        keep = counts >= 0.9 * spc
        return CyclePeaks(t[starts[keep]], t[imax[keep]], f[imax[keep]], 0.0)
    n_bins = int(np.clip(round(spc), 4, 64))
    ph = t * frequency_hz
    cut, fold = _fold(ph, f, n_bins)
    rel = ph - cut
    ks = np.arange(int(np.floor(rel[0] + 1e-9)) + 1, int(np.floor(rel[-1] + 1e-9)) + 1)
    nominal = np.searchsorted(rel, ks - 1e-9)  # first sample at or after each nominal cut
    h = max(1, int(spc // 4))
    win = np.clip(nominal[:, None] + np.arange(-h, h + 1)[None, :], 0, t.size - 1)
    cuts = win[np.arange(ks.size), np.argmin(f[win], axis=1)] if ks.size else nominal
    bounds = np.unique(np.r_[0, cuts, t.size])
    starts, ends = bounds[:-1], bounds[1:]
    label = np.searchsorted(bounds, np.arange(t.size), side="right") - 1
    order = np.lexsort((f, label))
    imax = order[np.r_[np.diff(label[order]) != 0, True]]  # argmax per window
    step_gap = np.r_[np.diff(t) > 1.5 * dt, False].astype(np.int64)
    gap = np.add.reduceat(step_gap, starts) > 0
    keep = ~gap
    keep[0] = keep[-1] = False
    hi = np.flatnonzero(fold >= fold.min() + 0.5 * (fold.max() - fold.min()))
    if hi.size and np.ptp(fold) > 0:
        sp = np.mod((hi + 0.5) / n_bins - cut, 1.0)  # spike phases, relative to the cut
        lo_sp, hi_sp = float(sp.min()) - 0.5 / n_bins, float(sp.max()) + 0.5 / n_bins
        for w in {0, starts.size - 1}:
            base = np.floor(rel[imax[w]] + 1e-9)
            covered = rel[starts[w]] - base <= lo_sp and rel[ends[w] - 1] - base >= hi_sp
            keep[w] = bool(covered and not gap[w])
    return CyclePeaks(t[starts[keep]], t[imax[keep]], f[imax[keep]], float(cut))


def cycle_peaks(
    time_s: np.ndarray, force_mN_: np.ndarray, frequency_hz: float, windows: str = "drive"
) -> tuple[np.ndarray, np.ndarray]:
    """Peak force (mN) of every actuation cycle of a self-pull trace: (cycle window start
    times in s, peak forces in mN). See :func:`cycle_peak_set` (which also gives the time
    of each peak) for how the cycles are cut."""
    r = cycle_peak_set(time_s, force_mN_, frequency_hz, windows)
    return r.start_s, r.force_mN


def mu_plus(peak_force_mN: float, mass_mg: float) -> float:
    """Propulsive friction coefficient: peak claw force (mN) / body weight (mN)."""
    return float(peak_force_mN / weight_mN(mass_mg))


# --------------------------------------------------------------------------------------
# stopping: constant deceleration

POSITION_RESOLUTION_REL: float = 1e-5
"""Smallest position difference the stopping fit treats as resolved, as a fraction of the
track's span: below it (float32 storage, 6-7 significant digits in a CSV export) a
difference is rounding, not tracking noise. The tracking-noise sd used by the model checks
and the standard error is never below this times the span, so a noise-free (or rounded)
track gets a finite noise level and a standard error that covers a perturbation of its
last digits."""
MIN_PHASE_SAMPLES: int = 3
"""Samples the stopping model needs in each of its two observed phases: a parabola (the
deceleration) is fixed by three points, and a rest level seen in fewer than three samples
is not distinguishable from the end of the deceleration."""
MISFIT_Z: float = 5.0
"""How many standard deviations of its sampling spread the fit's residual variance may
exceed the tracking-noise variance before the track is refused as not a stop (see
:func:`stop_model_problem`)."""
REVERSAL_RANGE_FACTOR: float = 2.0
"""A backward movement larger than this many noise ranges (:func:`_noise_range_k`, the
expected range of the track's white noise) is real motion, not noise: under the model the
position never decreases."""


def position_noise_sd(position_mm: np.ndarray) -> float:
    """White tracking-noise sd of a position track from its second differences (sd of
    ``x[i+1] - 2 x[i] + x[i-1]`` about their median, / sqrt(6)); NaN samples break the
    differences, they are not bridged.

    A smooth motion sampled fast has second differences ``a dt^2`` that hardly vary, so
    the estimate is the noise whatever the motion (it is biased up, never down, by a
    changing curvature: the checks that use it err towards accepting a trial)."""
    x = np.asarray(position_mm, dtype=float)
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    d2 = d2[np.isfinite(d2)]
    if d2.size < 3:
        return float("nan")
    return float(np.sqrt(np.mean((d2 - np.median(d2)) ** 2) / 6.0))


def _noise_floor_mm(x: np.ndarray) -> float:
    return POSITION_RESOLUTION_REL * float(np.nanmax(x) - np.nanmin(x))


def _stop_model(p, t):
    """x(t) for parameters (x_stop, t_stop, a, v0): cruise at v0 until t0 = t_stop - v0/a,
    constant deceleration a to rest at t_stop, then at rest at x_stop."""
    x_stop, t_stop, a, v0 = p
    t0 = t_stop - v0 / a
    tau = np.clip(t_stop - t, 0.0, None)  # time left until stop
    x_dec = x_stop - 0.5 * a * tau**2
    x_cruise = x_stop - 0.5 * a * (v0 / a) ** 2 - v0 * (t0 - t)
    return np.where(t < t0, x_cruise, x_dec)


@dataclass(frozen=True)
class StoppingResult:
    """Constant-deceleration fit of one stopping trial.

    ``decel_mm_s2`` a, ``se_decel_mm_s2`` its LS standard error, ``t_stop_s``, ``v0_mm_s``
    (speed at the start of the deceleration), ``t_release_s`` = t_stop - v0/a,
    ``rmse_mm``, ``n`` samples used. When the track starts after the release, the start of
    the deceleration is the first sample: ``v0_mm_s`` is the speed there and
    ``t_release_s`` its time."""

    decel_mm_s2: float
    se_decel_mm_s2: float
    t_stop_s: float
    x_stop_mm: float
    v0_mm_s: float
    t_release_s: float
    rmse_mm: float
    n: int

    @property
    def mu_minus(self) -> float:
        return float(self.decel_mm_s2 / G_MM_S2)


def _stop_basis(t: np.ndarray, t0: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """g(t; t0, ts) of the stopping model x = x0 + v0 g: ``t - t0`` before release,
    ``u - u^2 / (2 T)`` (``u = t - t0``, ``T = ts - t0``) while decelerating, ``T / 2`` at
    rest. Broadcasts ``t`` (n,) against grids ``t0``, ``ts`` (m, 1)."""
    T = ts - t0
    u = np.clip(t - t0, None, T)
    return np.where(u < 0, u, u - u * u / (2.0 * T))


def _profile_grid(t, x, t0_grid, ts_grid):
    """Linear LS of x = x0 + v0 g over every (t0, ts) grid pair with ts > t0 and v0 >= 0.
    Returns (sse, t0, ts, x0, v0) arrays over the admissible pairs."""
    T0, TS = np.meshgrid(t0_grid, ts_grid, indexing="ij")
    T0, TS = T0.ravel(), TS.ravel()
    ok = TS > T0 + 1e-12
    T0, TS = T0[ok], TS[ok]
    g = _stop_basis(t[None, :], T0[:, None], TS[:, None])  # (m, n)
    n = t.size
    sg, sgg = g.sum(axis=1), np.einsum("ij,ij->i", g, g)
    sx, sgx, sxx = x.sum(), g @ x, float(x @ x)
    det = n * sgg - sg * sg
    with np.errstate(divide="ignore", invalid="ignore"):
        v0 = (n * sgx - sg * sx) / det
        x0 = (sx - v0 * sg) / n
    v0 = np.where(np.isfinite(v0) & (v0 > 0), v0, 0.0)
    x0 = np.where(v0 > 0, x0, sx / n)
    sse = sxx - 2 * x0 * sx - 2 * v0 * sgx + n * x0**2 + 2 * x0 * v0 * sg + v0**2 * sgg
    return sse, T0, TS, x0, v0


def fit_stopping(time_s: np.ndarray, position_mm: np.ndarray) -> StoppingResult:
    """Fit x(t) of a body sliding to rest with constant deceleration (least squares).

    Model: constant speed v0 until release t0, then x = x0 + v0 (t - t0) - a (t - t0)^2 / 2
    until t_stop = t0 + v0 / a, then constant. For fixed (t0, t_stop) the model is linear
    in (x0, v0), so the release and stop times are first profiled on a grid (coarse, then
    refined around the best pair; the linear part solved in closed form for every pair),
    and the best pair starts a bounded trust-region LS over (x_stop, t_stop, a, v0). The
    profile makes the fit independent of how long the body cruises before it decelerates
    (a guess from the whole travel distance started the LS in a wrong local minimum:
    mu- 0.24 instead of 0.33 for a 120 mm/s cruise). When the track starts after the
    release the cruise branch is simply unused. ``position_mm`` is the position along the
    direction of motion; NaN samples are ignored. ``se_decel_mm_s2`` is the LS standard
    error (Jacobian at the optimum, residual variance, at least
    :data:`POSITION_RESOLUTION_REL` of the span squared).

    The fit assumes the track is a stop; :func:`stop_model_problem` says when it is not.
    """
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(position_mm, dtype=float)
    ok = np.isfinite(t) & np.isfinite(x)
    t, x = t[ok], x[ok]
    if t.size < 6:
        raise ValueError(f"stopping fit needs >= 6 valid samples, got {t.size}")
    if x[-1] < x[0]:  # make motion positive
        x = -x
        sign = -1.0
    else:
        sign = 1.0
    span = x.max() - x.min()
    if span <= 0:
        raise ValueError("stopping fit: body does not move")
    dur = t[-1] - t[0]
    # profile (t0, ts): coarse grid, then two refinements around the best pair
    # (on at most ~600 evenly spaced samples for the grid passes: cost, not accuracy)
    sub = slice(None, None, max(1, t.size // 600))
    t0_grid = np.linspace(t[0] - 0.5 * dur, t[-1], 81)
    ts_grid = np.linspace(t[0], t[-1] + 0.5 * dur, 81)
    step0, steps = t0_grid[1] - t0_grid[0], ts_grid[1] - ts_grid[0]
    for _ in range(4):
        sse, T0, TS, X0, V0 = _profile_grid(t[sub], x[sub], t0_grid, ts_grid)
        i = int(np.argmin(sse))
        t0_grid = np.linspace(T0[i] - 2 * step0, T0[i] + 2 * step0, 21)
        ts_grid = np.linspace(TS[i] - 2 * steps, TS[i] + 2 * steps, 21)
        step0, steps = t0_grid[1] - t0_grid[0], ts_grid[1] - ts_grid[0]
    t0_b, ts_b, x0_b, v0_b = T0[i], TS[i], X0[i], max(V0[i], 1e-9)
    a_b = v0_b / max(ts_b - t0_b, 1e-12)
    x_stop_b = x0_b + 0.5 * v0_b * (ts_b - t0_b)
    lo = [x.min() - span, t[0] - dur, 1e-9, 0.0]
    hi = [x.max() + span, t[-1] + dur, np.inf, np.inf]
    p0 = np.clip([x_stop_b, ts_b, a_b, v0_b], np.array(lo) + 1e-12, np.array(hi) - 1e-12)
    res = optimize.least_squares(
        lambda p: _stop_model(p, t) - x, p0, bounds=(lo, hi), x_scale="jac", method="trf"
    )
    resid = res.fun
    dof = max(t.size - 4, 1)
    # residual variance, never below the position resolution (a noise-free or rounded
    # track would otherwise get a standard error of ~0 that its last digits overturn)
    s2 = max(float(np.sum(resid**2) / dof), _noise_floor_mm(x) ** 2)
    J = res.jac
    try:
        cov = np.linalg.pinv(J.T @ J) * s2
        se_a = float(np.sqrt(max(cov[2, 2], 0.0)))
    except np.linalg.LinAlgError:  # pragma: no cover
        se_a = float("nan")
    x_stop, t_stop, a, v0 = (float(v) for v in res.x)
    t_release = t_stop - v0 / a
    if t_release < t[0]:
        # release before the first sample: (t0, v0) are not identified separately (any
        # earlier t0 with a larger v0 fits the same); report what the track shows, the
        # speed at its first sample and that sample's time
        t_release = float(t[0])
        v0 = max(a * (t_stop - t_release), 0.0)
    return StoppingResult(
        decel_mm_s2=a,
        se_decel_mm_s2=se_a,
        t_stop_s=t_stop,
        x_stop_mm=sign * x_stop,
        v0_mm_s=sign * v0,
        t_release_s=t_release,
        rmse_mm=float(np.sqrt(np.mean(resid**2))),
        n=int(t.size),
    )


def stop_model_problem(time_s: np.ndarray, position_mm: np.ndarray,
                       fit: StoppingResult) -> str | None:
    """Why the stopping model does not describe this track (None: it does).

    The model (:func:`fit_stopping`) is a body sliding to rest under Coulomb friction:
    along the direction of motion the position never decreases, the speed falls at a
    constant rate to zero and stays zero, and what is left is white tracking noise of sd
    sigma (:func:`position_noise_sd`, at least :data:`POSITION_RESOLUTION_REL` of the
    span). A track is refused, in this order, when

    1. it moves backwards (the drop from its running maximum) by more than
       :data:`REVERSAL_RANGE_FACTOR` noise ranges: back-and-forth motion or oscillation;
    2. its net displacement is within that same bound: no slide to measure (and its
       direction, hence the fit, would flip with the noise);
    3. the residual variance s^2 exceeds sigma^2 by more than :data:`MISFIT_Z` standard
       deviations of the ratio's sampling spread, sqrt(2 / (n - 4) + 3.89 / m) (n
       residuals; m second differences, whose MA(2) correlation gives the 3.89): the
       track has structure the model lacks (a smooth approach, a nudge, a wobble);
    4. the fitted deceleration or rest phase has fewer than :data:`MIN_PHASE_SAMPLES`
       samples (no rest phase: the body is still moving at the end).
    ``time_s``, ``position_mm`` are the arrays the fit was given."""
    order = np.argsort(np.asarray(time_s, dtype=float), kind="stable")
    t = np.asarray(time_s, dtype=float)[order]
    x = np.asarray(position_mm, dtype=float)[order]
    ok = np.isfinite(t) & np.isfinite(x)
    if ok.sum() < 6:
        return f"stopping fit needs >= 6 valid samples, got {int(ok.sum())}"
    xs, ts = x[ok], t[ok]
    sign = -1.0 if xs[-1] < xs[0] else 1.0  # the fit's orientation
    xs, x = sign * xs, sign * x
    sd = position_noise_sd(x)
    sigma = max(sd if np.isfinite(sd) else 0.0, _noise_floor_mm(xs))
    n = int(xs.size)
    bound = REVERSAL_RANGE_FACTOR * _noise_range_k(n) * sigma
    back = float(np.max(np.maximum.accumulate(xs) - xs))
    noise = f"tracking noise sd {sigma:.3g} mm"
    if back > bound:
        return (f"not a stop: the body moves backwards by {back:.3g} mm after moving forward "
                f"(> {bound:.3g} mm, {REVERSAL_RANGE_FACTOR:g} noise ranges at {noise}): "
                "back-and-forth motion or oscillation, not a slide to rest")
    net = float(xs[-1] - xs[0])
    if net <= bound:
        return (f"not a stop: net displacement {net:.3g} mm is within the noise bound "
                f"{bound:.3g} mm ({noise})")
    s2 = float(np.sum((_stop_model([sign * fit.x_stop_mm, fit.t_stop_s, fit.decel_mm_s2,
                                     sign * fit.v0_mm_s], ts) - xs) ** 2) / max(n - 4, 1))
    m = max(int(np.isfinite(x[2:] - 2 * x[1:-1] + x[:-2]).sum()), 1)
    ratio = s2 / sigma**2
    limit = 1.0 + MISFIT_Z * float(np.sqrt(2.0 / max(n - 4, 1) + 3.89 / m))
    if ratio > limit:
        return (f"not a stop: residual sd {np.sqrt(s2):.3g} mm is {np.sqrt(ratio):.3g} x the "
                f"{noise} (limit {np.sqrt(limit):.3g} x): the track does not follow a "
                "constant deceleration to rest")
    n_rest = int(np.sum(ts > fit.t_stop_s))
    n_dec = int(np.sum((ts >= fit.t_release_s) & (ts <= fit.t_stop_s)))
    if n_rest < MIN_PHASE_SAMPLES:
        return (f"not a stop: no rest phase ({n_rest} sample(s) after the fitted stop, "
                f"needs >= {MIN_PHASE_SAMPLES}): the body is still moving at the end of the "
                "recording")
    if n_dec < MIN_PHASE_SAMPLES:
        return (f"not a stop: {n_dec} sample(s) in the deceleration (needs >= "
                f"{MIN_PHASE_SAMPLES}): the deceleration is not resolved")
    return None


@dataclass(frozen=True)
class MuMinusResult:
    """mu- over stopping trials: value (mean of per-trial a / g), CI, bootstrap replicates,
    resistive force (mN) and its CI, method text, number of trials."""

    mu_minus: float
    ci95: tuple[float, float]
    replicates: np.ndarray
    resistive_force_mN: float
    resistive_force_ci95: tuple[float, float]
    n_trials: int
    method: str


def mu_minus_from_trials(
    fits: list[StoppingResult], mass_mg: float, n_boot: int = 2000, seed: int = 0
) -> MuMinusResult:
    """:func:`mu_minus_from_decelerations` of the fits' decelerations and standard errors."""
    return mu_minus_from_decelerations(
        np.array([f.decel_mm_s2 for f in fits], dtype=float),
        np.array([f.se_decel_mm_s2 for f in fits], dtype=float), mass_mg, n_boot, seed)


def mu_minus_from_decelerations(
    decel_mm_s2: np.ndarray, se_decel_mm_s2: np.ndarray, mass_mg: float, n_boot: int = 2000,
    seed: int = 0,
) -> MuMinusResult:
    """Combine per-trial stopping fits (decelerations a_i and their LS standard errors,
    mm/s^2): mu- = mean(a_i) / g, resistive force = mu- m g.

    The estimand is the unweighted mean over trials (the deceleration may depend on the
    initial speed, so weighting by precision would change what is estimated). CI: Student-t
    interval over trials when there are >= 3 (``replicates`` drawn from the same t
    distribution, for ratios); with 1-2 trials the between-trial spread cannot be
    estimated, so replicates come from the per-trial LS normal approximations
    ``N(a_i, se_i^2)`` (stated in ``method``).
    """
    a = np.asarray(decel_mm_s2, dtype=float)
    se = np.asarray(se_decel_mm_s2, dtype=float)
    if a.size == 0:
        raise ValueError("no stopping trials")
    mu = float(np.mean(a) / G_MM_S2)
    rng = np.random.default_rng(seed)
    if a.size >= 3:
        # Student-t interval over trials (a percentile bootstrap of 3-6 trials undercovers);
        # replicates for error propagation are drawn from the same t distribution
        se_mean = float(np.std(a, ddof=1) / np.sqrt(a.size))
        reps = (np.mean(a) + se_mean * rng.standard_t(a.size - 1, n_boot)) / G_MM_S2
        half = float(sps.t.ppf(0.975, a.size - 1)) * se_mean / G_MM_S2
        ci = (mu - half, mu + half)
        method = (
            "constant-deceleration LS fit per trial, mean over trials; CI: Student-t over "
            f"trials (n = {a.size})"
        )
    else:
        draws = a[None, :] + rng.normal(size=(n_boot, a.size)) * se[None, :]
        reps = draws.mean(axis=1) / G_MM_S2
        ci = _percentile_ci(reps, 0.95)
        method = (
            "constant-deceleration LS fit per trial; CI from the LS standard errors "
            f"(normal, {n_boot} draws) because fewer than 3 trials"
        )
    w = weight_mN(mass_mg)
    return MuMinusResult(
        mu_minus=mu,
        ci95=ci,
        replicates=reps,
        resistive_force_mN=float(force_mN(mass_mg, np.mean(a))),
        resistive_force_ci95=(ci[0] * w, ci[1] * w),
        n_trials=int(a.size),
        method=method,
    )


def ratio_ci(
    numerator_reps: np.ndarray, denominator_reps: np.ndarray, level: float = 0.95
) -> tuple[float, float]:
    """Percentile CI of a ratio of two independent estimates from their bootstrap
    replicates (paired by index; both must have the same length)."""
    num = np.asarray(numerator_reps, dtype=float)
    den = np.asarray(denominator_reps, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _percentile_ci(num / den, level)
