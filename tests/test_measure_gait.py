"""Within-cycle gait numbers (measure.gait) on synthetic velocity series."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from threep_analysis.measure.gait import gait_table, within_cycle_gait

F_HZ = 30.0


def _t(n_cycles: int = 40, spc: int = 20) -> np.ndarray:
    return np.arange(n_cycles * spc) / (spc * F_HZ)


def test_stop_start_series_stops_every_cycle_and_is_drive_locked():
    t = _t()
    v = 150.0 * np.abs(np.sin(2 * np.pi * F_HZ * t))  # two-anchor stop-start, from rest
    m = within_cycle_gait(t, v, F_HZ)
    assert m["n_cycles"] == 40
    assert m["stop_fraction"] == 1.0
    assert m["drive_locked_share"] > 0.99
    assert m["cycle_modulation"] < 1e-9


def test_glide_with_slow_modulation_never_stops_and_is_not_drive_locked():
    t = _t()
    rng = np.random.default_rng(0)
    v = (100.0 + 15.0 * np.sin(2 * np.pi * 7.0 * t) + 10.0 * np.sin(2 * np.pi * F_HZ * t)
         + rng.normal(0.0, 1.0, t.size))
    m = within_cycle_gait(t, v, F_HZ)
    assert m["stop_fraction"] == 0.0
    assert m["drive_locked_share"] < 0.5
    assert m["cycle_modulation"] > 0.03


def test_some_cycles_stop():
    t = _t()
    k = np.floor(t * F_HZ).astype(int)
    lift = np.where(k % 4 == 0, 60.0, 0.0)  # every 4th cycle the body keeps moving
    v = lift + 150.0 * np.abs(np.sin(2 * np.pi * F_HZ * t))
    assert within_cycle_gait(t, v, F_HZ)["stop_fraction"] == pytest.approx(0.75)


def test_nan_cycles_are_not_counted_and_short_series_give_nan():
    t = _t()
    v = 150.0 * np.abs(np.sin(2 * np.pi * F_HZ * t))
    v[:30] = np.nan  # first cycle and half of the second lost
    assert within_cycle_gait(t, v, F_HZ)["n_cycles"] == 38
    m = within_cycle_gait(t[:25], v[:25], F_HZ)
    assert m["n_cycles"] == 0 and np.isnan(m["stop_fraction"])
    with pytest.raises(ValueError, match="one length"):
        within_cycle_gait(t, v[:-1], F_HZ)


def test_gait_table_per_trial_and_missing_columns():
    t = _t()
    kin = pd.DataFrame({"trial": ["a"] * t.size + ["b"] * t.size, "time_s": np.r_[t, t],
                        "body_vel_kf_mm_s": np.r_[150 * np.abs(np.sin(2 * np.pi * F_HZ * t)),
                                                  100 + 0 * t]})
    trials = pd.DataFrame({"trial": ["a", "b"], "frequency_hz": [F_HZ, F_HZ], "setup": "free"})
    g = gait_table(kin, trials).set_index("trial")
    assert g.loc["a", "stop_fraction"] == 1.0 and g.loc["b", "stop_fraction"] == 0.0
    with pytest.raises(ValueError, match="body_vel_kf_mm_s"):
        gait_table(kin.drop(columns="body_vel_kf_mm_s"), trials)
