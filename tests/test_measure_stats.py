"""Tests of bootstrap CIs, the two-breakpoint fit and dip detection on synthetic data."""

import numpy as np
import pandas as pd
import pytest

from threep_analysis.measure.stats import (
    bootstrap_breakpoints,
    bootstrap_ci,
    detect_dips_pooled,
    fit_two_breakpoints,
)


def _speed_curve(f, f1=100.0, f2=170.0, s1=0.5, s3=0.4, c=2.0):
    return c + s1 * np.minimum(f, f1) + s3 * np.maximum(f - f2, 0.0)


def test_bootstrap_ci_covers_mean():
    hits = 0
    for seed in range(60):
        x = np.random.default_rng(seed).normal(3.0, 1.0, 30)
        lo, hi = bootstrap_ci(x, np.mean, n_boot=1000, seed=seed)
        hits += lo <= 3.0 <= hi
    assert 0.85 <= hits / 60 <= 1.0


def test_bootstrap_ci_other_statistic_and_deterministic():
    x = np.random.default_rng(1).normal(0, 2, 50)
    a = bootstrap_ci(x, np.std, seed=3)
    b = bootstrap_ci(x, np.std, seed=3)
    assert a == b and a[0] < np.std(x) < a[1]


def test_two_breakpoints_exact_on_noise_free():
    f = np.arange(10.0, 251.0, 10.0)
    y = _speed_curve(f, 93.0, 177.0)
    fit = fit_two_breakpoints(f, y)
    assert fit.f1_hz == pytest.approx(93.0, abs=0.5)
    assert fit.f2_hz == pytest.approx(177.0, abs=0.5)
    assert fit.slopes[1] == pytest.approx(0.0, abs=1e-3)
    assert fit.rss < 1e-6
    assert np.allclose(fit.predict(f), y, atol=1e-3)


@pytest.mark.parametrize("seed,f1,f2", [(1, 100.0, 170.0), (2, 80.0, 150.0), (3, 110.0, 190.0)])
def test_breakpoint_bootstrap_recovers_truth(seed, f1, f2):
    rng = np.random.default_rng(seed)
    f = np.repeat(np.arange(10.0, 251.0, 10.0), 3)
    y = _speed_curve(f, f1, f2) + rng.normal(0, 2.0, f.size)
    bb = bootstrap_breakpoints(f, y, n_boot=400, seed=seed)
    lo1, hi1 = bb.f1_ci95
    lo2, hi2 = bb.f2_ci95
    assert lo1 <= f1 <= hi1
    assert lo2 <= f2 <= hi2
    assert hi1 - lo1 < 60 and hi2 - lo2 < 60  # informative, not the whole range
    assert bb.replicates_hz.shape == (400, 2)


def test_breakpoints_singleton_frequencies_get_noise():
    rng = np.random.default_rng(4)
    f = np.concatenate([np.arange(10.0, 251.0, 10.0), np.arange(10.0, 251.0, 20.0)])
    y = _speed_curve(f) + rng.normal(0, 2.0, f.size)
    bb = bootstrap_breakpoints(f, y, n_boot=200, seed=1)
    assert bb.singletons > 0
    assert bb.f1_ci95[1] > bb.f1_ci95[0]


def test_two_breakpoints_too_few_frequencies():
    with pytest.raises(ValueError):
        fit_two_breakpoints(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0]))


def _condition_stats(f_unique, y, f):
    mean = np.array([y[f == u].mean() for u in f_unique])
    sd = np.array([y[f == u].std(ddof=1) for u in f_unique])
    n = np.array([np.sum(f == u) for u in f_unique])
    return mean, sd, n


def _table(fu, mean, sd, n):
    return pd.DataFrame({"frequency_hz": fu, "mean": mean, "sd": sd, "n": n})


def detect_dips(fu, mean, sd, n, min_rel_depth=0.0):
    """Pooled rows of the dip test on a single curve."""
    res = detect_dips_pooled({"a": _table(fu, mean, sd, n)}, min_rel_depth=min_rel_depth)
    return res[res.curve == "pooled"].reset_index(drop=True)


def test_detect_dip_at_50hz():
    found = 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        fu = np.arange(10.0, 251.0, 10.0)
        f = np.repeat(fu, 4)
        truth = _speed_curve(f)
        truth[f == 50.0] *= 0.4  # a sharp resonance dip
        y = truth * (1 + rng.normal(0, 0.08, f.size))
        res = detect_dips(fu, *_condition_stats(fu, y, f))
        flagged = res.loc[res.dip, "frequency_hz"].tolist()
        found += flagged == [50.0]
    assert found >= 8


