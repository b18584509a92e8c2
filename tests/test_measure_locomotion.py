"""Tests of the locomotion estimators on synthetic free and tunnel runs with known truth."""

import numpy as np
import pandas as pd
import pytest

from threep_analysis.measure.locomotion import (
    KINEMATICS_COLUMNS,
    analyze_trial,
    condition_table,
    cycle_averaged_path,
    linear_slope_ci,
    max_condition_speed,
    vertical_sd_mm,
)


def _run(
    seed,
    f_hz,
    mean_speed,
    curvature_per_mm=0.0,
    n_cyc=30,
    sigma=0.01,
    z_sd=0.05,
    lost_frac=0.05,
    heading0=0.4,
):
    """Body moving along a circular arc (or a line) with surge at the drive frequency."""
    rng = np.random.default_rng(seed)
    rate = 20 * f_hz
    n = int(n_cyc * 20)
    t = np.arange(n) / rate
    w = 2 * np.pi * f_hz
    amp = mean_speed * np.pi / (2 * w)  # v = A w |sin| has mean 2 A w / pi
    ph = w * t
    k = np.floor(ph / np.pi)
    s = amp * (2 * k + 1 - np.cos(ph - k * np.pi))
    lateral = 0.03 * np.sin(ph)
    if curvature_per_mm > 0:
        r = 1 / curvature_per_mm
        ang = heading0 + s / r
        cx = -r * np.sin(heading0)
        cy = r * np.cos(heading0)
        x = cx + (r - lateral) * np.sin(ang)
        y = cy - (r - lateral) * np.cos(ang)
    else:
        x = s * np.cos(heading0) - lateral * np.sin(heading0)
        y = s * np.sin(heading0) + lateral * np.cos(heading0)
    z = 1.0 + 0.01 * t + z_sd * np.sqrt(2) * np.sin(2 * ph + 0.3)
    body = np.stack([x, y, z], axis=1) + rng.normal(0, sigma, (n, 3))
    drop = rng.random(n) < lost_frac
    body[drop] = np.nan
    return t, body, s


@pytest.mark.parametrize(
    "seed,f_hz,speed,curv", [(1, 30.0, 10.0, 0.0), (2, 120.0, 60.0, 0.02), (3, 220.0, 90.0, 0.05)]
)
def test_trial_speed_path_and_vertical(seed, f_hz, speed, curv):
    t, body, s_true = _run(seed, f_hz, speed, curv)
    res = analyze_trial("tr", t, body, f_hz, "free", 1.0)
    row = res.row
    assert row["used"] and row["reason"] == ""
    assert row["mean_speed_mm_s"] == pytest.approx(speed, rel=0.03)
    assert row["vertical_sd_mm"] == pytest.approx(0.05, rel=0.15)
    assert row["n_cycles"] == pytest.approx(30, abs=1.0)
    assert list(res.frames.columns) == KINEMATICS_COLUMNS
    # position along the path follows the truth (up to a constant)
    d = res.frames.body_s_mm.to_numpy() - s_true
    ok = np.isfinite(d)
    assert np.std(d[ok][40:-40]) < 0.06
    v = res.frames.body_vel_kf_mm_s.to_numpy()
    assert np.nanmean(v[40:-40]) == pytest.approx(speed, rel=0.05)


def test_unusable_trials_have_reasons():
    t, body, _ = _run(4, 50.0, 20.0, lost_frac=0.7)
    r = analyze_trial("bad", t, body, 50.0)
    assert not r.row["used"] and "tracking lost in" in r.row["reason"]
    t, body, _ = _run(5, 50.0, 20.0, n_cyc=3)
    r = analyze_trial("short", t, body, 50.0)
    assert not r.row["used"] and "too few cycles" in r.row["reason"]


def test_claw_columns_filled():
    t, body, _ = _run(6, 60.0, 30.0)
    claw = body + np.array([5.0, 0.0, -1.0])
    r = analyze_trial("c", t, body, 60.0, claw_front_xyz_mm=claw, claw_rear_xyz_mm=claw)
    assert set(r.frames.claw_front_state.unique()) <= {"stick", "forward", "backward", ""}
    assert r.claw_fractions["claw_front"]["n_known"] > 0


