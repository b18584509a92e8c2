"""Valid datasets that lack some experiments or conditions: the plan (io.plan) leaves out
what they cannot support, with a reason, and `snakemake all` builds everything else.

The workflow run uses a quick virtual-lab dataset cut down the way a user's recordings
often are: locomotion at one frequency only, a transmission sweep but no bench test. It
failed before in three places: the transmission job declared a bench table it never
wrote, the model overlay (and with it every figure and the viewer) was planned without
its prerequisites, and the claw-state figure without its fit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import reliability_helpers as H
from workflow_helpers import generate_quick, run_snakemake

from threep_analysis.io.plan import plan_products


def _table(rows: list[tuple]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["experiment", "setup", "frequency_hz", "amplitude"])


def _loco(setups=("tunnel", "free"), amps=(1.0, 0.5), freqs=(10, 50, 100, 150, 250)):
    return [("locomotion", s, f, a) for s in setups for a in amps for f in freqs
            if not (s == "free" and a != 1.0)]


FRICTION = [("claw_drag", "stage", "", ""), ("claw_self_pull", "bench", 80, 1),
            ("stopping", "free", "", "")]
BENCH = [("transmission_bench", "bench", 20, 1), ("transmission_bench", "bench", 20, 0.6)]
SWEEP = [("transmission_sweep", "bench", f, 1) for f in (10, 100, 250)]


def test_a_full_dataset_plans_everything():
    p = plan_products(_table(_loco() + FRICTION + BENCH + SWEEP))
    assert p.figures == ["fig4", "fig6", "fig7", "fig8", "fig9", "fig10", "fig13", "friction"]
    assert p.overlay and p.reasons == {}


def test_products_without_their_prerequisites_are_left_out_with_a_reason():
    one_f = plan_products(_table(_loco(freqs=(50,)) + BENCH))
    assert "fig9" not in one_f.figures and not one_f.overlay
    assert "found 1" in one_f.reasons["fig9"] and "found 1" in one_f.reasons["model overlay"]
    free = plan_products(_table(_loco(setups=("free",)) + BENCH))
    assert "fig9" in free.figures and not free.overlay
    assert "tunnel runs at drive amplitude 1" in free.reasons["model overlay"]
    half = plan_products(_table(_loco(setups=("tunnel",), amps=(0.5,)) + BENCH))
    assert not half.overlay and "fig9" in half.figures  # claws fit on tunnel runs
    sweep_only = plan_products(_table(_loco() + SWEEP))
    assert "fig13" in sweep_only.figures and "fig6" not in sweep_only.figures
    assert not sweep_only.overlay and "bench" in sweep_only.reasons["model overlay"]
    undriven = plan_products(_table(_loco() + [("transmission_bench", "bench", 20, "0")]))
    assert "fig6" not in undriven.figures and "drive amplitude 0" in undriven.reasons["fig6"]
    assert not undriven.overlay
    no_loco = plan_products(_table(FRICTION + BENCH))
    assert no_loco.figures == ["fig4", "fig6", "fig10", "friction"] and not no_loco.overlay
    # strings with spaces, as a spreadsheet writes them, plan the same
    spaced = _table(_loco() + BENCH).astype(str).apply(lambda c: " " + c + " ")
    assert plan_products(spaced).figures == plan_products(_table(_loco() + BENCH)).figures


def test_without_claw_tracks_the_claw_products_and_the_gap_are_left_out():
    full = plan_products(_table(_loco() + FRICTION + BENCH + SWEEP))
    assert full.gap
    p = plan_products(_table(_loco() + FRICTION + BENCH + SWEEP), claws=False)
    assert p.figures == ["fig4", "fig6", "fig7", "fig8", "fig10", "fig13", "friction"]
    assert not p.overlay and not p.gap
    assert list(p.reasons) == ["fig9, model overlay, gap diagnosis"]
    assert not plan_products(_table(FRICTION)).gap  # no locomotion: no diagnosis


def test_workflow_builds_what_a_partial_dataset_supports(tmp_path: Path):
    raw = generate_quick(tmp_path, "part", 7)
    H.keep_trials(raw, lambda df: ((df["experiment"] == "locomotion")
                                   & (df["frequency_hz"].astype(str) == "50"))
                  | df["experiment"].isin(["transmission_sweep", "claw_drag",
                                           "claw_self_pull", "stopping"]))
    res = run_snakemake(tmp_path / "work", "part", raw.parent, tmp_path / "results", "all")
    out = tmp_path / "results" / "part"
    text = res.stdout + res.stderr
    assert "not building model overlay" in text and "not building fig9" in text
    pngs = sorted(p.stem for p in (out / "figures").glob("*.png"))
    assert pngs == ["fig10", "fig13", "fig4", "fig7", "fig8", "friction"]
    bench = pd.read_csv(out / "transmission" / "bench.csv")  # header only: no bench test
    assert bench.empty and list(bench.columns) == ["trial", "time_s", "input_mm", "output_mm",
                                                   "fitted_mm"]
    assert not (out / "model" / "overlay").exists()
    index = json.loads((out / "viewer" / "index.json").read_text())
    assert index  # the viewer needs neither the overlay nor a bench test
    gap = json.loads((out / "gap" / "report.json").read_text())
    assert any("1 frequency only" in n for n in gap["notes"])
    summary = json.loads((out / "summary.json").read_text())
    assert "transmission.amplitude_flatness" in summary["quantities"]
    assert "transmission.effective_length_ratio" not in summary["quantities"]


def test_a_calibration_outside_the_calibration_folder_is_a_workflow_input(tmp_path: Path):
    """trials.csv's per-trial `calibration` column may name any file in the dataset (a
    second calibration day): correcting it must rebuild the tracks."""
    import shutil
    import time

    from io_helpers import make_good_dataset

    raw = make_good_dataset(tmp_path / "raw" / "tiny")
    (raw / "day2").mkdir()
    shutil.copy(raw / "calibration" / "rigDLTcoefs.csv", raw / "day2" / "day2DLTcoefs.csv")
    t = H.read_trials(raw)
    t["calibration"] = ["day2/day2DLTcoefs.csv" if e == "locomotion" else ""
                        for e in t["experiment"]]
    H.write_trials(raw, t)
    target = str(tmp_path / "results" / "tiny" / "tracks" / "locomotion.parquet")
    run_snakemake(tmp_path / "work", "tiny", raw.parent, tmp_path / "results", target)
    again = run_snakemake(tmp_path / "work", "tiny", raw.parent, tmp_path / "results", "-n",
                          target)
    assert "Nothing to be done" in again.stdout + again.stderr
    time.sleep(1.1)  # a newer modification time, and new content (Snakemake compares both)
    cal = raw / "day2" / "day2DLTcoefs.csv"
    cal.write_text(cal.read_text().replace("\n", "0\n", 1))  # one more digit on a coefficient
    dry = run_snakemake(tmp_path / "work", "tiny", raw.parent, tmp_path / "results", "-n", target)
    assert "rule tracks" in dry.stdout + dry.stderr, dry.stdout[-2000:]


# --- partial datasets end in success (issue 22, item 7) -----------------------------------
# One `snakemake all` per partial kind on a cut-down quick dataset: what the trial table
# cannot support is not planned (reason printed while planning); what the stages find
# unusable is degraded in the job (placeholder figure, not_fitted overlay, not_diagnosed
# gap report; reason printed by the job).

NO_LOCO = "not building fig7, fig8, fig9, model overlay, viewer, gap diagnosis: no locomotion"


def _run_partial(tmp_path: Path, keep, edit=None) -> tuple[Path, str]:
    raw = generate_quick(tmp_path, "part", 7)
    H.keep_trials(raw, keep)
    if edit is not None:
        edit(raw)
    res = run_snakemake(tmp_path / "work", "part", raw.parent, tmp_path / "results", "all")
    return tmp_path / "results" / "part", res.stdout + res.stderr


def _pngs(d: Path) -> list[str]:
    return sorted(p.stem for p in d.glob("*.png"))


def test_a_stopping_only_dataset_completes(tmp_path: Path):
    out, text = _run_partial(tmp_path, lambda df: df["experiment"] == "stopping")
    assert NO_LOCO in text
    assert "not building friction: the friction figure needs claw_drag, claw_self_pull, " \
           "stopping trials; trials.csv has no claw_drag, no claw_self_pull" in text
    assert "not building force ratio mu+/mu-" in text
    assert _pngs(out / "figures") == ["fig10", "fig4"]
    assert json.loads((out / "figures" / "skipped.json").read_text()) == {"not_drawn": {}}
    q = json.loads((out / "summary.json").read_text())["quantities"]
    assert q["friction.mu_minus"]["n_trials"] == 2
    assert not (out / "gap").exists() and not (out / "viewer").exists()
    assert (out / "report" / "headline.html").is_file()


def test_a_friction_tests_only_dataset_completes(tmp_path: Path):
    out, text = _run_partial(tmp_path, lambda df: df["experiment"].isin(["claw_drag",
                                                                         "claw_self_pull"]))
    assert NO_LOCO in text and "trials.csv has no stopping" in text
    assert "not building force ratio mu+/mu-: needs claw_self_pull (mu+) and stopping " \
           "(mu-) trials; trials.csv has no stopping trial" in text
    assert _pngs(out / "figures") == ["fig10", "fig4"]
    q = json.loads((out / "summary.json").read_text())["quantities"]
    assert {"friction.drag_peak_force_mN", "friction.self_pull_peak_force_mN"} <= set(q)
    assert "friction.force_asymmetry_ratio" not in q and "friction.mu_minus" not in q
    assert (out / "report" / "headline.html").is_file()


@pytest.mark.slow
def test_a_locomotion_only_dataset_at_three_frequencies_completes(tmp_path: Path):
    """Free runs at 3 frequencies (2 trials each), nothing else: no overlay (no bench),
    every locomotion product built from the trials there are. Slow: the gap diagnosis
    runs in full (~3 min on the shared 2-core machine)."""
    out, text = _run_partial(tmp_path, lambda df: (df["experiment"] == "locomotion")
                             & (df["setup"] == "free")
                             & df["frequency_hz"].isin(["10", "50", "120"]))
    assert "not building model overlay: needs a driven transmission_bench trial" in text
    assert "not building friction" in text and "not building fig6" in text
    assert not (out / "model" / "overlay").exists()
    skipped = json.loads((out / "figures" / "skipped.json").read_text())["not_drawn"]
    drawn = [n for n in _pngs(out / "figures") if n not in skipped]
    assert {"fig4", "fig7", "fig8", "fig10"} <= set(drawn)
    assert set(drawn) | set(skipped) == {"fig4", "fig7", "fig8", "fig9", "fig10"}
    for name, why in skipped.items():  # whatever the stages could not support says why
        assert f"not drawn: {name}: {why}" in text
    gap = json.loads((out / "gap" / "report.json").read_text())
    assert gap["verdict"]["status"] in {"no_gap", "explained", "unexplained", "not_diagnosed"}
    assert json.loads((out / "viewer" / "index.json").read_text())["trials"]


def _unusable(raw: Path) -> None:
    """Every locomotion trial cut to 2 drive cycles (too few to use), every stopping trial
    replaced by a back-and-forth motion (not a stop)."""
    from threep_analysis.io.dlt import project, read_coefs

    t = H.read_trials(raw)
    coefs = read_coefs(raw / "calibration" / "rigDLTcoefs.csv")
    for _, row in t.iterrows():
        p = raw / row["file"]
        if row["experiment"] == "locomotion":
            table = H.read_table(p)
            n = int(2 * float(row["rate_hz"]) / float(row["frequency_hz"])) + 1
            i0 = (len(table) - n) // 2
            H.write_dltdv(p, table.iloc[i0:i0 + n])
            res = p.with_name(p.name.replace("xyzpts", "xyzres"))
            if res != p and res.exists():
                H.write_dltdv(res, H.read_table(res).iloc[i0:i0 + n])
        elif row["experiment"] == "stopping":
            d = H.read_table(p)
            s = np.arange(len(d)) / float(row["rate_hz"])
            xyz = np.column_stack([2.0 * np.sin(2 * np.pi * 40.0 * s), 0.0 * s, 1.0 + 0.0 * s])
            uv = project(coefs, xyz)
            for j in (0, 1):
                d[f"pt1_cam{j + 1}_X"], d[f"pt1_cam{j + 1}_Y"] = uv[:, j, 0], uv[:, j, 1]
            H.write_dltdv(p, d)


def test_a_dataset_whose_trials_turn_out_unusable_completes(tmp_path: Path):
    """Planned from the table (overlay, fig7-9, friction, gap), then every locomotion
    trial is too short and every stopping track is not a stop: each job degrades."""
    out, text = _run_partial(
        tmp_path, lambda df: ((df["experiment"] == "locomotion") & (df["setup"] == "tunnel")
                              & (df["amplitude"] == "1")
                              & df["frequency_hz"].isin(["10", "30", "50", "80"]))
        | df["experiment"].isin(["transmission_bench", "claw_drag", "claw_self_pull",
                                 "stopping"]), _unusable)
    assert "not building model overlay" not in text and "not building fig9" not in text
    skipped = json.loads((out / "figures" / "skipped.json").read_text())["not_drawn"]
    assert set(skipped) == {"fig7", "fig8", "fig9", "friction"}
    assert all("used none of the 8 locomotion trial(s)" in skipped[f]
               for f in ("fig7", "fig8", "fig9"))
    assert skipped["friction"].startswith("no stopping trial was fitted by the stopping stage")
    assert "the body moves backwards" in skipped["friction"]
    for name, why in skipped.items():
        assert f"not drawn: {name}: {why}" in text
        assert pd.read_csv(out / "figures" / f"{name}.csv")["not_drawn"].tolist() == [why]
    params = json.loads((out / "model" / "overlay" / "params.json").read_text())
    assert params["status"] == "not_fitted" and "is missing" in params["reason"]
    assert f"model overlay not fitted: {params['reason']}" in text
    gap = json.loads((out / "gap" / "report.json").read_text())
    assert gap["verdict"]["status"] == "not_diagnosed"
    assert "no usable locomotion trial" in gap["verdict"]["reason"]
    assert f"part: gap not_diagnosed: {gap['verdict']['reason']}" in text
    assert _pngs(out / "figures") == ["fig10", "fig4", "fig6", "fig7", "fig8", "fig9",
                                      "friction"]
    assert (out / "viewer" / "index.json").is_file()
    assert (out / "report" / "headline.html").is_file()


def test_a_locomotion_only_dataset_at_one_frequency_completes(tmp_path: Path):
    """Two free runs at one frequency: no claw-state fit (fig9 not planned), and a gap
    diagnosis the two trials cannot support is written as not_diagnosed, with the reason."""
    out, text = _run_partial(tmp_path, lambda df: (df["experiment"] == "locomotion")
                             & (df["setup"] == "free") & (df["frequency_hz"] == "50"))
    assert "not building fig9: the claw-state fit needs locomotion trials at >= 3 " \
           "frequencies (free runs), found 1" in text
    assert _pngs(out / "figures") == ["fig10", "fig4", "fig7", "fig8"]
    gap = json.loads((out / "gap" / "report.json").read_text())
    assert gap["verdict"]["status"] == "not_diagnosed"
    assert "too few usable trials for a train/held-out split (2 used trial(s) at 1 " \
           "frequency(ies)" in gap["verdict"]["reason"]
    assert f"part: gap not_diagnosed: {gap['verdict']['reason']}" in text
    assert sorted(p.name for p in (out / "gap").glob("*.png")) == [
        "candidate_ranking.png", "overlay_heldout.png", "residual_map.png"]
    assert json.loads((out / "viewer" / "index.json").read_text())["trials"]


def _no_claw_points(raw: Path) -> None:
    def edit(m):
        del m["points"]["locomotion"]["claw_front"], m["points"]["locomotion"]["claw_rear"]
    H.edit_meta(raw, edit)


def test_locomotion_without_claw_tracks_skips_only_the_claw_products(tmp_path: Path):
    """dataset.yaml names no claw points (the lab tracked the body only): body speeds,
    Fig. 7/8 and the viewer are built; the claw fit, Fig. 9, the overlay and the gap
    diagnosis are not planned, with one reason (issue 22, item 9)."""
    out, text = _run_partial(tmp_path, lambda df: (df["experiment"] == "locomotion")
                             & (df["setup"] == "free")
                             & df["frequency_hz"].isin(["10", "50", "120"]), _no_claw_points)
    assert "not building fig9, model overlay, gap diagnosis: no claw tracks: dataset.yaml " \
           "points.locomotion names no claw_front / claw_rear (body speeds only)" in text
    assert _pngs(out / "figures") == ["fig10", "fig4", "fig7", "fig8"]
    assert not (out / "gap").exists() and not (out / "model" / "overlay").exists()
    trials = pd.read_csv(out / "locomotion" / "trials.csv")
    assert trials["used"].all() and (trials["mean_speed_mm_s"] > 0).all()
    summary = json.loads((out / "summary.json").read_text())
    assert not [e for e in summary["excluded_trials"] if e["stage"] == "claws"]
    claws = json.loads((out / "claws" / "claws.json").read_text())
    assert claws["quantities"] == {} and claws["notes"][0].startswith("no claw tracks")
    assert json.loads((out / "viewer" / "index.json").read_text())["trials"]


def test_one_claw_role_without_the_other_is_refused(tmp_path: Path):
    from io_helpers import make_good_dataset

    from threep_analysis.io.validate import errors_of, validate_dataset

    raw = make_good_dataset(tmp_path / "raw" / "tiny")
    _no_claw_points(raw)
    assert errors_of(validate_dataset(raw)) == []
    H.edit_meta(raw, lambda m: m["points"]["locomotion"].update(claw_front="pt2"))
    msgs = [p.message for p in errors_of(validate_dataset(raw))]
    assert msgs == ["missing role 'claw_rear' in the locomotion point map: claw_front and "
                    "claw_rear go together (give both, or neither for locomotion without "
                    "claw tracks)"], msgs
