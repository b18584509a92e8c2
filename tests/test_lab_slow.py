"""Virtual lab, full ``paper`` preset: generation time and the full speed-frequency shape.

Slow (about 15-40 s on 2 cores); run with ``pytest -m slow tests/test_lab_slow.py``.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from threep_analysis.io.validate import validate_dataset
from threep_analysis.lab.generate import generate_dataset

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    root = tmp_path_factory.mktemp("paper")
    t0 = time.perf_counter()
    generate_dataset(root / "raw" / "demo", root / "truth.json", seed=0, preset="paper")
    elapsed = time.perf_counter() - t0
    return root / "raw" / "demo", json.loads((root / "truth.json").read_text()), elapsed


def _speeds(truth, setup, amp):
    c = sorted((c["frequency_hz"], c["mean_speed_mm_s"]) for c in truth["conditions"]
               if c["setup"] == setup and c["amplitude"] == amp)
    return np.array([x[0] for x in c]), np.array([x[1] for x in c])


def _segment_slopes(f, v):
    """Least-squares slopes (mm/s per Hz) over 10-100, 100-170 and 170-250 Hz, 50 Hz excluded."""
    keep = f != 50

    def slope(lo, hi):
        m = (f >= lo) & (f <= hi) & keep
        return np.polyfit(f[m], v[m], 1)[0]

    return slope(10, 100), slope(100, 170), slope(170, 250)


def test_paper_preset_is_fast_and_valid(paper):
    ds, truth, elapsed = paper
    assert elapsed < 60.0
    assert validate_dataset(ds) == []
    n = {}
    for v in truth["trials"].values():
        if "setup" in v:
            n[(v["setup"], v["amplitude"], v["frequency_hz"])] = n.get(
                (v["setup"], v["amplitude"], v["frequency_hz"]), 0) + 1
    assert len(n) == 3 * 25 and min(n.values()) >= 3


def test_paper_speed_shape(paper):
    """Linear rise to ~100 Hz, plateau ~100-170 Hz, second rise, narrow 50 Hz dip."""
    _, truth, _ = paper
    for setup, amp in (("tunnel", 1.0), ("free", 1.0)):
        f, v = _speeds(truth, setup, amp)
        s_lo, s_mid, s_hi = _segment_slopes(f, v)
        assert s_mid < 0.25 * s_lo, (setup, s_lo, s_mid, s_hi)
        assert s_hi > s_mid + 0.5, (setup, s_lo, s_mid, s_hi)
        # the 50 Hz dip, narrow: 40 and 60 Hz are not dips
        i = int(np.flatnonzero(f == 50)[0])
        assert v[i] < 0.9 * 0.5 * (v[i - 1] + v[i + 1])
    assert 50.0 in truth["quantities"]["locomotion.dip_frequencies_hz"]
    b1, b2 = truth["quantities"]["locomotion.breakpoints_hz"]
    assert 70 <= b1 <= 130 and 120 <= b2 <= 200
    ft, vt = _speeds(truth, "tunnel", 1.0)
    ff, vf = _speeds(truth, "free", 1.0)
    fh, vh = _speeds(truth, "tunnel", 0.5)
    assert vt[ft >= 100].mean() < vf[ff >= 100].mean()
    assert vh.mean() < 0.9 * vt.mean()
    assert 380 < truth["quantities"]["locomotion.max_speed_mm_s"] < 560
    assert truth["quantities"]["locomotion.vertical_sd_slope_mm_per_hz"] > 0


def test_paper_half_amplitude_has_the_same_shape_and_is_slower(paper):
    """Half amplitude (paper: "a speed decrease ... with a similar trend"): slower than
    full amplitude at every frequency, with its own plateau over the same 100-170 Hz band
    and a second rise (LAB_VERSION 6: the catch loss depends on the frequency, not on
    the pin speed; LAB_VERSION 5 failed the plateau: +0.90 mm/s/Hz)."""
    _, truth, _ = paper
    ft, vt = _speeds(truth, "tunnel", 1.0)
    fh, vh = _speeds(truth, "tunnel", 0.5)
    assert np.array_equal(ft, fh)
    assert np.all(vh < vt), [(f, h, t) for f, h, t in zip(fh, vh, vt, strict=True) if h >= t]
    s_lo, s_mid, s_hi = _segment_slopes(fh, vh)
    assert s_mid < 0.25 * s_lo, (s_lo, s_mid, s_hi)
    assert s_hi > s_mid + 0.5, (s_lo, s_mid, s_hi)


def test_paper_forces_match_the_paper(paper):
    _, truth, _ = paper
    q, sd = truth["quantities"], truth["quantity_sd"]
    assert q["friction.drag_peak_force_mN"] == pytest.approx(21.1, rel=0.15)
    assert q["friction.self_pull_peak_force_mN"] == pytest.approx(47.0, rel=0.15)
    # spreads (paper: 21.1 +- 3.4 and 47 +- 18 mN). LAB_VERSION 6 failed both (6.5 and 41.8
    # mN); LAB 7's softer hold gives 3.1 and 25.2. The self-pull spread is still wider than
    # the paper's (known gap, docs/virtual-lab.md), hence the looser bound.
    assert 0.5 * 3.4 < sd["friction.drag_peak_force_mN"] < 1.5 * 3.4
    assert 0.5 * 18.0 < sd["friction.self_pull_peak_force_mN"] < 1.75 * 18.0
    assert q["friction.mu_minus"] == pytest.approx(0.33, rel=0.1)
    assert q["friction.mu_plus"] == pytest.approx(9.6, rel=0.15)


def _gait(truth, f_lo, f_hi, key):
    """Mean over the free full-amplitude trials in [f_lo, f_hi] Hz of a within-cycle gait
    number of the true body velocity (``measure.gait.within_cycle_gait``)."""
    vals = [v["within_cycle"][key] for v in truth["trials"].values()
            if v.get("setup") == "free" and v.get("amplitude") == 1.0
            and f_lo <= v["frequency_hz"] <= f_hi]
    assert vals, (f_lo, f_hi)
    return float(np.mean(vals))


@pytest.mark.xfail(strict=True, reason="issue 23: LAB_VERSION 7 glides through every 30 Hz cycle "
                   "(stop fraction 0.00); the candidate of docs/virtual-lab.md meets it but loses averages")
def test_paper_within_cycle_gait(paper):
    """Paper section 3.2 (Fig. 7): stop-start at 30 Hz (the body reaches near-zero speed in
    most drive cycles, not in all; the fluctuation is locked to the drive), at 50 Hz
    drive-locked fluctuations with fewer full stops, above 150 Hz a steady glide (small
    cycle-to-cycle modulation). LAB_VERSION 7 failed the first: stop fraction 0.00 at 30 Hz
    (minimum true speed 53-57 mm/s for a mean of ~100 mm/s)."""
    _, truth, _ = paper
    stop30 = _gait(truth, 30, 30, "stop_fraction")
    assert stop30 > 0.5, stop30
    assert _gait(truth, 30, 30, "drive_locked_share") > 0.4
    assert _gait(truth, 50, 50, "drive_locked_share") > 0.3
    assert _gait(truth, 50, 50, "stop_fraction") < stop30
    assert _gait(truth, 150, 250, "stop_fraction") < 0.05
    assert _gait(truth, 150, 250, "cycle_modulation") < 0.05
