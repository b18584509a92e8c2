"""Integration test of the measurement stages on a small virtual-lab dataset (quick preset)
and unit tests of the summary helpers. Recovery tolerances here are loose smoke checks;
the per-estimator recovery tests are in the other test_measure_* files."""

import json

import numpy as np
import pandas as pd
import pytest

from threep_analysis.io.errors import DataError
from threep_analysis.measure import stages
from threep_analysis.measure.locomotion import KINEMATICS_COLUMNS, TRIALS_COLUMNS
from threep_analysis.measure.summary import entry, excluded, write_stage_json, write_summary

ENTRY_KEYS = {"value", "ci95", "units", "method", "n_trials"}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    from threep_analysis.io.dataset import load_dataset, load_tracks
    from threep_analysis.lab.generate import generate_dataset

    root = tmp_path_factory.mktemp("quick")
    raw = root / "raw" / "q"
    truth = generate_dataset(raw, root / "truth.json", seed=5, preset="quick")
    res = root / "results"
    # tracks written without the ingest validation: trials whose points are never tracked
    # must then be excluded by the stages with a reason (robustness), not crash them
    ds = load_dataset(raw, validate=False)
    for e in ("locomotion", "stopping", "transmission_bench", "transmission_sweep"):
        ids = ds.trials.loc[ds.trials["experiment"] == e, "trial"].tolist()
        (res / "tracks").mkdir(parents=True, exist_ok=True)
        load_tracks(ds, ids).to_parquet(res / "tracks" / f"{e}.parquet", index=False)
    tk = res / "tracks"
    nb = 100
    stages.run_transmission(
        raw,
        tk / "transmission_bench.parquet",
        tk / "transmission_sweep.parquet",
        res / "transmission",
        n_boot=nb,
    )
    stages.run_stopping(raw, tk / "stopping.parquet", res / "friction", n_boot=nb)
    stages.run_friction(raw, res / "friction" / "stopping.csv", res / "friction", n_boot=nb)
    stages.run_locomotion(raw, tk / "locomotion.parquet", res / "locomotion", 35.0, n_boot=nb)
    stages.run_claws(
        res / "locomotion" / "kinematics.parquet",
        res / "locomotion" / "trials.csv",
        res / "claws",
        n_boot=nb,
    )
    parts = [
        res / "transmission" / "transmission.json",
        res / "friction" / "friction.json",
        res / "friction" / "stopping.json",
        res / "locomotion" / "locomotion.json",
        res / "claws" / "claws.json",
    ]
    summary = write_summary(parts, res / "summary.json")
    return raw, res, truth, summary


def test_stage_outputs_and_summary_format(quick):
    raw, res, truth, summary = quick
    kin = pd.read_parquet(res / "locomotion" / "kinematics.parquet")
    assert list(kin.columns) == KINEMATICS_COLUMNS
    trials = pd.read_csv(res / "locomotion" / "trials.csv")
    assert list(trials.columns) == TRIALS_COLUMNS
    assert set(kin["claw_front_state"].astype(str).unique()) <= {"stick", "forward", "backward", ""}
    on_disk = json.loads((res / "summary.json").read_text())
    assert on_disk["quantities"].keys() == summary["quantities"].keys()
    for key in (
        "transmission.effective_length_ratio",
        "transmission.amplitude_flatness",
        "friction.drag_peak_force_mN",
        "friction.self_pull_peak_force_mN",
        "friction.mu_plus",
        "friction.mu_minus",
        "friction.resistive_force_mN",
        "friction.force_asymmetry_ratio",
        "locomotion.max_speed_mm_s",
        "locomotion.dip_frequencies_hz",
        "claws.p_forward",
        "claws.p_stick",
        "claws.p_backward",
    ):
        e = on_disk["quantities"][key]
        assert ENTRY_KEYS <= e.keys(), key
        assert e["n_trials"] >= 1
    for e in on_disk["excluded_trials"]:
        assert set(e) == {"trial", "stage", "reason"} and e["reason"]
    # excluded locomotion trials are exactly the unused rows of trials.csv
    unused = set(trials.loc[~trials["used"], "trial"])
    assert unused == {e["trial"] for e in on_disk["excluded_trials"] if e["stage"] == "locomotion"}


