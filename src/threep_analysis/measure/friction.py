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
    noise_k: float = 3.0,
    rel_prominence: float = 0.3,
) -> PeakSet:
    """Stick-slip peaks of a slow-drag trace (slow rise, then a sudden drop).

    A peak is a local maximum whose topographic prominence (height above the higher of the
    two lowest points separating it from higher peaks, scipy's definition) exceeds a
    data-driven threshold ``max(noise_k * sigma, rel_prominence * F95)``: ``sigma`` is the
    trace's robust noise sd (MAD of first differences, insensitive to the slips) and
    ``F95`` its 95th-percentile force, the typical peak level. The first rule rejects
    noise wiggles on flat, noise-only traces (it is only a floor: sigma also contains the
    trace's own sample-to-sample roughness, so a high ``noise_k`` would raise the threshold
    above the second rule and drop genuine low peaks -- +3.5 % bias with 6 on a
    virtual-lab set); the second rejects micro-slips that release less than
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
    thr = max(noise_k * max(sigma, 1e-12), rel_prominence * float(np.percentile(f, 95)))
    idx, props = signal.find_peaks(f, prominence=thr)
    if idx.size == 0:
        return PeakSet(np.empty(0), np.empty(0), float(thr), sigma)
    value = f[idx]
    return PeakSet(t[idx], value, float(thr), sigma)


def cycle_peaks(
    time_s: np.ndarray, force_mN_: np.ndarray, frequency_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Peak force (mN) of every complete actuation cycle of a self-pull trace.

    The trace is windowed by drive periods (cycle ``k`` is ``floor(t f) == k``, with the
    first sample's phase as origin); the first and last windows are dropped when they are
    not fully covered. Returns (cycle start times in s, peak forces in mN). Vectorised
    (``np.maximum.reduceat``).
    """
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_mN_, dtype=float)
    ok = np.isfinite(t) & np.isfinite(f)
    t, f = t[ok], f[ok]
    if t.size < 2:
        return np.empty(0), np.empty(0)
    ph = (t - t[0]) * frequency_hz
    cyc = np.floor(ph + 1e-9).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(cyc) != 0])
    peaks = np.maximum.reduceat(f, starts)
    cyc_id = cyc[starts]
    dt = float(np.median(np.diff(t)))
    complete = np.ones(starts.size, bool)
    # last cycle complete only if the trace reaches within one sample of its end
    if (cyc_id[-1] + 1) - ph[-1] > 1.01 * dt * frequency_hz:
        complete[-1] = False
    # also require a full sample count (robust to gaps)
    counts = np.diff(np.r_[starts, t.size])
    full = np.median(counts)
    complete &= counts >= 0.9 * full
    return t[0] + cyc_id[complete] / frequency_hz, peaks[complete]


def mu_plus(peak_force_mN: float, mass_mg: float) -> float:
    """Propulsive friction coefficient: peak claw force (mN) / body weight (mN)."""
    return float(peak_force_mN / weight_mN(mass_mg))


# --------------------------------------------------------------------------------------
# stopping: constant deceleration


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
    ``rmse_mm``, ``n`` samples used."""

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


def fit_stopping(time_s: np.ndarray, position_mm: np.ndarray) -> StoppingResult:
    """Fit x(t) of a body sliding to rest with constant deceleration (least squares).

    Model: constant speed v0 until release t0, then x = x0 + v0 (t - t0) - a (t - t0)^2 / 2
    until t_stop = t0 + v0 / a, then constant. The stop time (and release time) are fitted
    jointly with a (bounded trust-region LS, parameters x_stop, t_stop, a, v0). When the
    track starts after the release the cruise branch is simply unused. ``position_mm`` is
    the position along the direction of motion; NaN samples are ignored.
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
    # initial guesses: stop when 99 % of the travel is reached; a from v0^2 = 2 a d
    reach = x - x[0]
    i_stop = int(np.argmax(reach >= 0.99 * reach[-1]))
    t_stop0 = t[min(i_stop + 1, t.size - 1)]
    n_head = max(3, t.size // 10)
    v_head = np.polyfit(t[:n_head], x[:n_head], 1)[0]
    v_head = max(v_head, span / max(t_stop0 - t[0], 1e-9))
    a0 = max(v_head**2 / (2 * max(x.max() - x[0], 1e-9)), 1e-6)
    p0 = [x[-1], t_stop0, a0, v_head]
    dur = t[-1] - t[0]
    lo = [x.min() - span, t[0], 1e-9, 0.0]
    hi = [x.max() + span, t[-1] + dur, np.inf, np.inf]
    p0 = np.clip(p0, np.array(lo) + 1e-12, np.array(hi) - 1e-12)
    res = optimize.least_squares(
        lambda p: _stop_model(p, t) - x, p0, bounds=(lo, hi), x_scale="jac", method="trf"
    )
    resid = res.fun
    dof = max(t.size - 4, 1)
    s2 = float(np.sum(resid**2) / dof)
    J = res.jac
    try:
        cov = np.linalg.pinv(J.T @ J) * s2
        se_a = float(np.sqrt(max(cov[2, 2], 0.0)))
    except np.linalg.LinAlgError:  # pragma: no cover
        se_a = float("nan")
    x_stop, t_stop, a, v0 = (float(v) for v in res.x)
    return StoppingResult(
        decel_mm_s2=a,
        se_decel_mm_s2=se_a,
        t_stop_s=t_stop,
        x_stop_mm=sign * x_stop,
        v0_mm_s=sign * v0,
        t_release_s=t_stop - v0 / a,
        rmse_mm=float(np.sqrt(np.mean(resid**2))),
        n=int(t.size),
    )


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
    """Combine per-trial stopping fits: mu- = mean(a_i) / g, resistive force = mu- m g.

    The estimand is the unweighted mean over trials (the deceleration may depend on the
    initial speed, so weighting by precision would change what is estimated). CI: Student-t
    interval over trials when there are >= 3 (``replicates`` drawn from the same t
    distribution, for ratios); with 1-2 trials the between-trial spread cannot be
    estimated, so replicates come from the per-trial LS normal approximations
    ``N(a_i, se_i^2)`` (stated in ``method``).
    """
    a = np.array([f.decel_mm_s2 for f in fits], dtype=float)
    se = np.array([f.se_decel_mm_s2 for f in fits], dtype=float)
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
