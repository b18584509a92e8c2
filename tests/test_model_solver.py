"""Fast event-driven solver vs the independent solve_ivp reference, limits and invariants."""

from __future__ import annotations

import numpy as np
import pytest

from threep_analysis.model.params import ClawSlipModel, TwoAnchorParams, a_plus_from_force_scale
from threep_analysis.model.reference import reference_mean_speed, reference_stroke
from threep_analysis.model.solver import (
    ANCHORED,
    BACKWARD_SLIP,
    FORWARD_GLIDE,
    mean_speed_batch,
    stroke_segments,
)
from threep_analysis.model.two_anchor import mean_speed, slip_flags, velocity_trace

A = 0.89
A_PLUS = a_plus_from_force_scale(150.0, A)
WARM, CYC = 20, 10
TOL = 1e-6


def _rel(a, b):
    return abs(a / b - 1.0)


@pytest.mark.parametrize(("gamma", "f_hz"), [
    (1.0, 10.0), (1.0, 130.0), (1.0, 170.0), (1.0, 250.0),
    (0.3, 90.0), (0.3, 250.0), (0.0, 170.0), (0.6, 200.0),
])
def test_fast_matches_reference_deterministic(gamma, f_hz):
    fast = mean_speed_batch(A, A_PLUS, gamma, f_hz, n_cycles=CYC, n_warmup=WARM)
    ref = reference_mean_speed(A, A_PLUS, gamma, f_hz, n_cycles=CYC, n_warmup=WARM)
    assert _rel(float(fast), ref) <= TOL


@pytest.mark.parametrize("f_hz", [60.0, 150.0, 240.0])
def test_fast_matches_reference_stochastic_fixed_draws(f_hz):
    rng = np.random.default_rng(7)
    flags = rng.random(2 * (WARM + CYC)) < ClawSlipModel()(f_hz)
    assert 0 < flags.sum() < flags.size  # both outcomes occur
    fast = mean_speed_batch(A, A_PLUS, 1.0, f_hz, beta=0.3, slip_flags=flags, n_cycles=CYC, n_warmup=WARM)
    ref = reference_mean_speed(A, A_PLUS, 1.0, f_hz, beta=0.3, slip_flags=flags,
                               n_cycles=CYC, n_warmup=WARM)
    assert _rel(float(fast), ref) <= TOL


@pytest.mark.slow
@pytest.mark.parametrize("gamma", [0.0, 0.25, 0.5, 1.0])
def test_fast_matches_reference_full_grid(gamma):
    freqs = np.arange(10.0, 251.0, 10.0)
    fast = mean_speed_batch(A, A_PLUS, gamma, freqs, n_cycles=CYC, n_warmup=WARM)
    ref = np.array([reference_mean_speed(A, A_PLUS, gamma, f, n_cycles=CYC, n_warmup=WARM) for f in freqs])
    assert np.max(np.abs(fast / ref - 1.0)) <= TOL
    rng = np.random.default_rng(11)
    u = rng.random(2 * (WARM + CYC))
    flags = u[None, :] < ClawSlipModel()(freqs)[:, None]
    fast_s = mean_speed_batch(A, A_PLUS, gamma, freqs, beta=0.3, slip_flags=flags, n_cycles=CYC, n_warmup=WARM)
    ref_s = np.array([reference_mean_speed(A, A_PLUS, gamma, f, beta=0.3, slip_flags=fl,
                                           n_cycles=CYC, n_warmup=WARM) for f, fl in zip(freqs, flags, strict=True)])
    assert np.max(np.abs(fast_s / ref_s - 1.0)) <= TOL


