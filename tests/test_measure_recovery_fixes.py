"""Regression tests of the estimator fixes found by the recovery validation: self-pull
cycle peaks that straddle a cycle boundary, and the stopping fit of a robot that cruises
before it decelerates."""

import numpy as np
import pytest

from threep_analysis.measure.friction import _stop_model, cycle_peak_set, fit_stopping
from threep_analysis.units import G_MM_S2


def _jittered_pulls(seed, f_hz=80.0, spc=64, n_cyc=60, phase0=0.9, jitter=0.06, noise=0.05):
    """One half-sine pull spike (0.4 period wide) per cycle, centred near ``phase0`` of
    the drive period, so many spikes straddle the phase-0 boundary (where the first
    sample is). Returns t, force, spike peak values, spike peak times."""
    rng = np.random.default_rng(seed)
    n = n_cyc * spc
    t = np.arange(n) / (spc * f_hz)
    f = np.zeros(n)
    heights = rng.uniform(20.0, 70.0, n_cyc)
    centres = (np.arange(n_cyc) + phase0 + rng.uniform(-jitter, jitter, n_cyc)) / f_hz
    width = 0.4 / f_hz
    for h, c in zip(heights, centres, strict=True):  # per spike, not per frame
        x = (t - c) / width + 0.5
        m = (x > 0) & (x < 1)
        f[m] += h * np.sin(np.pi * x[m])
    return t, f + rng.normal(0, noise, n), heights, centres


def test_drive_windows_report_peak_times():
    """Default drive-period windows: the reported time is where the window maximum is."""
    t, f, _, _ = _jittered_pulls(4, phase0=0.5, jitter=0.02)
    r = cycle_peak_set(t, f, 80.0)
    i = np.searchsorted(t, r.time_s)
    assert np.all(np.isfinite(r.time_s)) and r.time_s.size == r.force_mN.size
    assert np.array_equal(f[i], r.force_mN)
    assert np.all((r.time_s >= r.start_s) & (r.time_s < r.start_s + 1.0 / 80.0))
    with pytest.raises(ValueError, match="windows"):
        cycle_peak_set(t, f, 80.0, windows="bogus")


@pytest.mark.parametrize("seed,phase0", [(1, 0.9), (2, 0.05), (3, 0.5)])
def test_cycle_peaks_hold_whole_spikes(seed, phase0):
    t, f, heights, centres = _jittered_pulls(seed, phase0=phase0)
    r = cycle_peak_set(t, f, 80.0, windows="quiet")
    i = np.searchsorted(t, r.time_s)
    # every reported peak is a local maximum of the trace (not a window-boundary value)
    inner = (i > 0) & (i < t.size - 1)
    assert np.all(f[i[inner]] >= f[i[inner] - 1]) and np.all(f[i[inner]] >= f[i[inner] + 1])
    # and is the top of one true spike, matched by time (whole spikes, none split)
    j = np.argmin(np.abs(r.time_s[:, None] - centres[None, :]), axis=1)
    assert np.all(np.abs(r.time_s - centres[j]) < 0.02 / 80.0 + 1.0 / (64 * 80.0))
    assert np.allclose(r.force_mN, heights[j], atol=0.6)
    assert np.unique(j).size == j.size
    # at most the two edge cycles are lost
    assert r.force_mN.size >= heights.size - 2
    assert np.all(np.isfinite(r.time_s))


def _cruise_then_stop(seed, mu=0.33, v_cruise=120.0, t_cruise=0.15, rate=2000.0,
                      noise_mm=0.005, t_rest=0.05):
    """Cruise at ``v_cruise`` for ``t_cruise`` s, then constant deceleration mu g to rest,
    then ``t_rest`` s at rest; 5 um position noise."""
    rng = np.random.default_rng(seed)
    a = mu * G_MM_S2
    t_stop = t_cruise + v_cruise / a
    t = np.arange(int((t_stop + t_rest) * rate)) / rate
    x = _stop_model([40.0, t_stop, a, v_cruise], t)
    return t, x + rng.normal(0, noise_mm, t.size), a, t_cruise


