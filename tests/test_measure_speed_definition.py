"""Which speed a locomotion trial reports (issue 22, item 9): the path length of the
cycle-averaged path over its duration (``mean_speed_mm_s``, used by every result) and the
net displacement over the same duration (``net_speed_mm_s``). They agree on a straight
run; on a free run that turns the net speed is lower by the chord/arc ratio."""

from __future__ import annotations

import numpy as np
import pytest

from threep_analysis.measure.locomotion import TRIALS_COLUMNS, analyze_trial, cycle_averaged_path

RATE_HZ, F_HZ, V_MM_S = 1000.0, 20.0, 40.0
T = np.arange(3000) / RATE_HZ  # 3 s, 60 drive cycles


def _gait(xy_of_s):
    """Body at arc length s(t) = V t plus a 1 mm surge at the drive frequency."""
    s = V_MM_S * T + 1.0 * np.sin(2 * np.pi * F_HZ * T)
    return xy_of_s(s)


def test_straight_run_both_speeds_agree():
    p = cycle_averaged_path(_gait(lambda s: np.column_stack([s, 0 * s])), 1 / RATE_HZ, F_HZ)
    assert p.mean_speed_mm_s == pytest.approx(V_MM_S, rel=1e-3)
    assert p.net_speed_mm_s == pytest.approx(p.mean_speed_mm_s, rel=1e-9)


def test_turning_run_net_speed_is_the_chord_over_the_arc():
    r = 60.0  # mm: the run turns through 2 rad over 120 mm of path
    p = cycle_averaged_path(_gait(lambda s: np.column_stack([r * np.sin(s / r),
                                                             r * (1 - np.cos(s / r))])),
                            1 / RATE_HZ, F_HZ)
    assert p.mean_speed_mm_s == pytest.approx(V_MM_S, rel=5e-3)  # along the path
    theta = p.length_mm / r  # angle turned over the averaged path
    chord_over_arc = 2 * np.sin(theta / 2) / theta
    assert p.net_speed_mm_s == pytest.approx(p.mean_speed_mm_s * chord_over_arc, rel=1e-3)
    assert p.net_speed_mm_s < 0.9 * p.mean_speed_mm_s


def test_both_speeds_are_in_the_trial_row():
    xyz = np.column_stack([_gait(lambda s: np.column_stack([s, 0 * s])), np.zeros(T.size)])
    row = analyze_trial("t1", T, xyz, F_HZ, "free", 1.0).row
    assert list(row) == TRIALS_COLUMNS
    assert row["net_speed_mm_s"] == pytest.approx(row["mean_speed_mm_s"], rel=1e-9)
