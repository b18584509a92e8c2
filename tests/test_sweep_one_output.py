"""A transmission sweep may track one output (issue 22, item 9): the point map names one
of output_front / output_rear and the sweep's amplitude is that output's; naming one point
for both roles (the old workaround) is refused instead of silently averaging it with
itself."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import reliability_helpers as H
from workflow_helpers import generate_quick

from threep_analysis.io.validate import errors_of, validate_dataset


def _sweep_only(tmp_path: Path) -> Path:
    raw = generate_quick(tmp_path, "sw", 7)
    H.keep_trials(raw, lambda df: df["experiment"] == "transmission_sweep")
    return raw


def test_a_sweep_with_one_output_role_is_analysed(tmp_path: Path):
    raw = _sweep_only(tmp_path)
    assert H.run_stages(raw, tmp_path / "both", n_boot=50).failed is None
    H.edit_meta(raw, lambda m: m["points"]["transmission_sweep"].pop("output_rear"))
    assert errors_of(validate_dataset(raw)) == []
    one = H.run_stages(raw, tmp_path / "one", n_boot=50)
    assert one.failed is None, one.stderr
    s1 = pd.read_csv(tmp_path / "one" / "transmission" / "sweep.csv")
    s2 = pd.read_csv(tmp_path / "both" / "transmission" / "sweep.csv")
    assert set(s1["role"]) == {"output_front"} and set(s2["role"]) == {"output_front",
                                                                         "output_rear"}
    front = s2[s2["role"] == "output_front"].reset_index(drop=True)
    pd.testing.assert_series_equal(s1["amplitude_mm"], front["amplitude_mm"])
    assert "transmission.amplitude_flatness" in one.summary["quantities"]


def test_one_point_named_for_both_output_roles_is_refused(tmp_path: Path):
    raw = _sweep_only(tmp_path)
    H.edit_meta(raw, lambda m: m["points"]["transmission_sweep"].update(output_rear="pt1"))
    msgs = [(p.location, p.message) for p in errors_of(validate_dataset(raw))]
    assert msgs == [("key points.transmission_sweep.output_rear",
                     "point 'pt1' is named for two roles (output_front, output_rear); one "
                     "point tracked for transmission_sweep? name it for one role only")], msgs
    H.edit_meta(raw, lambda m: m["points"].update(transmission_sweep={}))
    msgs = [p.message for p in errors_of(validate_dataset(raw))]
    assert any("names none of output_front, output_rear" in m for m in msgs), msgs
