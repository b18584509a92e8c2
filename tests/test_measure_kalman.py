"""Tests of the constant-acceleration Kalman/RTS smoother on synthetic tracks with known truth."""

import numpy as np
import pytest

from threep_analysis.measure.kalman import (
    KalmanSmoother,
    jerk_psd_whittle,
    measurement_sd_mm,
    smooth_ca,
)


def _abs_sine_track(f_hz, amp_mm, v0_mm_s, sigma_mm, seed, duration_s=2.0, n_gaps=5):
    """Body with v = v0 + A w |sin w t| sampled at 20x the drive frequency, NaN runs."""
    rng = np.random.default_rng(seed)
    fps = 20.0 * f_hz
    dt = 1.0 / fps
    n = int(duration_s * fps)
    t = np.arange(n) * dt
    w = 2.0 * np.pi * f_hz
    ph = w * t
    k = np.floor(ph / np.pi)
    x = v0_mm_s * t + amp_mm * (2.0 * k + 1.0 - np.cos(ph - k * np.pi))
    v = v0_mm_s + amp_mm * w * np.abs(np.sin(ph))
    y = x + rng.normal(0.0, sigma_mm, n)
    gaps = np.zeros(n, bool)
    for _ in range(n_gaps):
        i = int(rng.integers(20, n - 40))
        gaps[i : i + int(rng.integers(2, 15))] = True
    y[gaps] = np.nan
    return dt, x, v, y, gaps


@pytest.mark.parametrize("f_hz,amp_mm,seed", [(30.0, 0.2, 11), (90.0, 0.25, 12), (200.0, 0.1, 13)])
def test_velocity_and_noise_recovery(f_hz, amp_mm, seed):
    sigma = 0.01
    dt, x, v, y, gaps = _abs_sine_track(f_hz, amp_mm, 5.0, sigma, seed)
    res = smooth_ca(y, dt)
    # measurement noise estimated within 20 % of the truth
    assert abs(res.measurement_sd_mm - sigma) / sigma < 0.2
    core = slice(40, -40)
    err = res.velocity_mm_s[core] - v[core]
    rmse = np.sqrt(np.mean(err**2))
    vamp = amp_mm * 2 * np.pi * f_hz
    # |sin| has velocity kinks twice per cycle: allow 20 % of the oscillation amplitude
    assert rmse < 0.2 * vamp
    # mean speed is unbiased to well under 1 %
    assert abs(np.mean(res.velocity_mm_s[core]) - np.mean(v[core])) < 0.01 * np.mean(v)
    # the smoother beats the central finite difference of the raw positions
    fd = np.gradient(y, dt)
    ok = np.isfinite(fd)
    ok[:40] = ok[-40:] = False
    assert np.sqrt(np.mean((res.velocity_mm_s[ok] - v[ok]) ** 2)) < np.sqrt(
        np.mean((fd[ok] - v[ok]) ** 2)
    )
    # through the gaps the reported position sd grows and honestly covers the error
    z = np.abs(res.position_mm[gaps] - x[gaps]) / res.position_sd_mm[gaps]
    assert np.mean(z < 2.5) > 0.8
    assert np.median(res.position_sd_mm[gaps]) > np.median(res.position_sd_mm[~gaps])


def test_whittle_q_near_likelihood_optimum():
    """The Whittle q is within a decade of the q maximising the time-domain likelihood."""
    rng = np.random.default_rng(5)
    dt = 1e-3
    n = 3000
    t = np.arange(n) * dt
    x = 5 * t + 0.2 * np.sin(2 * np.pi * 7 * t)
    y = x + rng.normal(0, 0.01, n)
    r = measurement_sd_mm(y) ** 2
    q_w = jerk_psd_whittle(y, dt, r)
    grid = 10.0 ** np.arange(2.0, 12.0, 0.25)
    ll = [smooth_ca(y, dt, np.sqrt(r), q).loglik for q in grid]
    q_ml = grid[int(np.argmax(ll))]
    assert abs(np.log10(q_w) - np.log10(q_ml)) < 1.0


