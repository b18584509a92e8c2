"""Virtual lab, full ``paper`` preset: generation time and the full speed-frequency shape.

Slow (about 20-30 s on 2 cores); run with ``pytest -m slow tests/test_lab_slow.py``.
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
    _, truth, _ = paper
    for setup, amp in (("tunnel", 1.0), ("tunnel", 0.5), ("free", 1.0)):
        f, v = _speeds(truth, setup, amp)
        keep = f != 50
        # rising overall (allowing small non-monotonic noise between neighbours)
        assert np.all(np.diff(v[keep]) > -0.03 * v[keep][1:])
        # roughly linear up to 100 Hz: speed per cycle within a factor 2 of 100 Hz's
        low = (f >= 20) & (f <= 100) & keep
        per_cycle = v[low] / f[low]
        assert per_cycle.max() / per_cycle.min() < 2.0
        # saturating above 100 Hz: slope 100-250 Hz lower than 20-100 Hz
        s_lo = np.polyfit(f[low], v[low], 1)[0]
        hi = f >= 100
        assert np.polyfit(f[hi], v[hi], 1)[0] < s_lo
        # the 50 Hz dip, narrow: 40 and 60 Hz are not dips
        i = int(np.flatnonzero(f == 50)[0])
        assert v[i] < 0.9 * 0.5 * (v[i - 1] + v[i + 1])
    assert truth["quantities"]["locomotion.dip_frequencies_hz"] == [50.0]
    ft, vt = _speeds(truth, "tunnel", 1.0)
    ff, vf = _speeds(truth, "free", 1.0)
    assert vt[ft >= 150].mean() < vf[ff >= 150].mean()
    assert 330 < truth["quantities"]["locomotion.max_speed_mm_s"] < 520


def test_paper_forces_match_the_paper(paper):
    _, truth, _ = paper
    q, sd = truth["quantities"], truth["quantity_sd"]
    assert q["friction.drag_peak_force_mN"] == pytest.approx(21.1, rel=0.15)
    assert q["friction.self_pull_peak_force_mN"] == pytest.approx(47.0, rel=0.15)
    assert sd["friction.self_pull_peak_force_mN"] == pytest.approx(18.0, rel=0.35)
    assert q["friction.mu_minus"] == pytest.approx(0.33, rel=0.1)
    assert q["friction.mu_plus"] == pytest.approx(9.6, rel=0.15)
