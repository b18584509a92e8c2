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

import pandas as pd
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
