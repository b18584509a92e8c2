"""Headline table: paper values beside estimates (and truth), marks, HTML, CSV, bad input."""

from __future__ import annotations

import json
import math
import os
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


PSTICK_B = "P_stick b = P_backward b (shared)"
PSTICK_C = "P_stick c (a e^(\u2212b f) + c)"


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
    r = _row(t, PSTICK_C)  # dict component with its own CI; 0.024 < 0.03
    assert r.estimate == 0.02 and r.ci95_low == 0.03 and r.paper_excluded
    assert not _row(t, PSTICK_B).paper_excluded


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
    assert _row(t, PSTICK_C).vs_truth == "consistent"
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


def test_shared_claw_parameters_are_shown_once() -> None:
    """P_backward = 1 - P_forward - P_stick shares a and b with P_stick: one row each."""
    rows = [(r.key, r.component) for r in PAPER]
    assert len(rows) == len(set(rows))
    assert ("claws.p_backward", "a") not in rows and ("claws.p_backward", "b_per_hz") not in rows
    assert ("claws.p_backward", "c") in rows
    page = render_headline_html(build_headline(_summary()), "x")
    assert "P_stick a = P_backward a (shared)" in page
    assert "P_stick b = P_backward b (shared)" in page


def test_practical_tolerance_beside_the_statistical_test() -> None:
    """A CI that excludes 0 by a physically nil slope is excluded and marked negligible;
    one far outside the tolerance is relevant; rows without a tolerance get no verdict."""
    from threep_analysis.reporting.headline import PRACTICAL_TOLERANCE

    tol = PRACTICAL_TOLERANCE["transmission.amplitude_flatness"].tol
    nil = _e(0.00026, [0.00013, 0.00038])
    t = build_headline(_summary(**{"transmission.amplitude_flatness": nil}),
                       {"quantities": {"transmission.amplitude_flatness": 0.0}})
    r = _row(t, "output amplitude slope vs frequency")
    assert r.paper_excluded and r.paper_practical == "negligible" and r.practical_tol == tol
    assert r.truth_excluded and r.truth_practical == "negligible"
    page = render_headline_html(t, "lab", "lab.json")
    assert page.count('class="st nil"') == 2 and "physically negligible" in page
    big = _e(0.05, [0.04, 0.06])
    r = _row(build_headline(_summary(**{"transmission.amplitude_flatness": big})),
             "output amplitude slope vs frequency")
    assert r.paper_excluded and r.paper_practical == "relevant"
    r = _row(t, "drag peak force")
    assert r.paper_excluded and r.paper_practical == "" and math.isnan(r.practical_tol)


def test_lab_truth_that_differs_from_the_paper_is_named() -> None:
    """The estimate agrees with the lab's truth (19.66) but not the paper (21.1): the row
    says so and gives truth - paper; real data (no truth) has no such column."""
    s = _summary(**{"friction.drag_peak_force_mN": _e(19.5, [19.0, 20.0])})
    t = build_headline(s, {"quantities": {"friction.drag_peak_force_mN": 19.66}})
    r = _row(t, "drag peak force")
    assert r.paper_excluded and not r.truth_excluded
    assert r.truth_minus_paper == pytest.approx(19.66 - 21.1)
    page = render_headline_html(t, "lab", "lab.json")
    assert "<th>truth &#8722; paper</th>" in page and "-1.44 (-6.8 %)" in page
    assert "the CI contains the lab truth, which differs from the paper" in page
    assert "For 1 of the" in page
    plain = render_headline_html(build_headline(s), "real")
    assert "truth &#8722; paper" not in plain and "lab truth" not in plain