def test_stage_smoke_recovery(quick):
    _, _, truth, summary = quick
    q, t = summary["quantities"], truth["quantities"]
    for key, rel in (
        ("transmission.effective_length_ratio", 0.05),
        ("transmission.output_amplitude_mm", 0.05),
        ("friction.mu_plus", 0.2),
        ("friction.mu_minus", 0.1),
        ("locomotion.max_speed_mm_s", 0.05),
        ("claws.p_forward", 0.1),
    ):
        assert q[key]["value"] == pytest.approx(t[key], rel=rel), key


def test_bad_tracks_raise_data_error(quick, tmp_path):
    raw, res, _, _ = quick
    df = pd.read_parquet(res / "tracks" / "locomotion.parquet").drop(columns=["body_x_mm"])
    bad = tmp_path / "bad.parquet"
    df.to_parquet(bad)
    with pytest.raises(DataError, match="body_x_mm"):
        stages.run_locomotion(raw, bad, tmp_path / "out")
    (tmp_path / "garbage.parquet").write_text("not parquet")
    with pytest.raises(DataError, match="cannot read"):
        stages.run_locomotion(raw, tmp_path / "garbage.parquet", tmp_path / "out")


def test_summary_helpers(tmp_path):
    e = entry("friction.mu_plus", np.float64(9.6), (8.1, float("nan")), "m", 3, sd=1.0)
    assert e["units"] == "1" and e["ci95"] == [8.1, None] and e["sd"] == 1.0
    write_stage_json(tmp_path / "a.json", "a", {"x": e}, [excluded("t2", "a", "r")])
    write_stage_json(
        tmp_path / "b.json", "b", {"y": e}, [excluded("t1", "b", "r"), excluded("t2", "a", "r")]
    )
    s = write_summary([tmp_path / "a.json", tmp_path / "b.json"], tmp_path / "s.json")
    assert set(s["quantities"]) == {"x", "y"}
    assert s["excluded_trials"] == [excluded("t2", "a", "r"), excluded("t1", "b", "r")]
    write_stage_json(tmp_path / "c.json", "c", {"x": e})
    with pytest.raises(DataError, match="already given"):
        write_summary([tmp_path / "a.json", tmp_path / "c.json"], tmp_path / "s2.json")


def test_the_claw_threshold_is_recorded_and_read_back(quick, tmp_path):
    """The locomotion stage records the threshold its claw states use; the figures, the
    gap diagnosis and `threep view` read it from there (so a config change reaches them)."""
    from threep_analysis.gap.observables import load_observations
    from threep_analysis.measure.summary import claw_threshold_mm_s

    raw, res, _, _ = quick
    assert json.loads((res / "locomotion" / "locomotion.json").read_text())["parameters"] == {
        "claw_threshold_mm_s": 35.0}
    other = tmp_path / "res50"
    stages.run_locomotion(raw, res / "tracks" / "locomotion.parquet", other / "locomotion",
                          50.0, n_boot=100)
    assert claw_threshold_mm_s(other) == 50.0
    for name in ("tracks", "claws"):  # the rest of the results folder, unchanged
        (other / name).symlink_to(res / name)
    assert load_observations(other, raw, waveform=False).claw_threshold_mm_s == 50.0
    assert claw_threshold_mm_s(tmp_path / "nowhere") == 35.0  # not recorded: the paper's
    (tmp_path / "bad" / "locomotion").mkdir(parents=True)
    (tmp_path / "bad" / "locomotion" / "locomotion.json").write_text("{not json")
    assert claw_threshold_mm_s(tmp_path / "bad") == 35.0
