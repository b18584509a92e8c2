"""Fig. 8a overlay: fit one condition, predict the others."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from threep_analysis.io.errors import DataError
from threep_analysis.model.kinematics import output_amplitude_ratio
from threep_analysis.model.overlay import curve_grid_hz, fit_overlay, write_overlay
from threep_analysis.model.sweep import sweep

CLAW = {"p_forward": 0.559, "p_stick": {"a": 0.388, "b_per_hz": 0.015, "c": 0.024}}
TRUE = {"force_scale_hz": 170.0, "gamma": 0.8, "beta": 0.35}
FAST = {"n_cycles_fit": 200, "n_cycles_eval": 400, "seeds_eval": 2}


def _table(noise: float = 0.02, seed: int = 5) -> pd.DataFrame:
    f = np.arange(10.0, 251.0, 20.0)
    rng = np.random.default_rng(seed)
    r = output_amplitude_ratio(0.5)
    rows = []
    for setup, amp, A in [("tunnel", 1.0, 0.89), ("tunnel", 0.5, 0.89 * r), ("free", 1.0, 0.89)]:
        d = sweep("stochastic", TRUE["gamma"], TRUE["beta"], f, amplitude_mm=A, claw_fit=CLAW,
                  force_scale_hz=TRUE["force_scale_hz"], force_amplitude_mm=0.89, seed=99,
                  n_cycles=1000)
        y = d["mean_speed_mm_s"].to_numpy() * (1 + noise * rng.standard_normal(f.size))
        rows.append(pd.DataFrame({"setup": setup, "amplitude": amp, "frequency_hz": f,
                                  "mean_speed_mm_s": y, "sd_mm_s": 0.1 * y, "n": 3}))
    return pd.concat(rows, ignore_index=True)


def test_overlay_recovers_parameters_and_predicts(tmp_path):
    tab = _table()
    res = fit_overlay(tab, CLAW, 0.89, **FAST)
    v = res.params["values"]
    assert v["force_scale_hz"] == pytest.approx(TRUE["force_scale_hz"], rel=0.1)
    assert v["beta"] == pytest.approx(TRUE["beta"], abs=0.1)
    assert v["gamma"] == pytest.approx(TRUE["gamma"], abs=0.25)
    assert set(res.fit["setup"]) == {"tunnel"} and (res.fit["amplitude"] == 1.0).all()
    assert len(res.prediction) == 2 * len(res.fit)
    # predictions of unfitted conditions are about as good as the fit (2 % noise)
    scale = tab["mean_speed_mm_s"].abs().mean()
    assert res.params["rmse_fit_mm_s"] < 0.05 * scale
    for rmse in res.params["rmse_prediction_mm_s"].values():
        assert rmse < 0.06 * scale
    half = res.prediction[res.prediction["amplitude"] == 0.5]
    assert half["model_amplitude_mm"].iloc[0] == pytest.approx(0.89 * output_amplitude_ratio(0.5))
    np.testing.assert_allclose(res.prediction["residual_mm_s"],
                               res.prediction["mean_speed_mm_s"] - res.prediction["model_speed_mm_s"])
    paths = write_overlay(res, tmp_path)
    for name in ("fit.csv", "prediction.csv", "params.json", "curves.csv"):
        assert (tmp_path / name).exists()
    pred = pd.read_csv(paths["prediction"])
    assert {"residual_mm_s", "std_residual", "model_speed_mm_s"} <= set(pred.columns)
    params = json.loads(paths["params"].read_text())
    assert params["free"] == ["force_scale_hz", "gamma", "beta"]
    curves = pd.read_csv(paths["curves"])  # the dashed lines span the measured range
    assert curves["frequency_hz"].min() == tab["frequency_hz"].min()
    assert curves["frequency_hz"].max() == tab["frequency_hz"].max()


def test_curve_grid_follows_the_measured_frequencies():
    np.testing.assert_array_equal(curve_grid_hz(np.arange(10, 251, 10)),
                                  np.arange(10.0, 250.0 + 1e-9, 2.5))  # the paper's grid
    g = curve_grid_hz([400.0, 5.0, 60.0, np.nan])  # a 5-400 Hz dataset, unsorted
    assert g[0] == 5.0 and g[-1] == 400.0 and np.all(np.diff(g) > 0)
    assert np.max(np.diff(g)) <= 2.5 + 1e-9
    assert len(curve_grid_hz(np.linspace(1, 5000, 30))) == 400  # capped
    np.testing.assert_array_equal(curve_grid_hz([50.0, 50.0]), [50.0])


def test_overlay_misfit_is_visible():
    """With beta fixed far from the truth the fit is clearly worse."""
    tab = _table(noise=0.0)
    good = fit_overlay(tab, CLAW, 0.89, **FAST)
    bad = fit_overlay(tab, CLAW, 0.89, free=("force_scale_hz", "gamma"), initial={"beta": 1.0}, **FAST)
    assert bad.params["values"]["beta"] == 1.0
    assert bad.params["objective_weighted_rss"] > 4 * good.params["objective_weighted_rss"]


def test_overlay_bad_input():
    tab = _table()
    with pytest.raises(DataError, match="missing column"):
        fit_overlay(tab.drop(columns=["sd_mm_s"]), CLAW, 0.89, **FAST)
    bad = tab.copy()
    bad.loc[3, "frequency_hz"] = -10.0
    with pytest.raises(DataError, match="row 3, column frequency_hz"):
        fit_overlay(bad, CLAW, 0.89, **FAST)
    with pytest.raises(DataError, match="setup == 'tunnel'"):
        fit_overlay(tab[tab["setup"] == "free"], CLAW, 0.89, **FAST)


def test_overlay_ci_contains_truth_and_flags_a_bound():
    """The CI of each fitted parameter contains the generating value; with gamma's upper
    bound set below the truth the fit ends at that bound and says so."""
    tab = _table()
    res = fit_overlay(tab, CLAW, 0.89, **FAST)
    ci = res.params["ci95"]
    for name, true in TRUE.items():
        lo, hi = ci[name]
        assert lo <= true <= hi, (name, lo, hi)
    for name in ("force_scale_hz",):  # well determined by a 2 %-noise table
        lo, hi = ci[name]
        assert hi - lo < 0.5 * (res.params["bounds"][name][1] - res.params["bounds"][name][0])
    assert res.params["at_bound"] == []
    a_lo, a_hi = ci["a_plus_mm_s2"]
    assert a_lo < res.params["values"]["a_plus_mm_s2"] < a_hi
    capped = fit_overlay(tab, CLAW, 0.89, bounds={"gamma": (0.0, 0.5)}, **FAST)
    assert capped.params["values"]["gamma"] == pytest.approx(0.5, abs=1e-3)
    assert capped.params["at_bound"] == ["gamma"]
    assert capped.params["ci95"]["gamma"][1] == 0.5  # one-sided: clipped at the bound