def test_detect_dip_on_steep_rise_not_below_left_neighbour():
    """A resonance dip on a steep rise can stay above the lower-frequency neighbour."""
    fu = np.arange(10.0, 251.0, 10.0)
    f = np.repeat(fu, 3)
    rng = np.random.default_rng(3)
    truth = _speed_curve(f, s1=2.0)
    truth[f == 50.0] -= 0.12 * truth[f == 50.0]  # 50 Hz still above 40 Hz
    y = truth + rng.normal(0, 1.0, f.size)
    mean, sd, n = _condition_stats(fu, y, f)
    assert mean[fu == 50.0][0] > mean[fu == 40.0][0]
    res = detect_dips(fu, mean, sd, n)
    assert res.loc[res.dip, "frequency_hz"].tolist() == [50.0]


def test_detect_dips_false_positive_rate():
    """Noise only, with breakpoints (a convex kink at f2): family-wise rate <= ~alpha."""
    fu = np.arange(10.0, 251.0, 10.0)
    f = np.repeat(fu, 3)
    n_any = 0
    n_sim = 300
    for seed in range(n_sim):
        rng = np.random.default_rng(1000 + seed)
        y = _speed_curve(f) + rng.normal(0, 3.0, f.size)
        res = detect_dips(fu, *_condition_stats(fu, y, f))
        n_any += bool(res.dip.any())
    assert n_any / n_sim < 0.08


def test_detect_dips_untestable_points():
    res = detect_dips(
        np.array([10.0, 20, 30, 40]),
        np.array([5.0, 1, 5, 5]),
        np.array([1.0, 1, 1, 1]),
        np.array([1, 1, 1, 1]),
    )
    assert not res.dip.any() and res.p.isna().all()


def _two_setups(seed, depth_tunnel, depth_free, noise=0.04, shallow_at=None):
    rng = np.random.default_rng(seed)
    fu = np.arange(10.0, 251.0, 10.0)
    f = np.repeat(fu, 3)
    out = {}
    for name, depth, scale in (("tunnel", depth_tunnel, 1.0), ("free", depth_free, 1.1)):
        truth = scale * _speed_curve(f, s1=2.0)
        truth[f == 50.0] *= 1 - depth
        if shallow_at is not None:
            truth[f == shallow_at] *= 0.97
        y = truth * (1 + rng.normal(0, noise, f.size))
        out[name] = _table(fu, *_condition_stats(fu, y, f))
    return out


def test_pooled_dip_shared_by_setups_found():
    found = 0
    for seed in range(20):
        res = detect_dips_pooled(_two_setups(seed, 0.15, 0.15))
        pooled = res[res.curve == "pooled"]
        found += pooled.loc[pooled.dip, "frequency_hz"].tolist() == [50.0]
    assert found >= 17
    # per-setup rows are reported too, and the pooled depth is their mean
    row = res[(res.frequency_hz == 50.0)]
    per = row[row.curve != "pooled"].rel_depth.mean()
    assert row[row.curve == "pooled"].rel_depth.iloc[0] == pytest.approx(per)


def test_pooled_dip_effect_size_floor():
    """A shallow (3 %) but precisely measured depression is not a resonance dip at 5 %."""
    sets = _two_setups(1, 0.0, 0.0, noise=0.002, shallow_at=120.0)
    lax = detect_dips_pooled(sets, min_rel_depth=0.0)
    strict = detect_dips_pooled(sets, min_rel_depth=0.05)
    assert 120.0 in lax.loc[(lax.curve == "pooled") & lax.dip, "frequency_hz"].tolist()
    assert not strict.loc[strict.curve == "pooled", "dip"].any()


def test_pooled_dip_false_positive_rate_two_setups():
    n_any = 0
    for seed in range(200):
        res = detect_dips_pooled(_two_setups(500 + seed, 0.0, 0.0, noise=0.06), min_rel_depth=0.0)
        n_any += bool(res.dip.any())
    assert n_any / 200 < 0.08


def test_breakpoint_ci_coverage_two_trials_per_frequency():
    """With 2 trials per frequency a plain bootstrap over trials has (n-1)/n = 1/2 of the
    sampling variance; the rescaled resample keeps the coverage near nominal."""
    fu = np.arange(10.0, 251.0, 10.0)
    f = np.repeat(fu, 2)
    hits = np.zeros(2)
    n_sets = 24
    for s in range(n_sets):
        rng = np.random.default_rng(7000 + s)
        f1, f2 = rng.uniform(80, 120), rng.uniform(150, 190)
        truth = 2 + 4 * np.minimum(f, f1) + 2 * np.maximum(f - f2, 0)
        y = truth * (1 + rng.normal(0, 0.04, f.size))
        bb = bootstrap_breakpoints(f, y, n_boot=250, seed=s)
        hits += [bb.f1_ci95[0] <= f1 <= bb.f1_ci95[1], bb.f2_ci95[0] <= f2 <= bb.f2_ci95[1]]
    assert (hits / n_sets >= 0.8).all(), hits / n_sets
