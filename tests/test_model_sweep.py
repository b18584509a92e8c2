"""`threep model sweep` backend: parse_freqs and sweep."""

from __future__ import annotations

import numpy as np
import pytest

from threep_analysis.model.sweep import build_params, parse_freqs, sweep


def test_parse_freqs():
    f = parse_freqs("10:250:10")
    assert f[0] == 10 and f[-1] == 250 and f.size == 25  # inclusive end
    np.testing.assert_allclose(parse_freqs("10:30:7"), [10, 17, 24])
    np.testing.assert_allclose(parse_freqs("10:30"), [10, 20, 30])
    np.testing.assert_allclose(parse_freqs("50, 150,250"), [50, 150, 250])
    np.testing.assert_allclose(parse_freqs("120"), [120])
    np.testing.assert_allclose(parse_freqs("0.5:1.5:0.5"), [0.5, 1.0, 1.5])
    for bad in ["abc", "10:5:1", "0:10:5", "10:20:0", "10:20:-5", "1:2:3:4", "", "-5"]:
        with pytest.raises(ValueError) as exc:
            parse_freqs(bad)
        # the message starts with the offending text; the CLI adds the option name once
        assert str(exc.value).startswith(repr(bad))
        assert "--freqs" not in str(exc.value)


def test_sweep_columns_and_determinism():
    f = parse_freqs("10:250:40")
    det = sweep("deterministic", 1.0, 0.3, f, seeds=4)
    assert list(det.columns) == ["frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n_seeds"]
    assert (det["n_seeds"] == 1).all() and (det["sd_mm_s"] == 0).all()
    sto = sweep("stochastic", 1.0, 0.3, f, seeds=3, n_cycles=300)
    again = sweep("stochastic", 1.0, 0.3, f, seeds=3, n_cycles=300)
    assert sto.equals(again)
    assert (sto["n_seeds"] == 3).all()
    assert (sto["sd_mm_s"][f >= 130] > 0).all()  # slips make runs differ
    assert (sto["sd_mm_s"][f <= 50] == 0).all()  # no loss from slips at low frequency
    other = sweep("stochastic", 1.0, 0.3, f, seeds=3, n_cycles=300, seed=9)
    assert not np.allclose(other["mean_speed_mm_s"][f >= 130], sto["mean_speed_mm_s"][f >= 130])
    one = sweep("stochastic", 1.0, 0.3, f, seeds=1, n_cycles=100)
    assert one["sd_mm_s"].isna().all()


def test_sweep_parameters():
    f = np.array([200.0])
    base = sweep("deterministic", 1.0, 1.0, f)["mean_speed_mm_s"].iloc[0]
    # a stronger claw (higher f_c) slips less: faster at 200 Hz
    strong = sweep("deterministic", 1.0, 1.0, f, force_scale_hz=300.0)["mean_speed_mm_s"].iloc[0]
    assert strong > base
    assert strong == pytest.approx(4 * 0.89 * 200.0)  # no slip when A w^2 < a_plus and gamma = 1
    a_plus = build_params("deterministic", 1.0, force_scale_hz=300.0).a_plus_mm_s2
    same = sweep("deterministic", 1.0, 1.0, f, a_plus_mm_s2=a_plus)["mean_speed_mm_s"].iloc[0]
    assert same == strong
    # the claw force bound does not scale with the drive amplitude
    assert build_params("deterministic", 1.0, amplitude_mm=0.4).a_plus_mm_s2 == pytest.approx(
        build_params("deterministic", 1.0).a_plus_mm_s2)
    with pytest.raises(TypeError):
        sweep("deterministic", 1.0, 1.0, f, not_a_param=1)
    with pytest.raises(ValueError):
        sweep("chaotic", 1.0, 1.0, f)
    with pytest.raises(ValueError):
        sweep("stochastic", 1.0, 1.0, f, seeds=0)
