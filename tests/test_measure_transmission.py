"""Tests of the transmission estimators on synthetic bench and sweep data."""

import numpy as np
import pytest

from threep_analysis.measure.transmission import (
    EffectiveLengthFit,
    _eq3,
    amplitude_flatness,
    output_amplitude,
    output_displacement_mm,
    periodic_fit,
)


def test_eq3_values():
    # at zero input no output; small-input gain L cos a0 / (L sin a0) = cot a0
    assert output_displacement_mm(np.array([0.0]), 5.0, 10.0)[0] == pytest.approx(0.0, abs=1e-12)
    li = 1e-6
    gain = output_displacement_mm(np.array([li]), 5.0, 10.0)[0] / li
    assert gain == pytest.approx(1 / np.tan(np.deg2rad(10.0)), rel=1e-4)
    # geometric identity: (L cos a0 - Li)^2 + (L sin a0 + Lo)^2 = L^2
    li = np.linspace(-0.07, 0.5, 11)
    lo = output_displacement_mm(li, 5.0, 10.0)
    a0 = np.deg2rad(10.0)
    assert np.allclose((5 * np.cos(a0) - li) ** 2 + (5 * np.sin(a0) + lo) ** 2, 25.0)


def _bench(seed, ratio, n_trials=2, sigma=0.004, rate=2000.0, f=20.0):
    rng = np.random.default_rng(seed)
    li_all, lo_all, g_all, t_all = [], [], [], []
    for k in range(n_trials):
        t = np.arange(int(rate / f * 5)) / rate
        li = 0.125 * (0.5 + 0.5 * k) * (1 - np.cos(2 * np.pi * f * t))
        lo = _eq3(li, 5.0 * ratio, 10.0) + rng.uniform(-0.05, 0.05)  # unknown offset
        li_all.append(li + rng.normal(0, sigma, li.size))
        t_all.append(t)
        lo_all.append(lo + rng.normal(0, sigma, li.size))
        g_all.append(np.full(li.size, f"t{k}"))
    return (
        np.concatenate(li_all),
        np.concatenate(lo_all),
        np.concatenate(g_all),
        np.concatenate(t_all),
        f,
    )


@pytest.mark.parametrize("seed,ratio", [(1, 0.6), (2, 0.5), (3, 0.75)])
def test_effective_length_recovery(seed, ratio):
    li, lo, g, t, f = _bench(seed, ratio)
    fit = EffectiveLengthFit(alpha0_deg=10, link_length_mm=5, n_boot=300, seed=seed)
    fit.fit(li, lo, groups=g, time_s=t, frequency_hz=f)
    assert fit.ci95_[0] <= ratio <= fit.ci95_[1]
    assert abs(fit.ratio_ - ratio) < 0.05
    assert fit.ci95_[1] - fit.ci95_[0] < 0.1
    li2, lo2, _, t2, _ = _bench(seed + 10, ratio, n_trials=1)
    assert fit.score(periodic_fit(t2, li2, f), lo2) > 0.9


@pytest.mark.slow
def test_effective_length_ci_coverage():
    hits = 0
    n_sim = 30
    for seed in range(n_sim):
        li, lo, g, t, f = _bench(200 + seed, 0.6, sigma=0.01)
        fit = EffectiveLengthFit(n_boot=200, seed=seed).fit(li, lo, g, t, f)
        hits += fit.ci95_[0] <= 0.6 <= fit.ci95_[1]
    assert hits / n_sim >= 0.8


def test_raw_input_regression_is_biased_and_denoising_fixes_it():
    """Errors in variables: with a noisy input the plain fit is biased low."""
    raw, den = [], []
    for seed in range(8):
        li, lo, g, t, f = _bench(400 + seed, 0.6, sigma=0.02)
        raw.append(EffectiveLengthFit(n_boot=20).fit(li, lo, g).ratio_)
        den.append(EffectiveLengthFit(n_boot=20).fit(li, lo, g, t, f).ratio_)
    assert abs(np.mean(den) - 0.6) < abs(np.mean(raw) - 0.6)


def test_output_amplitude_per_cycle():
    rng = np.random.default_rng(7)
    f = 100.0
    rate = 20 * f
    t = np.arange(int(rate * 0.3)) / rate
    li = 0.125 * (1 - np.cos(2 * np.pi * f * t))
    lo = _eq3(li, 3.0, 10.0)
    true_amp = 0.5 * _eq3(np.array([0.25]), 3.0, 10.0)[0]
    y = lo + rng.normal(0, 0.01, t.size)
    y[5:8] = np.nan
    amp = output_amplitude(t, y, f)
    good = amp[np.isfinite(amp)]
    assert good.size >= 25
    assert abs(np.mean(good) - true_amp) / true_amp < 0.02
    # raw half peak-to-peak is biased upward by noise; the fit is much less biased
    raw = 0.5 * (np.nanmax(y[:20]) - np.nanmin(y[:20]))
    assert abs(np.mean(good) - true_amp) < abs(raw - true_amp) + 0.005


def _sweep(seed, slope_rel_per_100hz, n_rep=2):
    rng = np.random.default_rng(seed)
    fu = np.arange(10.0, 251.0, 20.0)
    f = np.repeat(fu, n_rep)
    amp = 0.4 * (1 + slope_rel_per_100hz * (f - 130.0) / 100.0)
    a = amp * (1 + rng.normal(0, 0.02, f.size))
    ids = np.array([f"s{i}" for i in range(f.size)])
    return f, a, ids


@pytest.mark.parametrize("seed,slope", [(1, 0.0), (2, 0.05), (3, -0.08)])
def test_flatness_recovery(seed, slope):
    f, a, ids = _sweep(seed, slope)
    res = amplitude_flatness(f, a, ids, n_boot=500, seed=seed)
    lo, hi = res.rel_slope_ci95
    assert lo <= slope <= hi
    assert hi - lo < 0.05
    assert res.max_rel_deviation >= 0
    assert res.mean_amplitude_ci95[0] <= 0.4 <= res.mean_amplitude_ci95[1]
    assert res.n_trials == f.size