def test_front_page_blocks_gap_verdict_and_overlay_fit(tmp_path: Path, capsys) -> None:
    """The gap verdict (any status, effects, closure, residual bands) and the overlay fit
    with CIs and an at-bound flag are written above the table; bounds from params.json."""
    residual = {"significant": True, "absolute_test_p": 0.05,
                "noise_corrected_rmse_mm_s": 12.5, "noise_corrected_rmse_mm_s_ci95": [9.0, 16.0],
                "fraction_of_gap_remaining": 0.4, "fraction_of_gap_remaining_ci95": [0.3, 0.5],
                "where": {"speed_vs_frequency": [{"setup": "free", "amplitude": 1.0,
                                                  "bands_hz": [[190.0, 250.0]]}],
                          "other_observables": {"velocity_waveform": {
                              "gait_phases_significant": [[0.1, 0.15]], "modelled_by": None}}}}
    shift = {"parameters": {"gamma": {"paper": 1.0, "recalibrated": 2.0, "final": 1.5,
                                      "ratio_recalibrated_to_paper": 2.0}},
             "heldout_rmse_mm_s_paper_default": 200.0, "heldout_rmse_mm_s_recalibrated": 40.0,
             "significant": True, "only_explanation": False,
             "independent_checks": {"braking_vs_stopping": {
                 "paper_mm_s2": 7.9e5, "recalibrated_mm_s2": 6000.0, "final_mm_s2": 4000.0,
                 "measured_mm_s2": 3300.0, "measured_se_mm_s2": 40.0}}}
    gap = {"verdict": {"status": "partially_explained", "effects": ["claw_slip"],
                       "summary": "Partially explained: found claw_slip (locomotion).",
                       "residual": {"significant": True, "per_subsystem": {"locomotion": residual}},
                       "parameter_shift": shift},
           "gap": {"before": 40.0, "after": 20.0, "closed_fraction": 0.5, "units": "mm/s",
                   "metric": "held-out RMSE (mm/s)"},
           "subsystems": {"locomotion": {"status": "partially_explained", "effects": ["claw_slip"],
                                         "selected": ["claw_slip"],
                                         "share_of_statistic_closed": {"claw_slip": 0.7},
                                         "gap": {"before": 40.0, "after": 20.0,
                                                 "closed_fraction": 0.5,
                                                 "closed_fraction_ci95": [0.4, 0.6]}}},
           "where": {"speed_vs_frequency": {"conditions": [
               {"setup": "tunnel", "amplitude": 1.0, "bands_hz": [[30.0, 100.0]]}]},
                     "vertical_oscillation": {"bands_hz": [[50.0, 50.0]]}}}
    params = {"values": {"force_scale_hz": 160.0, "gamma": 0.7, "beta": 0.2,
                         "a_plus_mm_s2": 9e5, "amplitude_mm_full": 0.89},
              "free": ["force_scale_hz", "gamma", "beta"],
              "bounds": {"force_scale_hz": [40.0, 600.0], "gamma": [0.0, 0.7], "beta": [0.02, 1.0]},
              "ci95": {"force_scale_hz": [150.0, 170.0], "gamma": [0.5, 0.7], "beta": [0.1, 0.3],
                       "a_plus_mm_s2": [8e5, 1e6]},
              "at_bound": ["gamma"], "ci_method": "test CI", "units": {"gamma": "1"},
              "fit_condition": {"setup": "tunnel", "amplitude": 1.0}, "rmse_fit_mm_s": 5.0}
    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    (tmp_path / "gap.json").write_text(json.dumps(gap))
    (tmp_path / "params.json").write_text(json.dumps(params))
    html = tmp_path / "h.html"
    rc = main(["--summary", str(tmp_path / "summary.json"), "--html", str(html), "--csv",
               str(tmp_path / "h.csv"), "--gap", str(tmp_path / "gap.json"), "--overlay",
               str(tmp_path / "params.json")])
    assert rc == 0
    page = html.read_text()
    assert page.index('id="threep-gap"') < page.index('id="threep-overlay"') < \
        page.index('class="headline"')
    assert page.count("partially_explained") == 2 and "claw_slip (70 %)" in page
    assert "closed 50 % (95 % CI 40 %&#8211;60 %)" in page
    # the residual: significance, how much (noise-corrected, CI), where; the parameter shift
    assert "Partially explained: found claw_slip (locomotion)." in page
    assert "significant (absolute test p = 0.05)" in page
    assert "noise-corrected held-out RMSE 12.5 mm/s (95 % CI [9, 16])" in page
    assert "40 % of the gap remains (95 % CI 30 %&#8211;50 %)" in page
    assert "speed free @ 1: 190&#8211;250 Hz" in page
    assert "stopping tests: 3300 &#177; 40" in page
    assert "velocity_waveform: gait phases 0.1 (modelled by no named effect)" in page
    assert "&#215;2" in page and "(significant)" in page
    assert "tunnel @ 1: 30&#8211;100 Hz" in page and "bands 50 Hz" in page
    assert "[150, 170]" in page and "[0.5, 0.7]" in page and "[8e+05, 1e+06]" in page
    assert page.count("AT ITS UPPER BOUND 0.7") == 1  # from params.json's bounds
    params["values"]["gamma"] = 0.5
    params["at_bound"] = []
    (tmp_path / "params.json").write_text(json.dumps(params))
    main(["--summary", str(tmp_path / "summary.json"), "--html", str(html), "--csv",
          str(tmp_path / "h.csv"), "--overlay", str(tmp_path / "params.json")])
    assert "AT ITS" not in html.read_text() and 'id="threep-gap"' not in html.read_text()
    (tmp_path / "params.json").write_text("{}")
    rc = main(["--summary", str(tmp_path / "summary.json"), "--html", str(tmp_path / "n.html"),
               "--csv", str(tmp_path / "n.csv"), "--overlay", str(tmp_path / "params.json")])
    assert rc == 2 and not (tmp_path / "n.html").exists()
    assert "params.json: overlay params: 'values' missing" in capsys.readouterr().err


def test_headline_on_a_full_disk_exits_3_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    """A write failure (ENOSPC) in the headline job: exit 3, one line naming the output,
    no traceback, no headline file and no temporary left."""
    import errno

    import threep_analysis.atomic as atomic
    from threep_analysis.reporting.headline import main

    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    real = atomic.os.replace

    def disk_full(src, dst):  # the temporary was written; the disk is full at the rename
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic.os, "replace", disk_full)
    rc = main(["--summary", str(tmp_path / "summary.json"), "--html", str(tmp_path / "h.html"),
               "--csv", str(tmp_path / "h.csv")])
    monkeypatch.setattr(atomic.os, "replace", real)
    err = capsys.readouterr().err
    assert rc == atomic.EXIT_CANNOT_WRITE == 3, err
    assert "could not be written: No space left on device" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_front_page_says_when_the_overlay_was_not_fitted(tmp_path):
    """A partial dataset's overlay (status not_fitted, no values): the front page says so
    and why, with no parameter table."""
    from threep_analysis.model.overlay import write_not_fitted
    from threep_analysis.reporting.frontpage import render_overlay_html

    write_not_fitted(tmp_path, "needs 4 frequencies of the fit condition; 2 are usable")
    page = render_overlay_html(json.loads((tmp_path / "params.json").read_text()))
    assert "Not fitted: needs 4 frequencies of the fit condition; 2 are usable" in page
    assert "<table" not in page
