"""Stochastic model: slip probability, the linear-plateau-linear shape, Fig. 10 data."""

from __future__ import annotations

import numpy as np
import pytest

from threep_analysis.model.fig10 import curve_shapes, fig10b_traces, fig10c_traces, fig10d_curves
from threep_analysis.model.params import PAPER_CLAW_FIT, ClawSlipModel, TwoAnchorParams
from threep_analysis.model.regimes import curve_shape
from threep_analysis.model.sweep import sweep

FREQS = np.arange(10.0, 251.0, 10.0)
CLAW = {"p_forward": 0.559, "p_stick": {"a": 0.388, "b_per_hz": 0.015, "c": 0.024}}


def test_slip_probability_from_claw_fit():
    m = ClawSlipModel.from_claw_fit(CLAW)
    f = np.array([10.0, 100.0, 250.0])
    p = m(f)
    ps = 0.388 * np.exp(-0.015 * f) + 0.024
    pb = 1 - 0.559 - ps
    np.testing.assert_allclose(p, pb / (ps + pb), rtol=1e-12)
    assert np.all(np.diff(m(FREQS)) > 0)  # slipping becomes more likely with frequency
    # the printed P_backward fit is the complement of the other two, so both routes agree
    np.testing.assert_allclose(ClawSlipModel.from_claw_fit(PAPER_CLAW_FIT)(f), p, rtol=1e-12)
    with pytest.raises(ValueError):
        ClawSlipModel.from_claw_fit({"p_forward": 0.5})


def test_stochastic_shows_linear_plateau_linear_and_deterministic_does_not():
    sto = sweep("stochastic", 1.0, 0.3, FREQS, seeds=3, claw_fit=CLAW)
    det = sweep("deterministic", 1.0, 0.3, FREQS)
    s = curve_shape(FREQS, sto["mean_speed_mm_s"].to_numpy())
    d = curve_shape(FREQS, det["mean_speed_mm_s"].to_numpy())
    assert s.linear_plateau_linear
    assert 80.0 <= s.f1_hz <= 120.0 and 140.0 <= s.f2_hz <= 190.0  # paper: ~100 and ~170 Hz
    assert not d.linear_plateau_linear
    # the low-frequency branch is the no-slip line 4 A f in both models
    low = FREQS <= 80
    np.testing.assert_allclose(sto["mean_speed_mm_s"][low], 4 * 0.89 * FREQS[low], rtol=1e-12)
    np.testing.assert_allclose(det["mean_speed_mm_s"][low], 4 * 0.89 * FREQS[low], rtol=1e-12)
    # the stochastic model is slower than the deterministic one where claws slip
    assert np.all(sto["mean_speed_mm_s"][FREQS >= 120] < det["mean_speed_mm_s"][FREQS >= 120])


def test_curve_shape_classifier_on_synthetic_curves():
    f = FREQS
    lpl = np.where(f < 100, 3 * f, np.where(f < 170, 300 + 0.1 * (f - 100), 307 + 3 * (f - 170)))
    sh = curve_shape(f, lpl)
    assert sh.linear_plateau_linear
    assert sh.f1_hz == pytest.approx(100, abs=2) and sh.f2_hz == pytest.approx(170, abs=2)
    assert not curve_shape(f, 3 * f + 0.001 * f**2).linear_plateau_linear


def test_fig10_traces():
    b = fig10b_traces(n_cycles=2, samples_per_cycle=200)
    assert set(b["panel"]) == {"b_low", "b_high"}
    low = b[b["panel"] == "b_low"]
    # at 50 Hz and gamma = 1 the deterministic body follows the no-slip reference exactly
    np.testing.assert_allclose(low["speed_mm_s"], low["ref_speed_mm_s"], atol=1e-9)
    high = b[b["panel"] == "b_high"]
    assert {"backward_slip", "forward_glide"} <= set(high["phase"])
    c = fig10c_traces(n_cycles=3, samples_per_cycle=100)
    assert set(c["model"]) == {"deterministic", "stochastic"}
    assert set(c["frequency_hz"]) == {50.0, 250.0}
    assert c["speed_norm"].max() <= 1.5  # scaled by A w as in Fig. 10c
    sto250 = c[(c["model"] == "stochastic") & (c["frequency_hz"] == 250.0)]
    assert sto250["claw_slipped"].any()


def test_fig10d_curves_small():
    f = np.arange(10.0, 251.0, 30.0)
    d = fig10d_curves(freqs_hz=f, gammas=(0.0, 1.0), betas=(0.9, 0.1), seeds=2)
    assert set(d["series"]) == {"gamma", "beta"}
    assert len(d) == (2 * 2 + 2) * f.size
    g0 = d[(d["series"] == "gamma") & (d["gamma"] == 0.0) & (d["model"] == "deterministic")]
    np.testing.assert_allclose(g0["mean_speed_mm_s"], 0.89 * 2 * np.pi * f, rtol=1e-12)
    shapes = curve_shapes(d)
    assert len(shapes) == 6 and all("f1_hz" in s for s in shapes)
    b = d[d["series"] == "beta"].pivot(index="frequency_hz", columns="beta", values="mean_speed_mm_s")
    assert np.all(b[0.9] >= b[0.1])


def test_paper_params():
    p = TwoAnchorParams.paper("stochastic", gamma=0.5, beta=0.3)
    assert p.stochastic and p.a_plus_mm_s2 == pytest.approx(0.89 * (2 * np.pi * 150) ** 2)
    assert p.a_minus_mm_s2 == pytest.approx(-0.5 * p.a_plus_mm_s2)
    assert not TwoAnchorParams.paper("deterministic").stochastic
    with pytest.raises(ValueError):
        TwoAnchorParams(gamma=-1.0)


def test_write_fig10(tmp_path):
    import json

    from threep_analysis.model.fig10 import write_fig10

    paths = write_fig10(tmp_path, seeds=1)
    for p in paths.values():
        assert p.exists() and p.stat().st_size > 0
    shapes = json.loads(paths["shapes"].read_text())["curves"]
    by = {(s["series"], s["model"], s["gamma"], s["beta"]): s for s in shapes}
    assert by[("gamma", "stochastic", 1.0, 0.3)]["linear_plateau_linear"]
    assert not by[("gamma", "deterministic", 1.0, None)]["linear_plateau_linear"]