def test_path_mean_speed_not_biased_by_sway_or_noise():
    t, body, _ = _run(7, 80.0, 40.0, sigma=0.02)
    dt = t[1] - t[0]
    p = cycle_averaged_path(body[:, :2], dt, 80.0)
    # naive: mean of |finite-difference velocity| is biased upward by sway and noise
    naive = np.nanmean(np.hypot(*np.gradient(body[:, :2], dt, axis=0).T))
    assert abs(p.mean_speed_mm_s - 40.0) < abs(naive - 40.0)


def test_vertical_sd_removes_trend_and_noise():
    rng = np.random.default_rng(0)
    t = np.arange(2000) / 2000.0
    osc = 0.02 * np.sqrt(2) * np.sin(2 * np.pi * 100 * t)  # sd 0.02 mm at 10 samples/period
    z = 3 * t + osc + rng.normal(0, 0.03, t.size)  # noise larger than the oscillation
    assert vertical_sd_mm(t, z) == pytest.approx(0.02, rel=0.15)
    assert vertical_sd_mm(t, z, noise_sd=0.0) == pytest.approx(np.hypot(0.02, 0.03), rel=0.1)


def test_condition_aggregation_and_summaries():
    rng = np.random.default_rng(8)
    rows = []
    for setup in ("tunnel", "free"):
        for f in (10.0, 50.0, 100.0):
            for k in range(3):
                rows.append(
                    {
                        "trial": f"{setup}{f}{k}",
                        "setup": setup,
                        "amplitude": 1.0,
                        "frequency_hz": f,
                        "mean_speed_mm_s": f * 0.5 + rng.normal(0, 1),
                        "vertical_sd_mm": 0.001 * f + rng.normal(0, 0.005),
                        "n_cycles": 20,
                        "used": True,
                        "reason": "",
                    }
                )
    rows.append(
        {
            "trial": "x",
            "setup": "free",
            "amplitude": 1.0,
            "frequency_hz": 100.0,
            "mean_speed_mm_s": 1000.0,
            "vertical_sd_mm": 0.1,
            "n_cycles": 2,
            "used": False,
            "reason": "too few cycles",
        }
    )
    df = pd.DataFrame(rows)
    ct = condition_table(df)
    assert len(ct) == 6 and (ct.n == 3).all()
    ms = max_condition_speed(df, n_boot=500)
    assert ms["frequency_hz"] == 100.0
    assert ms["ci95"][0] <= 51.0 and ms["ci95"][1] >= 50.0
    assert ms["value"] < 100  # the excluded trial is not used
    sl = linear_slope_ci(df.frequency_hz[df.used], df.vertical_sd_mm[df.used], n_boot=500)
    assert sl["ci95"][0] <= 0.001 <= sl["ci95"][1]


def test_velocities_are_nan_where_the_smoother_only_extrapolates() -> None:
    from threep_analysis.measure.locomotion import mask_unobserved

    v = np.arange(20, dtype=float)
    obs = np.ones(20, bool)
    obs[:2] = False  # leading untracked frames
    obs[8:10] = False  # short gap: bridged
    obs[12:17] = False  # long gap: masked
    obs[19:] = False  # trailing
    out = mask_unobserved(v, obs, max_gap_frames=3)
    assert np.isnan(out[:2]).all() and np.isnan(out[12:17]).all() and np.isnan(out[19:]).all()
    assert np.isfinite(out[2:12]).all() and np.isfinite(out[17:19]).all()
    assert np.isnan(mask_unobserved(v, np.zeros(20, bool), 3)).all()


def test_max_condition_speed_ci_covers_with_two_trials():
    """2 trials per condition: the rescaled within-condition bootstrap keeps the CI of the
    highest condition mean near nominal (a plain resample has half the variance)."""
    import pandas as pd

    from threep_analysis.measure.locomotion import max_condition_speed

    hits, n_sets = 0, 40
    f = np.arange(10.0, 251.0, 20.0)
    for s in range(n_sets):
        rng = np.random.default_rng(900 + s)
        true = 2.0 * f  # the fastest condition (250 Hz) is clear of the others
        rows = [{"trial": f"t{i}{k}", "setup": "free", "amplitude": 1.0, "frequency_hz": fi,
                 "used": True, "mean_speed_mm_s": ti * (1 + rng.normal(0, 0.03))}
                for i, (fi, ti) in enumerate(zip(f, true, strict=True)) for k in range(2)]
        r = max_condition_speed(pd.DataFrame(rows), 1.0, 1000, s)
        hits += r["ci95"][0] <= true.max() <= r["ci95"][1]
    assert hits / n_sets >= 0.85, hits / n_sets
