"""Headline table: paper values beside estimates (and truth), marks, HTML, CSV, bad input."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest

from threep_analysis.io.errors import DataError
from threep_analysis.reporting import PAPER, build_headline, render_headline_html, write_headline
from threep_analysis.reporting.headline import main

REPO = Path(__file__).resolve().parents[1]


def _e(value, ci=None, **kw) -> dict:
    return {"value": value, "ci95": ci, "units": "1", "method": "test", "n_trials": 3, **kw}


def _summary(**over) -> dict:
    q = {
        "transmission.effective_length_ratio": _e(0.61, [0.59, 0.63]),
        "friction.drag_peak_force_mN": _e(25.0, [24.0, 26.0], sd=3.0),
        "friction.force_asymmetry_ratio": _e(35.0, [28.0, 45.0]),
        "locomotion.breakpoints_hz": _e([98.0, 180.0], [[90.0, 110.0], [175.0, 190.0]]),
        "locomotion.dip_frequencies_hz": _e([50.0, 150.0], None),
        "locomotion.vertical_sd_slope_mm_per_hz": _e(0.002, [-0.001, 0.004]),
        "claws.p_stick": _e({"a": 0.4, "b_per_hz": 0.016, "c": 0.02},
                            {"a": [0.3, 0.5], "b_per_hz": [0.01, 0.02], "c": [0.03, 0.05]}),
    }
    q.update(over)
    return {"quantities": q, "excluded_trials": []}


def _row(t: pd.DataFrame, quantity: str) -> pd.Series:
    return t.loc[t["quantity"] == quantity].iloc[0]


def test_every_paper_row_names_a_documented_summary_key() -> None:
    doc = (REPO / "docs" / "contributing.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^\| `([a-z_]+\.[A-Za-z0-9_]+)` \|", doc, flags=re.M))
    assert documented, "summary-key table not found in docs/contributing.md"
    assert {r.key for r in PAPER} <= documented
    assert len({r.quantity for r in PAPER}) == len(PAPER)


def test_ci_containing_and_excluding_the_paper_value() -> None:
    t = build_headline(_summary())
    assert len(t) == len(PAPER)
    r = _row(t, "effective length ratio L_eff/L")
    assert r.estimate == 0.61 and (r.ci95_low, r.ci95_high) == (0.59, 0.63)
    assert r.vs_paper == "consistent" and not r.paper_excluded
    r = _row(t, "drag peak force")  # 21.1 outside [24, 26]
    assert r.paper_excluded and r.vs_paper == "EXCLUDES" and r.sd == 3.0
    r = _row(t, "second speed breakpoint")  # list index 1 with its own CI; 170 < 175
    assert r.estimate == 180.0 and r.ci95_low == 175.0 and r.paper_excluded
    assert not _row(t, "first speed breakpoint").paper_excluded
    r = _row(t, "P_stick c")  # dict component with its own CI; 0.024 < 0.03
    assert r.estimate == 0.02 and r.ci95_low == 0.03 and r.paper_excluded
    assert not _row(t, "P_stick b").paper_excluded


def test_force_ratio_is_checked_against_40_and_29() -> None:
    t = build_headline(_summary())
    r = _row(t, "force ratio \u00b5+/\u00b5\u2212")
    assert not r.paper_excluded and r.vs_paper.startswith("consistent")
    t = build_headline(_summary(**{"friction.force_asymmetry_ratio": _e(38.0, [33.0, 45.0])}))
    r = _row(t, "force ratio \u00b5+/\u00b5\u2212")
    assert r.paper_excluded and "EXCLUDES 29.1" in r.vs_paper and "consistent 40" in r.vs_paper


def test_dips_slope_missing_and_no_ci() -> None:
    t = build_headline(_summary())
    r = _row(t, "narrow-band speed dip")
    assert r.estimate_text == "50, 150" and not r.paper_excluded and math.isnan(r.estimate)
    t2 = build_headline(_summary(**{"locomotion.dip_frequencies_hz": _e([], None)}))
    assert _row(t2, "narrow-band speed dip").paper_excluded
    r = _row(t, "vertical sd vs frequency (slope)")
    assert r.vs_paper == "CI includes 0" and not r.paper_excluded
    t3 = build_headline(_summary(**{"locomotion.vertical_sd_slope_mm_per_hz":
                                    _e(-0.002, [-0.004, -0.001])}))
    assert _row(t3, "vertical sd vs frequency (slope)").paper_excluded
    r = _row(t, "maximum speed")  # not in the summary
    assert r.estimate_text == "not estimated" and not r.paper_excluded
    t4 = build_headline(_summary(**{"friction.mu_plus": _e(20.0, None)}))
    r = _row(t4, "\u00b5+ (propulsive friction coefficient)")
    assert r.vs_paper == "no CI" and not r.paper_excluded  # never judged without a CI


def test_truth_column() -> None:
    truth = {"quantities": {
        "transmission.effective_length_ratio": 0.6,   # inside [0.59, 0.63]
        "friction.drag_peak_force_mN": 27.0,          # outside [24, 26]
        "locomotion.breakpoints_hz": [None, None],    # undefined for this lab setting
        "locomotion.dip_frequencies_hz": [50.0],      # estimate found 50 and 150
        "claws.p_stick": {"a": 0.41, "b_per_hz": 0.015, "c": 0.04},
    }}
    t = build_headline(_summary(), truth)
    assert _row(t, "effective length ratio L_eff/L").vs_truth == "consistent"
    r = _row(t, "drag peak force")
    assert r.truth == 27.0 and r.truth_excluded and r.vs_truth == "EXCLUDES"
    r = _row(t, "first speed breakpoint")
    assert r.truth_text == "undefined" and not r.truth_excluded and r.vs_truth == ""
    r = _row(t, "narrow-band speed dip")
    assert r.truth_text == "50" and r.truth_excluded and r.vs_truth == "DIFFERS"
    assert _row(t, "P_stick c").vs_truth == "consistent"
    assert int(t["truth_excluded"].sum()) == 2
    no_truth = build_headline(_summary())
    assert not no_truth["truth_excluded"].any() and (no_truth["vs_truth"] == "").all()


def test_html_marks_ascii_and_truth_columns() -> None:
    excl = [{"trial": "L017", "stage": "locomotion", "reason": "only 3 tracked frames <x>"}]
    notes = ["locomotion: breakpoints need tunnel full-amplitude trials at >= 7 frequencies"]
    t = build_headline(_summary(), {"quantities": {"friction.drag_peak_force_mN": 27.0}})
    page = render_headline_html(t, "demo", "data/truth/demo.json", excl, notes)
    assert page.isascii()
    assert page.count('class="st excl"') == int(t["paper_excluded"].sum() + t["truth_excluded"].sum())
    assert "<th>truth</th>" in page and "data/truth/demo.json" in page
    assert "L017" in page and "only 3 tracked frames &lt;x&gt;" in page  # escaped
    assert "&gt;= 7 frequencies" in page
    assert page.count("<tr class=\"sec\">") == len({r.section for r in PAPER})
    plain = render_headline_html(build_headline(_summary()), "real")
    assert "<th>truth</th>" not in plain and "No truth file" in plain


def test_write_headline_files_and_cli(tmp_path: Path) -> None:
    s = _summary()
    s["excluded_trials"] = [{"trial": "D001", "stage": "friction", "reason": "saturated"}]
    (tmp_path / "summary.json").write_text(json.dumps(s))
    (tmp_path / "loco.json").write_text(json.dumps({"stage": "locomotion", "quantities": {},
                                                    "notes": ["a note"]}))
    (tmp_path / "truth.json").write_text(json.dumps({"quantities": {
        "friction.drag_peak_force_mN": 25.5}}))
    html, csv = tmp_path / "out" / "headline.html", tmp_path / "out" / "headline.csv"
    rc = main(["--summary", str(tmp_path / "summary.json"), "--stages", str(tmp_path / "loco.json"),
               "--truth", str(tmp_path / "truth.json"), "--html", str(html), "--csv", str(csv)])
    assert rc == 0
    page = html.read_text()
    assert "locomotion: a note" in page and "D001" in page and "saturated" in page
    back = pd.read_csv(csv)
    assert list(back["quantity"]) == [r.quantity for r in PAPER]
    assert back.loc[back["quantity"] == "drag peak force", "truth"].item() == 25.5
    # a quantity not estimated says why: its stage did not run, or see that stage's notes
    why = back.set_index("quantity")["vs_paper"]
    assert why["maximum speed"] == "not estimated: see the locomotion notes"
    assert why["\u00b5\u2212 (resistive friction coefficient)"] == \
        "not estimated: no stopping tests in this dataset"
    assert "not estimated: no stopping tests in this dataset" in page
    # deterministic: a second write gives identical bytes
    first = (page, csv.read_bytes())
    write_headline(tmp_path / "summary.json", html, csv, [tmp_path / "loco.json"],
                   tmp_path / "truth.json")
    assert (html.read_text(), csv.read_bytes()) == first


def test_bad_input_names_the_file(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "summary.json"
    bad.write_text('{"quantities": {,}}')
    with pytest.raises(DataError, match=r"summary\.json: line 1, column 17"):
        write_headline(bad, tmp_path / "h.html", tmp_path / "h.csv")
    bad.write_text('{"excluded_trials": []}')
    with pytest.raises(DataError, match=r"summary\.json.*'quantities' missing"):
        write_headline(bad, tmp_path / "h.html", tmp_path / "h.csv")
    (tmp_path / "ok.json").write_text(json.dumps(_summary()))
    (tmp_path / "truth.json").write_text("[1, 2]")
    rc = main(["--summary", str(tmp_path / "ok.json"), "--truth", str(tmp_path / "truth.json"),
               "--html", str(tmp_path / "h.html"), "--csv", str(tmp_path / "h.csv")])
    assert rc == 2 and "truth.json: truth file must be a JSON object" in capsys.readouterr().err
    assert not (tmp_path / "h.html").exists()
