"""Tests of the friction estimators on synthetic force traces and stopping tracks."""

import numpy as np
import pytest

from threep_analysis.measure.friction import (
    _stop_model,
    cycle_peaks,
    drag_peaks,
    fit_stopping,
    mu_minus_from_trials,
    mu_plus,
    ratio_ci,
)
from threep_analysis.measure.stats import bootstrap_distribution
from threep_analysis.units import G_MM_S2, weight_mN


def _sawtooth(seed, mean_peak, sd_peak, n_peaks=25, rate=1000.0, noise=0.3, stiffness=40.0):
    """Stick-slip: linear rise at `stiffness` mN/s to a random peak, then a 3-sample drop
    to a random floor."""
    rng = np.random.default_rng(seed)
    peaks = rng.normal(mean_peak, sd_peak, n_peaks)
    f = [np.zeros(20)]
    level = 0.0
    for p in peaks:
        n_rise = max(int((p - level) / stiffness * rate), 3)
        f.append(np.linspace(level, p, n_rise))
        floor = p * rng.uniform(0.2, 0.5)
        f.append(np.linspace(p, floor, 4)[1:])
        level = floor
    f.append(np.full(50, level))
    f = np.concatenate(f)
    t = np.arange(f.size) / rate
    return t, f + rng.normal(0, noise, f.size), peaks


@pytest.mark.parametrize("seed,mean,sd", [(1, 21.1, 3.4), (2, 5.0, 1.0), (3, 80.0, 10.0)])
def test_drag_peaks_recovered_any_scale(seed, mean, sd):
    # noise 1 % of the peak; the sampled maxima are biased up by <~2 noise sd on this slow
    # linear rise (the tolerance below covers it)
    t, f, truth = _sawtooth(seed, mean, sd, noise=0.01 * mean)
    res = drag_peaks(t, f)
    # a slip peak much lower than its neighbours can fall below the prominence rule
    assert truth.size - 2 <= res.n <= truth.size
    assert res.mean_mN == pytest.approx(truth.mean(), rel=0.05)
    assert res.sd_mN == pytest.approx(truth.std(ddof=1), rel=0.35)  # low tail truncated


def test_drag_peaks_no_false_peaks_on_noise_ramp():
    rng = np.random.default_rng(9)
    t = np.arange(5000) / 1000.0
    f = 10 * t + rng.normal(0, 0.3, t.size)
    res = drag_peaks(t, f)
    assert res.n <= 1


def _self_pull(seed, f_hz, mean_peak, sd_peak, n_cyc=40, rate=4000.0, noise=0.5):
    rng = np.random.default_rng(seed)
    spc = int(rate / f_hz)
    peaks = np.abs(rng.normal(mean_peak, sd_peak, n_cyc))
    phase = np.arange(spc) / spc
    shape = np.clip(np.sin(2 * np.pi * phase), 0, None) ** 2  # thrust half-cycle
    f = (peaks[:, None] * shape[None, :]).ravel()
    t = np.arange(f.size) / rate
    return t, f + rng.normal(0, noise, f.size), peaks


def test_cycle_peaks_one_per_cycle():
    t, f, truth = _self_pull(4, 80.0, 47.0, 18.0)
    starts, pk = cycle_peaks(t, f, 80.0)
    assert pk.size == truth.size
    assert np.allclose(pk, truth, atol=2.5)
    # a partial last cycle is dropped
    starts2, pk2 = cycle_peaks(t[:-20], f[:-20], 80.0)
    assert pk2.size == truth.size - 1


def test_mu_plus_value():
    assert mu_plus(47.0, 500.0) == pytest.approx(47.0 / weight_mN(500.0))
    assert mu_plus(47.0, 500.0) == pytest.approx(9.6, abs=0.05)


def _stop_track(seed, mu, v0=60.0, rate=1000.0, noise=0.01, t_release=0.05, t_end=0.2):
    rng = np.random.default_rng(seed)
    a = mu * G_MM_S2
    t = np.arange(int(t_end * rate)) / rate
    t_stop = t_release + v0 / a
    x = _stop_model([10.0, t_stop, a, v0], t)
    return t, x + rng.normal(0, noise, t.size), a


@pytest.mark.parametrize("seed,mu", [(1, 0.33), (2, 0.2), (3, 0.5)])
def test_stopping_fit_recovers_deceleration(seed, mu):
    t, x, a = _stop_track(seed, mu)
    r = fit_stopping(t, x)
    assert abs(r.decel_mm_s2 - a) < 3 * r.se_decel_mm_s2
    assert r.se_decel_mm_s2 < 0.1 * a
    assert r.t_release_s == pytest.approx(0.05, abs=0.005)


def test_stopping_fit_track_starts_after_release_and_moves_negative():
    t, x, a = _stop_track(5, 0.33, v0=100.0, t_release=-0.005, rate=2000.0)
    r = fit_stopping(t, -x)
    assert abs(r.decel_mm_s2 - a) < 3 * r.se_decel_mm_s2
    assert r.mu_minus == pytest.approx(0.33, rel=0.05)
    # the release is not in the track: the initial speed is the speed at the first
    # sample (not an extrapolation to an unidentified earlier release)
    assert r.t_release_s == t[0]
    assert abs(r.v0_mm_s) == pytest.approx(100.0 - a * 0.005, rel=0.03)


@pytest.mark.parametrize("v0", [80.0, 180.0, 280.0])
def test_stopping_initial_speed_when_tracking_starts_at_release(v0):
    """Tracked from the release on (as the virtual lab and many rigs do): v0 is the
    launch speed, so deceleration-vs-initial-speed plots use the right abscissa."""
    t, x, a = _stop_track(int(v0), 0.33, v0=v0, t_release=0.0, t_end=0.15, rate=2000.0)
    r = fit_stopping(t, x)
    assert r.v0_mm_s == pytest.approx(v0, rel=0.03)
    assert r.t_release_s == pytest.approx(0.0, abs=0.002)


def test_mu_minus_over_trials_ci_and_asymmetry():
    hits = 0
    for rep in range(20):
        fits = []
        for k in range(5):
            rng = np.random.default_rng(1000 * rep + k)
            mu_k = 0.33 * (1 + rng.normal(0, 0.1))  # trial-to-trial variation
            t, x, _ = _stop_track(1000 * rep + k + 7, mu_k)
            fits.append(fit_stopping(t, x))
        res = mu_minus_from_trials(fits, 500.0, n_boot=500, seed=rep)
        hits += res.ci95[0] <= 0.33 <= res.ci95[1]
    assert hits >= 15
    assert res.resistive_force_mN == pytest.approx(res.mu_minus * weight_mN(500.0))
    # asymmetry ratio CI from independent replicates
    peaks = np.random.default_rng(3).normal(47, 18, 40)
    num = bootstrap_distribution(peaks, np.mean, 500, seed=1) / weight_mN(500.0)
    lo, hi = ratio_ci(num, res.replicates)
    point = peaks.mean() / weight_mN(500.0) / res.mu_minus
    assert lo < point < hi


def test_mu_minus_few_trials_uses_ls():
    t, x, _ = _stop_track(11, 0.33)
    res = mu_minus_from_trials([fit_stopping(t, x)], 500.0, n_boot=300)
    assert "LS" in res.method and res.ci95[0] < res.mu_minus < res.ci95[1]