def test_constant_velocity_sd_is_calibrated():
    """On a straight-line track the reported velocity sd matches the actual error scale."""
    errs, sds = [], []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        dt = 1e-3
        n = 1000
        v = 12.0
        y = v * np.arange(n) * dt + rng.normal(0, 0.02, n)
        res = smooth_ca(y, dt)
        errs.append(res.velocity_mm_s[n // 2] - v)
        sds.append(res.velocity_sd_mm_s[n // 2])
    ratio = np.std(errs) / np.mean(sds)
    assert 0.5 < ratio < 2.0


def test_estimator_api_and_score():
    dt, x, v, y, _ = _abs_sine_track(60.0, 0.2, 5.0, 0.01, 21)
    _, _, _, y2, _ = _abs_sine_track(60.0, 0.2, 5.0, 0.01, 22)
    ks = KalmanSmoother(dt_s=dt).fit(y)
    assert ks.velocity_.shape == y.shape
    good = ks.score(y2)
    # a badly mis-specified measurement noise scores worse on held-out data
    bad = KalmanSmoother(dt_s=dt, measurement_sd=0.2, jerk_psd=ks.jerk_psd_).fit(y)
    assert good > bad.score(y2)


def test_all_nan_and_short():
    res = smooth_ca(np.full(10, np.nan), 1e-3)
    assert np.all(np.isnan(res.velocity_mm_s))
    res = smooth_ca(np.array([0.0, 0.1, 0.2, np.nan, 0.4]), 1e-3)
    assert np.all(np.isfinite(res.position_mm))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_steady_state_kernel_matches_reference(seed):
    """The steady-state shortcut changes nothing beyond round-off (gaps, NaN ends)."""
    from threep_analysis.measure.kalman import _ca_rts, _ca_rts_reference

    rng = np.random.default_rng(seed)
    n, dt = 3000, 1 / 2000
    y = np.cumsum(np.cumsum(rng.normal(0, 0.01, n))) * 0.01 + rng.normal(0, 0.01, n)
    for _ in range(10):
        i = int(rng.integers(0, n - 30))
        y[i : i + int(rng.integers(1, 25))] = np.nan
    y[:5] = np.nan
    y[-4:] = np.nan
    q = 10.0 ** rng.uniform(6, 14)
    a, pa, b, pb = (np.empty((n, 3)) for _ in range(4))
    la = _ca_rts(y, dt, q, 1e-4, a, pa)
    lb = _ca_rts_reference(y, dt, q, 1e-4, b, pb)
    assert la == pytest.approx(lb, rel=1e-10)
    # the first frames carry the diffuse prior (round-off dominated in both)
    sl = slice(8, None)
    assert np.allclose(a[sl], b[sl], rtol=1e-7, atol=1e-9)
    assert np.allclose(pa[sl, :2], pb[sl, :2], rtol=1e-6)


# --------------------------------------------------------------------------------------
# speed-ups that must not change any number (compared with the numpy code they replace)


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def test_median_exact_is_np_median():
    from threep_analysis.measure.kalman import median_exact

    rng = np.random.default_rng(5)
    for m in [1, 2, 3, 4, 7, 10, 101, 1000, 3999]:
        a = rng.normal(0, 1, m) * 10.0 ** rng.uniform(-3, 3, m)
        assert _same_bits(median_exact(a.copy()), np.median(a)), m
        a[rng.integers(0, m)] = np.nan  # a NaN anywhere gives NaN, as np.median does
        assert np.isnan(median_exact(a)) and np.isnan(np.median(a))
    ties = np.array([1.0, 2.0, 2.0, 3.0])
    assert median_exact(ties) == np.median(ties) == 2.0
    assert np.isnan(median_exact(np.empty(0)))


def _welch_reference(y, seg):
    """The numpy Welch periodogram of diff^3 that _welch_d3 replaced (valid runs cut into
    whole segments from their start)."""
    d3 = np.diff(y, n=3)
    padded = np.concatenate(([False], np.isfinite(d3), [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]
    rows = [d3[s + k * seg: s + (k + 1) * seg] for s, e in zip(starts, ends, strict=True)
            for k in range((e - s) // seg)]
    if not rows:
        return np.empty(0), np.empty(0), 0
    block = np.array(rows)
    win = np.hanning(seg)
    spec = np.abs(np.fft.rfft(block * win, axis=1)) ** 2 / np.sum(win**2)
    omega = 2.0 * np.pi * np.arange(spec.shape[1]) / seg
    return omega[1:], spec.mean(axis=0)[1:], int(block.shape[0])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_welch_segments_match_numpy_reference(seed):
    from threep_analysis.measure.kalman import _welch_d3

    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 5000))
    y = np.cumsum(rng.normal(0, 1, n))
    y[rng.random(n) < rng.uniform(0, 0.05)] = np.nan
    if seed == 3:
        y[: n // 2] = np.nan
    for seg in (16, 32, 128):
        got = _welch_d3(y, seg)
        ref = _welch_reference(y, seg)
        assert got[2] == ref[2]
        assert _same_bits(got[0], ref[0]) and _same_bits(got[1], ref[1])
    assert _welch_d3(np.full(10, np.nan), 16)[2] == 0


def test_smooth_without_loglik_or_sd_changes_nothing_else():
    rng = np.random.default_rng(8)
    dt, _, _, y, _ = _abs_sine_track(60.0, 0.2, 5.0, 0.01, 8)
    y[rng.random(y.size) < 0.03] = np.nan
    a = smooth_ca(y, dt)
    b = smooth_ca(y, dt, compute_loglik=False)
    c = smooth_ca(y, dt, compute_loglik=False, compute_sd=False)
    assert np.isfinite(a.loglik) and np.isnan(b.loglik) and np.isnan(c.loglik)
    for f in ("position_mm", "velocity_mm_s", "accel_mm_s2", "position_sd_mm",
              "velocity_sd_mm_s"):
        assert _same_bits(getattr(a, f), getattr(b, f)), f
    for f in ("position_mm", "velocity_mm_s", "accel_mm_s2"):
        assert _same_bits(getattr(a, f), getattr(c, f)), f
    assert np.isnan(c.position_sd_mm).all() and np.isnan(c.velocity_sd_mm_s).all()
    assert np.isfinite(a.velocity_sd_mm_s).all()
    for r in (b, c):
        assert a.measurement_sd_mm == r.measurement_sd_mm and a.jerk_psd == r.jerk_psd


def test_compiled_sd_and_any_finite_equal_numpy():
    from threep_analysis.measure.kalman import _any_finite, _sd_from_var

    rng = np.random.default_rng(2)
    ps = rng.normal(0, 1, (500, 3)) * 10.0 ** rng.uniform(-8, 4, (500, 3))
    ps[:6, :2] = [[-0.0, 0.0], [np.nan, -1.0], [np.inf, -np.inf], [0.0, -0.0],
                  [-1e-300, 5e-324], [np.nan, np.nan]]
    a, b = _sd_from_var(ps)
    for got, j in ((a, 0), (b, 1)):
        with np.errstate(invalid="ignore"):
            want = np.sqrt(np.maximum(ps[:, j], 0.0))
        assert got.flags.c_contiguous
        assert np.array_equal(np.isnan(got), np.isnan(want))
        ok = ~np.isnan(want)
        assert np.array_equal(got[ok].view(np.int64), want[ok].view(np.int64))
    for y in (np.full(5, np.nan), np.array([np.nan, np.inf, 1.0]), np.array([np.inf]),
              np.empty(0), np.array([-np.inf, np.nan])):
        assert _any_finite(y) == bool(np.any(np.isfinite(y)))
