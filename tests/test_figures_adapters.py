"""Adapters from stage outputs to figure inputs: shapes, values, and that the adapted
tables build figures that pass the checks."""

from __future__ import annotations

import figure_helpers as H
import numpy as np
import pandas as pd
import pytest

from threep_analysis.figures import adapters as A
from threep_analysis.figures import checks as C
from threep_analysis.figures.friction import friction_figure
from threep_analysis.figures.transmission import fig6, output_displacement_mm
from threep_analysis.io.errors import DataError
from threep_analysis.units import G_MM_S2


def test_bench_adapter_rebuilds_rigid_model_with_offset(tmp_path):
    b = H.bench_table()
    offset = 0.05
    stage = pd.DataFrame({"trial": "bench_r1", "time_s": b["time_s"] + 1.0, "input_mm": b["input_mm"],
                          "output_mm": b["output_mm"] + offset, "fitted_mm": output_displacement_mm(b["input_mm"], 10.0, 3.0) + offset})
    out = A.bench_for_fig6(stage, 0.6)
    assert out["time_s"].iloc[0] == 0.0
    want = output_displacement_mm(b["input_mm"].to_numpy(), 10.0, 5.0) + offset
    assert np.allclose(out["output_rigid_mm"], want, equal_nan=True)
    r = fig6(out, tmp_path / "f6", 0.6)
    assert C.check_bench(r.csv, effective_length_ratio=0.6) == []
    with pytest.raises(DataError, match="not present"):
        A.bench_for_fig6(stage, 0.6, trial="nope")


def test_amplitude_adapter_means_over_trials():
    sweep = pd.DataFrame({"trial": ["t1", "t2", "t1", "t2", "t3"], "role": ["claw_front"] * 4 + ["claw_front"],
                          "frequency_hz": [10.0, 10.0, 20.0, 20.0, 10.0], "amplitude": [1, 1, 1, 1, 0.5],
                          "amplitude_mm": [0.8, 1.0, 0.9, 0.9, 0.4]})
    out = A.amplitude_for_fig13(sweep)
    assert list(out["amplitude_mm"]) == pytest.approx([0.9, 0.9])
    assert out["sd_mm"].iloc[0] == pytest.approx(np.std([0.8, 1.0], ddof=1))
    with pytest.raises(DataError, match="amplitude"):
        A.amplitude_for_fig13(sweep, amplitude=0.25)


def test_conditions_adapter_renames_stage_columns():
    c = H.condition_table().rename(columns={"mean_speed_mm_s": "speed_mean_mm_s", "sd_mm_s": "speed_sd_mm_s"})
    out = A.conditions_for_fig8(c)
    assert C.check_speed_curve(out) == []


def test_example_trials_pick_nearest_distinct_used_trials():
    trials = pd.DataFrame({"trial": ["a", "b", "c", "d", "e"], "setup": ["free"] * 4 + ["tunnel"],
                           "amplitude": 1.0, "frequency_hz": [30.0, 60.0, 120.0, 200.0, 50.0],
                           "used": [True, True, True, False, True]})
    out = A.example_trials(trials, (30, 50, 110, 200))
    assert list(out["trial"]) == ["a", "b", "c"]  # d is not used, e is a tunnel run
    # a dataset without full-drive runs shows its largest drive amplitude
    half = trials.assign(amplitude=[0.5, 0.5, 0.3, 0.5, 0.5])
    assert list(A.example_trials(half, (30, 50, 110, 200))["trial"]) == ["a", "b"]
    with pytest.raises(DataError, match="no used trials"):
        A.example_trials(trials.assign(used=False))


def test_fractions_and_phase_adapters():
    fr = H.fractions_table()
    per_trial = pd.concat([fr.assign(trial=f"t{k}", setup="free") for k in range(3)], ignore_index=True)
    out = A.fractions_for_fig9(per_trial)
    assert np.allclose(out["p_stick"], fr["p_stick"]) and np.allclose(out["p_stick_sd"], 0.0)
    assert C.check_claw_fractions(out, H.PAPER_FIT) == []
    kin, trials = H.kinematics_table(freqs=(30.0, 110.0, 200.0))
    kin["claw_front_vel_mm_s"] = kin["body_vel_kf_mm_s"]
    tr = trials.assign(setup="free", amplitude=1.0, used=True)
    ph = A.claw_phase_table(kin, tr, (30, 130, 230))
    assert set(ph["frequency_hz"]) == {30.0, 110.0, 200.0}
    assert ph["phase"].between(0, 1, inclusive="left").all()


def test_stopping_adapter_with_measured_fit_passes_friction_checks(tmp_path):
    from types import SimpleNamespace

    rng = np.random.default_rng(11)
    t = np.arange(0.0, 0.08, 1 / 2000)
    v0, a, t0 = 120.0, 0.33 * G_MM_S2, 0.02  # cruise until t0, then decelerate to rest
    ts = t0 + v0 / a
    x = np.where(t < t0, v0 * t, np.where(t < ts, v0 * t0 + v0 * (t - t0) - 0.5 * a * (t - t0) ** 2, v0 * t0 + 0.5 * v0**2 / a))
    xm = x + 0.005 * rng.standard_normal(t.size)
    res = SimpleNamespace(decel_mm_s2=a, v0_mm_s=v0, t_stop_s=ts, x_stop_mm=v0 * t0 + 0.5 * v0**2 / a, mu_minus=a / G_MM_S2)
    st = A.stopping_for_friction(t, xm, res)
    tabs = H.friction_tables()
    tabs["stopping"] = st
    r = friction_figure(**tabs, out_stem=tmp_path / "fr", mu_minus=res.mu_minus)
    assert C.check_friction(r.csv, {"friction.mu_minus": res.mu_minus}) == []
    assert np.allclose(st["fit_mm"], x)
    assert any("mu_minus" in p for p in C.check_friction(r.csv, {"friction.mu_minus": 0.5}))