@pytest.mark.parametrize(("f_hz", "gamma", "v0"), [
    (250.0, 1.0, 700.0), (200.0, 0.2, 300.0), (120.0, 0.5, 50.0), (250.0, 1.0, 2500.0),
])
def test_single_stroke_from_gliding_start_matches_reference(f_hz, gamma, v0):
    """A stroke that starts gliding (v0 > 0, arbitrary) exercises the glide root."""
    from threep_analysis.model.solver import _stroke  # the kernel under test

    omega = 2 * np.pi * f_hz
    dx_ref, v_end_ref = reference_stroke(v0, A, omega, A_PLUS, -gamma * A_PLUS)
    ap = A_PLUS / (A * omega**2)
    am = -gamma * ap
    lo = np.arccos(min(ap, 1.0))
    te = np.arccos(am) if am > -1 else np.pi
    X, u_end, _ = _stroke(v0 / (A * omega), ap, lo, am, te, np.empty((4, 5)), False)
    assert A * X == pytest.approx(dx_ref, rel=1e-9)
    assert A * omega * u_end == pytest.approx(v_end_ref, rel=1e-9, abs=1e-9)


def test_gamma_zero_reaches_terminal_velocity():
    freqs = np.array([10.0, 60.0, 150.0, 250.0, 400.0])
    v = mean_speed(TwoAnchorParams(gamma=0.0), freqs)
    np.testing.assert_allclose(v, A * 2 * np.pi * freqs, rtol=1e-12)  # v_max = A w


def test_low_frequency_no_slip_is_4Af_exactly():
    # no slip while A w^2 <= gamma a_plus (<= a_plus): f <= 150 Hz sqrt(gamma)
    for gamma in (1.0, 0.5):
        f_lim = 150.0 * np.sqrt(gamma)
        freqs = np.linspace(5.0, f_lim * 0.999, 12)
        v = mean_speed(TwoAnchorParams(gamma=gamma), freqs)
        np.testing.assert_allclose(v, 4 * A * freqs, rtol=1e-13)
        above = mean_speed(TwoAnchorParams(gamma=gamma), np.array([f_lim * 1.1, f_lim * 1.5]))
        assert np.all(np.abs(above / (4 * A * np.array([f_lim * 1.1, f_lim * 1.5])) - 1) > 1e-3)


def test_warmup_is_sufficient():
    freqs = np.arange(10.0, 251.0, 10.0)
    for gamma in (0.0, 0.1, 0.5, 1.0):
        a = mean_speed_batch(A, A_PLUS, gamma, freqs, n_cycles=20, n_warmup=50, early_exit=False)
        b = mean_speed_batch(A, A_PLUS, gamma, freqs, n_cycles=20, n_warmup=300, early_exit=False)
        np.testing.assert_allclose(a, b, rtol=1e-12)
        c = mean_speed_batch(A, A_PLUS, gamma, freqs, n_cycles=20, n_warmup=50, early_exit=True)
        np.testing.assert_allclose(a, c, rtol=1e-12)


def test_stochastic_beta_one_equals_deterministic():
    freqs = np.arange(10.0, 251.0, 20.0)
    for gamma in (0.2, 1.0):
        det = mean_speed(TwoAnchorParams(gamma=gamma), freqs, n_cycles=200)
        sto = mean_speed(TwoAnchorParams(gamma=gamma, beta=1.0, slip=ClawSlipModel()), freqs,
                         n_cycles=200, seed=3)
        np.testing.assert_allclose(sto, det, rtol=1e-13)


def test_seeds_reproducible_and_distinct():
    p = TwoAnchorParams.paper("stochastic", gamma=1.0, beta=0.3)
    f = np.array([130.0, 200.0])
    a = mean_speed(p, f, seed=1, n_cycles=300)
    b = mean_speed(p, f, seed=1, n_cycles=300)
    c = mean_speed(p, f, seed=2, n_cycles=300)
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)
    fl = slip_flags(p, f, 1000, seed=1)
    assert fl.shape == (2, 1000)
    # common random numbers: a higher slip probability slips at a superset of strokes
    assert np.all(fl[1] >= fl[0])


