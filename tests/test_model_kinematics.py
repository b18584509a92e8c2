"""Transmission kinematics (eqs. 1-3, Fig. 4)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import fsolve

from threep_analysis.model.kinematics import (
    fig4_curves,
    fig4_max_output,
    link_angle_deg,
    output_amplitude_ratio,
    output_displacement_mm,
)


@pytest.mark.parametrize("L", [5.0, 3.0])
@pytest.mark.parametrize("alpha0", [5.0, 10.0, 30.0, 50.0])
@pytest.mark.parametrize("li", [0.0, 0.05, 0.125, 0.25, 0.6])
def test_eq3_matches_eqs_1_2_solved_numerically(L, alpha0, li):
    a0 = np.deg2rad(alpha0)

    def eqs(z):
        alpha, lo = z
        return [L * np.cos(a0) - li - L * np.cos(alpha), L * np.sin(a0) + lo - L * np.sin(alpha)]

    alpha, lo = fsolve(eqs, [a0 + li / L + 0.05, 2 * li], xtol=1e-13)
    assert np.allclose(eqs([alpha, lo]), 0.0, atol=1e-12)
    assert output_displacement_mm(li, L, alpha0) == pytest.approx(lo, abs=1e-10)
    assert link_angle_deg(li, L, alpha0) == pytest.approx(np.rad2deg(alpha), abs=1e-8)


def test_eq3_vectorized_and_nan_outside_reach():
    li = np.array([[0.0, 0.1], [0.2, 0.3]])
    out = output_displacement_mm(li, 5.0, 10.0)
    assert out.shape == (2, 2)
    assert out[0, 0] == pytest.approx(0.0, abs=1e-15)
    # symmetric input about alpha0 = 10 deg: the link straightens at Li = -L (1 - cos a0)
    lim = -5.0 * (1 - np.cos(np.deg2rad(10.0)))
    assert np.isfinite(output_displacement_mm(lim * 0.999, 5.0, 10.0))
    assert np.isnan(output_displacement_mm(lim * 1.01, 5.0, 10.0))


def test_fig4_trends():
    curves = fig4_curves()
    for _, g in curves.groupby("alpha0_deg"):
        assert np.all(np.diff(g["output_mm"].to_numpy()) > 0)  # output grows with input
    mx = fig4_max_output(np.arange(5.0, 61.0, 1.0))["max_output_mm"].to_numpy()
    assert np.all(np.diff(mx) < 0)  # max output at 250 um decreases with alpha0
    # amplification: at low alpha0 the output is several times the input
    assert mx[np.searchsorted(np.arange(5.0, 61.0), 10.0)] > 3 * 0.25
    # Fig. 4 left: at fixed input the curves are ordered by alpha0
    at_max = curves[curves["input_mm"] == curves["input_mm"].max()].sort_values("alpha0_deg")
    assert np.all(np.diff(at_max["output_mm"].to_numpy()) < 0)


def test_amplitude_ratio():
    assert output_amplitude_ratio(1.0) == pytest.approx(1.0)
    r = output_amplitude_ratio(0.5)
    assert 0.5 < r < 0.7  # eq. 3 is concave in Li
    # a more linear transmission (larger alpha0) gives a ratio closer to 0.5
    assert abs(output_amplitude_ratio(0.5, alpha0_deg=50.0) - 0.5) < abs(r - 0.5)
    with pytest.raises(ValueError):
        output_amplitude_ratio(0.5, effective_length_ratio=0.01)
