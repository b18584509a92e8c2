"""Tests of claw velocity, state classification and the constrained state-probability fit."""

import numpy as np
import pytest

from threep_analysis.measure.claws import (
    BACKWARD,
    FORWARD,
    STICK,
    UNKNOWN,
    ClawStateFit,
    classify_states,
    claw_along_path_mm,
    claw_velocity,
    state_fractions,
    state_labels,
)


def test_classify_thresholds_and_unknown():
    v = np.array([0.0, 34.9, 35.0, -35.0, -10.0, np.nan, 100.0])
    sd = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 30.0])
    c = classify_states(v, 35.0, sd)
    assert c.tolist() == [STICK, STICK, FORWARD, BACKWARD, STICK, UNKNOWN, UNKNOWN]
    assert list(state_labels(c)) == ["stick", "stick", "forward", "backward", "stick", "", ""]
    fr = state_fractions(c)
    assert fr["n_known"] == 5 and fr["stick"] == pytest.approx(0.6)


def _claw_track(seed, f_hz, p_fwd, p_back, sigma=0.01, n_cyc=60):
    """Claw ground velocity per cycle: stick (0), forward slip at +80..150 mm/s, backward
    slip at -60..-120 mm/s, in contiguous phases of each cycle; 20 samples per cycle."""
    rng = np.random.default_rng(seed)
    spc = 20
    dt = 1.0 / (spc * f_hz)
    v = np.zeros(n_cyc * spc)
    state = np.zeros(n_cyc * spc, dtype=np.int8)
    for k in range(n_cyc):  # per cycle construction of the synthetic truth
        nf = int(round(p_fwd * spc))
        nb = int(round(p_back * spc))
        sl = slice(k * spc, k * spc + nf)
        v[sl] = rng.uniform(80, 150)
        state[sl] = 1
        sl = slice(k * spc + nf, k * spc + nf + nb)
        v[sl] = -rng.uniform(60, 120)
        state[sl] = -1
    # smooth the piecewise-constant velocity a little (finite accelerations)
    ker = np.ones(3) / 3
    v = np.convolve(v, ker, mode="same")
    x = np.cumsum(v) * dt
    return dt, x + rng.normal(0, sigma, x.size), v, state


@pytest.mark.parametrize("seed,f_hz", [(1, 30.0), (2, 120.0), (3, 230.0)])
def test_claw_state_fractions_from_noisy_positions(seed, f_hz):
    dt, y, v, state = _claw_track(seed, f_hz, 0.5, 0.2)
    vel, vsd = claw_velocity(y, dt)
    true_codes = classify_states(v, 35.0)
    fr_true = state_fractions(true_codes)
    fr = state_fractions(classify_states(vel, 35.0, vsd))
    for key in ("forward", "stick", "backward"):
        assert abs(fr[key] - fr_true[key]) < 0.08
    # with larger tracking noise at high frequency (finite-difference noise ~ sigma / dt
    # reaches the threshold) the raw finite difference misclassifies more than the smoother
    if f_hz > 200:
        dt, y, v, state = _claw_track(seed, f_hz, 0.5, 0.2, sigma=0.02)
        fr_true = state_fractions(classify_states(v, 35.0))
        vel, vsd = claw_velocity(y, dt)
        fr = state_fractions(classify_states(vel, 35.0, vsd))
        fd = np.gradient(y, dt)
        fr_fd = state_fractions(classify_states(fd, 35.0))
        err_fd = sum(abs(fr_fd[k] - fr_true[k]) for k in ("forward", "stick", "backward"))
        err_kf = sum(abs(fr[k] - fr_true[k]) for k in ("forward", "stick", "backward"))
        assert err_kf < err_fd


def test_claw_along_path_straight_is_projection():
    rng = np.random.default_rng(0)
    claw = rng.normal(size=(10, 2))
    path = np.zeros((10, 2))
    h = np.array([np.cos(0.3), np.sin(0.3)])
    s = claw_along_path_mm(claw, path, h, np.zeros(10))
    assert np.allclose(s, claw @ h)


def _fractions(seed, p_fwd, a, b, c, n_per_f=2, noise=0.03):
    rng = np.random.default_rng(seed)
    f = np.repeat(np.arange(10.0, 251.0, 20.0), n_per_f)
    ps = a * np.exp(-b * f) + c
    pf = np.full_like(f, p_fwd)
    pb = 1 - pf - ps
    e1 = rng.normal(0, noise, f.size)
    e2 = rng.normal(0, noise, f.size)
    return f, pf + e1, ps + e2, pb - e1 - e2  # fractions still sum to 1