def test_more_slip_is_slower():
    """Lower beta (weaker slipping claw) cannot make the robot faster; neither can more slips."""
    f = np.arange(90.0, 251.0, 20.0)
    speeds = [mean_speed(TwoAnchorParams.paper("stochastic", gamma=1.0, beta=b), f, seed=0, n_cycles=500)
              for b in (0.9, 0.5, 0.1)]
    assert np.all(speeds[0] >= speeds[1] - 1e-9) and np.all(speeds[1] >= speeds[2] - 1e-9)
    assert np.any(speeds[0] > speeds[2] + 1.0)


@pytest.mark.parametrize(("f_hz", "gamma"), [(50.0, 1.0), (200.0, 0.3), (250.0, 1.0), (180.0, 0.0)])
def test_trace_invariants(f_hz, gamma):
    p = TwoAnchorParams(gamma=gamma)
    tr = velocity_trace(p, f_hz, n_cycles=3, samples_per_cycle=2000)
    v = tr["speed_mm_s"].to_numpy()
    ref = tr["ref_speed_mm_s"].to_numpy()
    ph = tr["phase"].to_numpy()
    scale = A * 2 * np.pi * f_hz
    assert np.all(v >= -1e-9 * scale)  # the body never moves backward
    anch = ph == "anchored"
    np.testing.assert_allclose(v[anch], ref[anch], atol=1e-9 * scale)
    assert np.all(v[ph == "backward_slip"] <= ref[ph == "backward_slip"] + 1e-9 * scale)
    assert np.all(v[ph == "forward_glide"] >= ref[ph == "forward_glide"] - 1e-9 * scale)
    # velocity is continuous: jumps bounded by the largest acceleration times dt
    dt = np.diff(tr["time_s"].to_numpy())
    amax = max(A_PLUS, A * (2 * np.pi * f_hz) ** 2)
    assert np.all(np.abs(np.diff(v)) <= 1.01 * amax * dt + 1e-9 * scale)
    # the trace integrates to the solver's mean speed
    mean_trace = np.trapezoid(v, tr["time_s"]) / (tr["time_s"].iloc[-1] - tr["time_s"].iloc[0])
    assert mean_trace == pytest.approx(float(mean_speed(p, f_hz)), rel=1e-5)


def test_segments_respect_force_bounds():
    """Anchored segments only where the no-slip acceleration is within the claw bounds;
    slip and glide segments have the bound as slope; segments tile each stroke."""
    for f_hz, gamma in [(170.0, 1.0), (250.0, 0.5), (120.0, 0.1)]:
        seg, _ = stroke_segments(A, A_PLUS, gamma, f_hz, 30)
        ap = A_PLUS / (A * (2 * np.pi * f_hz) ** 2)
        am = -gamma * ap
        for stroke in np.unique(seg[:, 0]):
            s = seg[seg[:, 0] == stroke]
            assert s[0, 1] == 0.0 and s[-1, 2] == pytest.approx(np.pi)
            np.testing.assert_allclose(s[1:, 1], s[:-1, 2])
        for row in seg:
            _, t0, t1, ph, u0, slope = row
            if ph == ANCHORED:
                mid = 0.5 * (t0 + t1)
                assert am - 1e-12 <= np.cos(mid) <= ap + 1e-12
            elif ph == BACKWARD_SLIP:
                assert slope == ap and u0 + slope * (t1 - t0) == pytest.approx(np.sin(t1), abs=1e-12)
            else:
                assert ph == FORWARD_GLIDE and slope == am


def test_batch_broadcasting_and_errors():
    g = np.array([[0.0], [0.5], [1.0]])
    f = np.array([50.0, 200.0])
    v = mean_speed_batch(A, A_PLUS, g, f)
    assert v.shape == (3, 2)
    for i in range(3):
        for j in range(2):
            assert v[i, j] == pytest.approx(float(mean_speed_batch(A, A_PLUS, g[i, 0], f[j])), rel=1e-14)
    with pytest.raises(ValueError):
        mean_speed_batch(A, A_PLUS, 1.0, 0.0)
    with pytest.raises(ValueError):
        mean_speed_batch(A, A_PLUS, 1.0, 50.0, slip_flags=np.zeros(3, bool), n_cycles=5, n_warmup=0)