@pytest.mark.parametrize(
    "seed,mu,v,tc,rate,rest",
    [
        (1, 0.33, 120.0, 0.15, 2000.0, 0.05),
        (2, 0.33, 120.0, 0.4, 2000.0, 0.05),
        (3, 0.2, 200.0, 0.1, 2000.0, 0.05),
        (4, 0.5, 80.0, 0.3, 2000.0, 0.05),
        # these started the old whole-travel initial guess in a wrong local minimum
        (0, 0.33, 120.0, 0.1, 200.0, 0.1),
        (1, 0.33, 120.0, 0.02, 1000.0, 0.01),
        (1, 0.33, 120.0, 2.0, 1000.0, 0.0),
        (0, 0.33, 120.0, 0.02, 5000.0, 0.01),
    ],
)
def test_stopping_fit_with_cruise(seed, mu, v, tc, rate, rest):
    t, x, a, t_release = _cruise_then_stop(seed, mu, v, tc, rate=rate, t_rest=rest)
    r = fit_stopping(t, x)
    assert r.mu_minus == pytest.approx(mu, rel=0.02)
    assert abs(r.decel_mm_s2 - a) < 4 * r.se_decel_mm_s2
    assert r.v0_mm_s == pytest.approx(v, rel=0.02)
    assert r.t_release_s == pytest.approx(t_release, abs=0.005)


def test_stopping_fit_with_cruise_moving_negative():
    t, x, a, t_release = _cruise_then_stop(7, 0.4, 150.0, 0.2)
    r = fit_stopping(t, -x)
    assert r.mu_minus == pytest.approx(0.4, rel=0.02)
    assert r.t_release_s == pytest.approx(t_release, abs=0.005)


@pytest.mark.parametrize("lead,tail", [(0, 150), (120, 0), (60, 90)])
def test_path_speed_ignores_untracked_ends(lead, tail):
    """A robot that leaves the field of view (NaN at the end or start of the track) moves
    at the same speed: untracked end frames are not time without progress."""
    from threep_analysis.measure.locomotion import cycle_averaged_path

    rng = np.random.default_rng(3)
    f_hz, spc, n = 30.0, 20, 800
    dt = 1.0 / (spc * f_hz)
    t = np.arange(n) * dt
    v = 120.0
    x = v * t + 0.3 * np.sin(2 * np.pi * f_hz * t) + rng.normal(0, 0.01, n)
    y = 0.05 * np.sin(2 * np.pi * f_hz * t) + rng.normal(0, 0.01, n)
    xy = np.column_stack([x, y])
    xy[:lead] = np.nan
    xy[n - tail:] = np.nan
    xy[400:405] = np.nan  # an interior dropout is bridged
    r = cycle_averaged_path(xy, dt, f_hz)
    assert r.mean_speed_mm_s == pytest.approx(v, rel=0.01)
    assert np.all(np.isfinite(r.path_s_mm))


def test_compiled_reconstruct_matches_numpy_reference():
    """io.dlt.reconstruct (numba) gives the numpy reference's results: random rigs of 2-4
    cameras, NaN dropouts in any camera, frames seen by one camera only, a degenerate
    frame (all cameras at the same image point of a collinear rig)."""
    from threep_analysis.io.dlt import dlt_from_pinhole, project, reconstruct
    from threep_analysis.io.dlt import reconstruct_reference as ref

    rng = np.random.default_rng(11)
    for n_cams in (2, 3, 4):
        cols = []
        for _ in range(n_cams):
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            cols.append(dlt_from_pinhole(1500.0, 640.0, 512.0, q, np.array([1.0, -2.0, 300.0])))
        coefs = np.column_stack(cols)
        xyz = rng.uniform(-20, 20, (500, 3))
        uv = project(coefs, xyz) + rng.normal(0, 0.5, (500, n_cams, 2))
        uv[rng.random((500, n_cams)) < 0.2] = np.nan
        uv[rng.random(500) < 0.05, :, 0] = np.nan  # u missing in every camera
        a, ra = reconstruct(coefs, uv)
        b, rb = ref(coefs, uv)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ra, rb, rtol=1e-9, atol=1e-12, equal_nan=True)
    # a degenerate rig: two identical cameras -> singular system -> NaN in both
    c1 = cols[0]
    coefs = np.column_stack([c1, c1])
    uv = project(coefs, rng.uniform(-5, 5, (10, 3)))
    a, _ = reconstruct(coefs, uv)
    b, _ = ref(coefs, uv)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