@pytest.mark.parametrize(
    "seed,truth",
    [(1, (0.559, 0.388, 0.015, 0.024)), (2, (0.45, 0.3, 0.03, 0.1)), (3, (0.6, 0.25, 0.008, 0.05))],
)
def test_claw_state_fit_recovery(seed, truth):
    p, a, b, c = truth
    f, pf, ps, pb = _fractions(seed, p, a, b, c)
    fit = ClawStateFit(n_boot=400, seed=seed).fit(f, pf, ps, pb)
    assert fit.ci95_["p_forward"][0] <= p <= fit.ci95_["p_forward"][1]
    assert fit.ci95_["a"][0] <= a <= fit.ci95_["a"][1]
    assert fit.ci95_["b_per_hz"][0] <= b <= fit.ci95_["b_per_hz"][1]
    assert fit.ci95_["c"][0] <= c <= fit.ci95_["c"][1]
    assert fit.c_backward_ == pytest.approx(1 - fit.p_forward_ - fit.c_)
    assert abs(fit.p_forward_ - p) < 0.03


def test_claw_state_fit_noise_free_exact():
    f, pf, ps, pb = _fractions(0, 0.559, 0.388, 0.015, 0.024, noise=0.0)
    fit = ClawStateFit(n_boot=10).fit(f, pf, ps, pb)
    assert fit.b_per_hz_ == pytest.approx(0.015, rel=1e-2)
    assert fit.a_ == pytest.approx(0.388, rel=1e-2)
    assert fit.c_ == pytest.approx(0.024, abs=2e-3)
    assert fit.score(f, pf, ps, pb) > -1e-6


def test_compiled_locomotion_helpers_equal_numpy():
    """The compiled helpers analyze_trial uses give numpy's values bit for bit."""
    from threep_analysis.measure.locomotion import _finite_rows, _gradient_uniform

    rng = np.random.default_rng(4)
    for n in (2, 3, 50, 4001):
        f = np.cumsum(rng.normal(0, 1, n))
        dt = float(rng.uniform(1e-4, 1e-2))
        got, ref = _gradient_uniform(f, dt), np.gradient(f, dt)
        assert np.array_equal(got.view(np.int64), ref.view(np.int64))
        a = rng.normal(size=(n, 3))
        a[rng.random((n, 3)) < 0.1] = np.nan
        for sub in (a, a[:, :2]):
            ok, cnt, first, last = _finite_rows(sub)
            want = np.all(np.isfinite(sub), axis=1)
            idx = np.flatnonzero(want)
            assert np.array_equal(ok, want) and cnt == want.sum()
            assert (first, last) == ((idx[0], idx[-1]) if idx.size else (-1, -1))
    ok, cnt, first, last = _finite_rows(np.full((4, 2), np.nan))
    assert cnt == 0 and first == last == -1 and not ok.any()


@pytest.mark.parametrize("trial", ["loc_free_a100_f010_r1", "", "123", "t ä/β"])
def test_per_frame_table_equals_public_pandas_construction(trial):
    """analyze_trial builds its table with pandas' unvalidated constructors; the result
    equals the public ones (values, dtypes, categories, index)."""
    import pandas as pd

    from threep_analysis.measure.locomotion import (
        KINEMATICS_COLUMNS,
        _frame_table,
        _trial_column,
    )

    n = 50
    rng = np.random.default_rng(1)
    col = _trial_column(trial, n)
    ref = pd.Categorical.from_codes(np.zeros(n, dtype=np.int8), categories=[trial],
                                    validate=False)
    assert col.dtype == ref.dtype and list(col.categories) == [trial]
    assert col.categories.dtype == ref.categories.dtype
    assert pd.Series(col).equals(pd.Series(ref))
    codes = rng.choice(np.array([STICK, FORWARD, BACKWARD, UNKNOWN]), n)
    columns = [col, np.arange(n, dtype=np.int64)]
    columns += [rng.normal(size=n) for _ in range(7)]
    columns += [state_labels(codes), state_labels(codes[::-1].copy())]
    columns[6] = rng.normal(size=(n, 3))[:, 2]  # a strided view, as body_z_mm is
    got = _frame_table(columns, n)
    want = pd.DataFrame(dict(zip(KINEMATICS_COLUMNS, columns, strict=True)), copy=False)
    assert got.equals(want)
    assert list(got.columns) == KINEMATICS_COLUMNS and got.columns.dtype == want.columns.dtype
    assert (got.dtypes == want.dtypes).all() and got.index.equals(want.index)
