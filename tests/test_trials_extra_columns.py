"""trials.csv may carry extra columns (operator, date, surface, ...): accepted by the
validator, kept as text by the loader and carried into the per-trial results (issue 22,
item 9); a misspelt known column is still refused with a did-you-mean hint."""

from __future__ import annotations

import pandas as pd
import reliability_helpers as H
from io_helpers import make_good_dataset

from threep_analysis.io.dataset import load_dataset
from threep_analysis.io.validate import errors_of, extra_columns, validate_dataset

EXTRA = {"operator": "ab", "date": "2026-03-01", "surface": "felt 2"}


def _with_extra(tmp_path, **more):
    raw = make_good_dataset(tmp_path / "raw" / "tiny")
    t = H.read_trials(raw)
    for c, v in {**EXTRA, **more}.items():
        t[c] = v
    H.write_trials(raw, t)
    return raw


def test_extra_columns_are_accepted_and_loaded_as_text(tmp_path):
    raw = _with_extra(tmp_path)
    assert errors_of(validate_dataset(raw)) == []
    trials = load_dataset(raw).trials
    assert trials[list(EXTRA)].drop_duplicates().to_dict("records") == [EXTRA]


def test_a_misspelt_known_column_is_not_an_extra_column(tmp_path):
    assert extra_columns(["trial", "operator", "frequncy_hz", "rate", "2nd", "my col"]) == [
        "operator"]
    raw = _with_extra(tmp_path, frequncy_hz="10")
    msgs = [p.message for p in errors_of(validate_dataset(raw))]
    assert any("unknown column 'frequncy_hz'" in m and "did you mean 'frequency_hz'?" in m
               for m in msgs), msgs


def test_extra_columns_reach_the_locomotion_results(tmp_path):
    raw = _with_extra(tmp_path, used="x")  # a result column's name: noted, not carried
    out = H.run_stages(raw, tmp_path / "res", n_boot=50)
    assert out.codes["locomotion"] == 0, out.stderr
    got = pd.read_csv(tmp_path / "res" / "locomotion" / "trials.csv", dtype=str,
                      keep_default_na=False)
    assert list(got.columns[-3:]) == list(EXTRA)
    assert got[list(EXTRA)].drop_duplicates().to_dict("records") == [EXTRA]
    assert set(got["used"]) <= {"True", "False"}
    notes = out.stage("locomotion")["notes"]
    assert any("extra column 'used' not carried" in n for n in notes), notes


def test_extra_columns_reach_the_stopping_fits(tmp_path):
    raw = _with_extra(tmp_path)
    out = H.run_stages(raw, tmp_path / "res", n_boot=50)
    assert out.failed is None, out.stderr
    got = pd.read_csv(tmp_path / "res" / "friction" / "stopping.csv", dtype=str,
                      keep_default_na=False)
    assert list(got["trial"]) == ["stop_tunnel_1"]
    assert got[list(EXTRA)].to_dict("records") == [EXTRA]
