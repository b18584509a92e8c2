"""Bad input through the whole pipeline (beyond `threep validate`): each case breaks a
copy of the quick virtual-lab dataset in one realistic way, runs the workflow's stage
verbs in order (``python -m threep_analysis.pipeline <verb>``, in-process) and asserts the
exact outcome -- the trial excluded with a named reason in summary.json, or exit code 2
with a report naming file / row / problem and no result of that stage. Never a traceback
(any exception other than DataError fails the test), never a silent NaN in summary.json.

The 64 malformed-dataset cases of tests/test_validate.py are the validation part of the
matrix; docs/reliability.md has the outcome table.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
import reliability_helpers as H

T = "loc_tunnel_a100_f050_r1"  # 50 Hz, 1000 fps, xypts (2 cameras)
LOCO = lambda df: df["experiment"] == "locomotion"  # noqa: E731
FRIC = lambda df: df["experiment"].isin(["claw_drag", "claw_self_pull", "stopping"])  # noqa: E731
TRANS = lambda df: df["experiment"].str.startswith("transmission")  # noqa: E731


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """One quick dataset (seed 1) and its clean stage outputs, shared by every case."""
    from threep_analysis.lab.generate import generate_dataset

    root = tmp_path_factory.mktemp("rel_base")
    raw = root / "raw" / "quick"
    generate_dataset(raw, root / "truth.json", seed=1, preset="quick")
    return raw


@pytest.fixture
def case(base, tmp_path):
    """``case(keep=None) -> raw``: a fresh copy of the base dataset (optionally only the
    trials.csv rows selected by ``keep``)."""

    def make(keep=None):
        raw = H.copy_dataset(base, tmp_path / "raw")
        if keep is not None:
            H.keep_trials(raw, keep)
        return raw

    return make


def run(raw, tmp_path, **kw) -> H.Outcome:
    out = H.run_stages(raw, tmp_path / "res", **kw)
    if (out.results / "summary.json").exists():
        assert H.silent_nans(out.summary) == []
        for e in out.summary["excluded_trials"]:
            assert e["trial"] and e["stage"] and e["reason"], e
    for p in out.results.rglob("*"):  # whatever exists under a final name is complete
        if p.is_file() and not p.name.startswith("."):
            H.parses(p)
    return out


def assert_bad_input(out: H.Outcome, verb: str, *needles: str) -> None:
    """The verb exited 2 with a report containing every needle, and wrote no outputs."""
    assert out.failed == verb, out.codes
    assert out.codes[verb] == 2
    assert "bad input" in out.stderr and "Traceback" not in out.stderr
    for n in needles:
        assert n in out.stderr, (n, out.stderr)
    assert not (out.results / "summary.json").exists()


# --- locomotion ---------------------------------------------------------------------------


def test_too_few_cycles_is_excluded(case, tmp_path):
    raw = case(LOCO)
    p = H.trial_file(raw, T)
    H.write_dltdv(p, H.read_table(p).iloc[:60])  # 60 frames at 1000 fps = 3 cycles of 50 Hz
    out = run(raw, tmp_path)
    assert out.codes["summary"] == 0
    reasons = out.excluded()
    assert list(reasons) == [T]
    assert re.fullmatch(r"too few cycles tracked \(2\.9 < 5\)", reasons[T]), reasons[T]
    row = pd.read_csv(out.results / "locomotion" / "trials.csv").set_index("trial").loc[T]
    assert not row["used"] and row["reason"] == reasons[T]
    # the other 50 Hz tunnel trial is the condition's only trial now: n = 1, sd empty
    cond = pd.read_csv(out.results / "locomotion" / "conditions.csv")
    c = cond[(cond["setup"] == "tunnel") & (cond["amplitude"] == 1) & (cond["frequency_hz"] == 50)]
    assert c["n"].tolist() == [1] and c["speed_sd_mm_s"].isna().all()


def test_body_lost_in_most_frames_is_excluded(case, tmp_path):
    raw = case(LOCO)
    p = H.trial_file(raw, T)
    d = H.read_table(p)
    n = len(d)
    lost = np.zeros(n, bool)
    lost[50 : 50 + int(0.3 * n)] = True  # two long dropouts: 62 % of the frames
    lost[n - 20 - int(0.32 * n) : n - 20] = True  # (inside the tracked span)
    d.loc[lost, [c for c in d.columns if c.startswith("pt1_")]] = np.nan
    H.write_dltdv(p, d)
    out = run(raw, tmp_path)
    reasons = out.excluded()
    assert list(reasons) == [T]
    m = re.fullmatch(r"tracking lost in (\d+)% of the frames between the first and the last "
                     r"tracked one", reasons[T])
    assert m and 62 <= int(m.group(1)) <= 65, reasons[T]


def test_untracked_frames_around_the_tracked_span_are_not_lost(case, tmp_path):
    """A DLTdv export has a row per video frame; a user who digitises only part of the
    video leaves NaN rows before and after it. The trial keeps its speed and is used."""
    raw = case(LOCO)
    base = run(raw, tmp_path / "base")
    p = H.trial_file(raw, T)
    d = H.read_table(p)
    pad = pd.DataFrame(np.nan, index=range(3 * len(d)), columns=d.columns)
    H.write_dltdv(p, pd.concat([pad.iloc[:len(d)], d, pad], ignore_index=True))
    for sib in ("xyzpts", "xyzres"):  # keep the DLTdv siblings frame-aligned
        q = p.with_name(p.name.replace("xypts", sib))
        if q != p and q.exists():
            e = H.read_table(q)
            padq = pd.DataFrame(np.nan, index=range(3 * len(e)), columns=e.columns)
            H.write_dltdv(q, pd.concat([padq.iloc[:len(e)], e, padq], ignore_index=True))
    out = run(raw, tmp_path / "padded")
    assert T not in out.excluded()
    rows = [pd.read_csv(o.results / "locomotion" / "trials.csv").set_index("trial").loc[T]
            for o in (base, out)]
    assert bool(rows[1]["used"])
    assert rows[1]["mean_speed_mm_s"] == pytest.approx(rows[0]["mean_speed_mm_s"], rel=1e-6)


def test_every_locomotion_trial_unusable(case, tmp_path):
    raw = case(LOCO)
    trials = H.read_trials(raw).set_index("trial")
    for _, row in trials.iterrows():  # 2 cycles each: none is usable
        p = raw / row["file"]
        n = int(2 * float(row["rate_hz"]) / float(row["frequency_hz"])) + 1
        # the middle two cycles: at the start a slow robot's rear claw may not be in view yet
        table = H.read_table(p)
        i0 = (len(table) - n) // 2
        H.write_dltdv(p, table.iloc[i0:i0 + n])
        res = p.with_name(p.name.replace("xyzpts", "xyzres"))
        if res != p and res.exists():
            H.write_dltdv(res, H.read_table(res).iloc[i0:i0 + n])
    out = run(raw, tmp_path)
    assert out.codes["summary"] == 0
    reasons = out.excluded()
    assert set(reasons) == set(trials.index)
    assert all(r.startswith("too few cycles tracked") for r in reasons.values())
    assert out.summary["quantities"] == {}
    assert "claw fit needs trials at >= 3 frequencies" in out.stage("claws")["notes"]
    # downstream jobs degrade with the reason (issue 22), no traceback: the overlay writes
    # a not_fitted params.json and header-only tables, the figure a "not drawn" placeholder
    rc, err = H._verb(["model-overlay", "--dataset", str(raw), "--conditions",
                       str(out.results / "locomotion" / "conditions.csv"), "--quantities",
                       str(out.results / "claws" / "claws.json"), "--out",
                       str(tmp_path / "overlay")])
    assert rc == 0 and "Traceback" not in err
    assert "model overlay not fitted:" in err and "claws.p_forward is missing" in err
    params = json.loads((tmp_path / "overlay" / "params.json").read_text())
    assert params["status"] == "not_fitted" and params["values"] == {}
    assert "claws.p_forward is missing" in params["reason"]
    assert pd.read_csv(tmp_path / "overlay" / "curves.csv").empty
    rc, err = H._verb(["figures", "--dataset", str(raw), "--results", str(out.results),
                       "--only", "fig7"])
    assert rc == 0 and "Traceback" not in err and "not drawn: fig7: " in err
    figs = out.results / "figures"
    why = json.loads((figs / "skipped.json").read_text())["not_drawn"]
    assert list(why) == ["fig7"]
    assert why["fig7"].startswith(f"the locomotion stage used none of the {len(trials)} "
                                  "locomotion trial(s) (")
    assert "too few cycles tracked" in why["fig7"]
    assert pd.read_csv(figs / "fig7.csv").to_dict("list") == {"figure": ["fig7"],
                                                              "not_drawn": [why["fig7"]]}
    assert (figs / "fig7.png").stat().st_size > 0 and (figs / "fig7.pdf").stat().st_size > 0
    # the gap diagnosis writes a not_diagnosed report with the reason
    from threep_analysis.gap.diagnose import diagnose

    diagnose(out.results, raw, tmp_path / "gap")
    rep = json.loads((tmp_path / "gap" / "report.json").read_text())
    assert rep["verdict"]["status"] == "not_diagnosed"
    assert "no usable locomotion trial" in rep["verdict"]["reason"]
    assert pd.read_csv(tmp_path / "gap" / "heldout_speeds.csv").empty
    assert sorted(p.name for p in (tmp_path / "gap").glob("*.png")) == [
        "candidate_ranking.png", "overlay_heldout.png", "residual_map.png"]


def test_frequency_with_a_single_trial(case, tmp_path):
    """One trial at a frequency: no spread over trials. The condition is kept with n = 1 and
    an empty sd (conditions.csv and the Fig. 8 CSV), the mean is plotted without an error
    bar; nothing in summary.json is NaN."""
    raw = case(LOCO)
    H.keep_trials(raw, lambda df: df["trial"] != "loc_tunnel_a100_f050_r2")
    out = run(raw, tmp_path, figures=["fig8"])
    assert out.failed is None, (out.codes, out.stderr)
    assert out.excluded() == {}
    cond = pd.read_csv(out.results / "locomotion" / "conditions.csv")
    single = cond["n"] == 1
    assert single.sum() == 1
    assert cond.loc[single, "speed_sd_mm_s"].isna().all()
    assert cond.loc[~single, "speed_sd_mm_s"].notna().all()
    fig8 = pd.read_csv(out.results / "figures" / "fig8.csv")
    data = fig8[fig8["series"] == "data"]
    assert np.isfinite(data["speed_mm_s"]).all()
    assert (data["sd_mm_s"].isna() == (data["n"] == 1)).all()
    for csv in (out.results / "figures").glob("*.csv"):
        assert H.figure_nans(csv) == []



def test_fastest_condition_with_a_single_trial(case, tmp_path):
    """Keep only the faster trial of the fastest condition: it stays the fastest, and a
    bootstrap over its one trial would give a zero-width CI -- reported as no CI, with a
    note saying why."""
    raw = case(LOCO)
    first = run(raw, tmp_path / "a")
    e = first.summary["quantities"]["locomotion.max_speed_mm_s"]
    assert e["n_trials"] >= 2 and e["ci95"][0] < e["ci95"][1]
    tr = pd.read_csv(first.results / "locomotion" / "trials.csv")
    sel = tr[(tr["setup"] == e["setup"]) & (tr["frequency_hz"] == e["frequency_hz"])
             & (tr["amplitude"] == 1) & tr["used"]].sort_values("mean_speed_mm_s")
    H.keep_trials(raw, lambda df: ~df["trial"].isin(sel["trial"].iloc[:-1]))
    out = run(raw, tmp_path / "b")
    e2 = out.summary["quantities"]["locomotion.max_speed_mm_s"]
    assert e2["n_trials"] == 1 and e2["value"] == pytest.approx(sel["mean_speed_mm_s"].iloc[-1])
    assert e2["ci95"] is None
    assert e2["note"] == ("fastest condition has a single trial: no spread over trials, CI "
                          "not estimated")

def test_extra_unmapped_point_is_ignored(case, base, tmp_path):
    raw = case(LOCO)
    p = H.trial_file(raw, T)
    d = H.read_table(p)
    for c in ("cam1_X", "cam1_Y", "cam2_X", "cam2_Y"):
        d[f"pt4_{c}"] = d[f"pt1_{c}"] + 3.0  # a fourth DLTdv point not in the point map
    H.write_dltdv(p, d)
    out = run(raw, tmp_path)
    assert out.codes["summary"] == 0 and out.excluded() == {}
    from threep_analysis.io.dataset import load_dataset, load_track

    mine = pd.read_parquet(out.results / "tracks" / "locomotion.parquet")
    mine = mine[mine["trial"] == T].reset_index(drop=True)
    ref = load_track(load_dataset(base, validate=False), T)
    assert list(mine.columns) == list(ref.columns)  # no pt4 columns
    pd.testing.assert_frame_equal(mine, ref, check_dtype=False)


def test_all_nan_claws(case, tmp_path):
    """Claw points never tracked: validation stops the run (exit 2 naming both points); if
    such tracks reach the stages anyway, the claws stage excludes the trial with a reason."""
    raw = case(LOCO)
    p = H.trial_file(raw, T)
    d = H.read_table(p)
    d.loc[:, [c for c in d.columns if c.startswith(("pt2_", "pt3_"))]] = np.nan
    H.write_dltdv(p, d)
    out = run(raw, tmp_path)
    assert_bad_input(out, "ingest:locomotion", f"{p.relative_to(raw)}: point 'pt2' (role "
                     "claw_front) is never tracked", "point 'pt3' (role claw_rear)")
    assert not (out.results / "tracks" / "locomotion.parquet").exists()
    # stage level, tracks written without validation
    from threep_analysis.io.dataset import load_dataset, load_tracks
    from threep_analysis.measure import stages
    from threep_analysis.measure.summary import write_summary

    ds = load_dataset(raw, validate=False)
    res = tmp_path / "unvalidated"
    (res / "tracks").mkdir(parents=True)
    load_tracks(ds, ds.trials["trial"].tolist()).to_parquet(res / "tracks" / "loco.parquet")
    stages.run_locomotion(raw, res / "tracks" / "loco.parquet", res / "locomotion", n_boot=100)
    stages.run_claws(res / "locomotion" / "kinematics.parquet",
                     res / "locomotion" / "trials.csv", res / "claws", n_boot=100)
    s = write_summary([res / "locomotion" / "locomotion.json", res / "claws" / "claws.json"],
                      res / "summary.json")
    assert [(e["trial"], e["stage"], e["reason"]) for e in s["excluded_trials"]] == [
        (T, "claws", "no claw frames with a known state")]
    assert H.silent_nans(s) == []


def test_corrupt_tracks_table(case, tmp_path):
    """A truncated intermediate (e.g. copied while written) is bad input, not a crash."""
    raw = case(LOCO)
    bad = tmp_path / "tracks.parquet"
    bad.write_bytes(b"PAR1" + b"\0" * 100)
    rc, err = H._verb(["locomotion", "--dataset", str(raw), "--tracks", str(bad), "--out",
                       str(tmp_path / "loco")])
    assert rc == 2 and f"{bad}: cannot read tracks table" in err
    assert not (tmp_path / "loco").exists()


# --- friction -----------------------------------------------------------------------------


@pytest.mark.parametrize("trial,experiment,gain", [("selfpull_f080_r1", "self-pull", 20.0),
                                                   ("drag_r1", "drag trace", 30.0)])
def test_saturated_force_sensor_is_excluded(case, tmp_path, trial, experiment, gain):
    """The robot pulls harder than the sensor's range: the trace reads flat at the rating
    (500 mN) -- within the rating, so validation passes; the friction stage must not
    report clipped peaks as friction."""
    raw = case(FRIC)
    p = H.trial_file(raw, trial)
    d = H.read_table(p)
    d["force_mN"] = (d["force_mN"] * gain).clip(-500.0, 500.0)
    n_at = int((d["force_mN"].abs() >= 500.0).sum())
    assert n_at > 10
    H.write_force_table(p, d)
    out = run(raw, tmp_path)
    assert out.codes["summary"] == 0
    assert out.excluded() == {trial: f"{experiment}: sensor saturated: {n_at} samples at the "
                                     "500 mN rating (peaks clipped)"}
    q = out.summary["quantities"]
    gone = ({"friction.self_pull_peak_force_mN", "friction.mu_plus",
             "friction.force_asymmetry_ratio"} if trial.startswith("self")
            else {"friction.drag_peak_force_mN"})
    assert not gone & set(q)
    assert "friction.mu_minus" in q


def test_drag_trace_without_stick_slip(case, tmp_path):
    raw = case(FRIC)
    p = H.trial_file(raw, "drag_r1")
    d = H.read_table(p)
    d["force_mN"] = H.noisy_constant(len(d), 12.0, 0.05, seed=4)  # steady sliding, no slips
    H.write_force_table(p, d)
    out = run(raw, tmp_path)
    assert out.excluded() == {"drag_r1": "drag trace: 0 stick-slip peak(s) found"}
    assert "friction.drag_peak_force_mN" not in out.summary["quantities"]


def test_self_pull_shorter_than_three_cycles(case, tmp_path):
    raw = case(FRIC)
    p = H.trial_file(raw, "selfpull_f080_r1")
    H.write_force_table(p, H.read_table(p).iloc[:160])  # 160 samples at 5120 Hz: 2.5 cycles
    out = run(raw, tmp_path)
    assert out.excluded() == {"selfpull_f080_r1": "self-pull: only 2 complete cycles"}
    assert "friction.mu_plus" not in out.summary["quantities"]


def test_stopping_test_that_never_stops(case, tmp_path):
    """Constant velocity through the whole recording (the robot never comes to rest)."""
    from threep_analysis.io.dlt import project, read_coefs

    raw = case(FRIC)
    p = H.trial_file(raw, "stop_v090_r1")
    d = H.read_table(p)
    n = len(d)
    t = np.arange(n) / 2000.0
    xyz = np.column_stack([40.0 * t, 0.01 * t, np.full(n, 1.0)])
    uv = project(read_coefs(raw / "calibration" / "rigDLTcoefs.csv"), xyz)
    uv = uv + np.random.default_rng(3).normal(0.0, 0.2, uv.shape)
    for j in (0, 1):
        d[f"pt1_cam{j + 1}_X"], d[f"pt1_cam{j + 1}_Y"] = uv[:, j, 0], uv[:, j, 1]
    H.write_dltdv(p, d)
    out = run(raw, tmp_path)
    assert out.excluded() == {
        "stop_v090_r1": "stopping: not a stop: no rest phase (0 sample(s) after the fitted "
                        "stop, needs >= 3): the body is still moving at the end of the "
                        "recording"}
    assert out.summary["quantities"]["friction.mu_minus"]["n_trials"] == 1


@pytest.mark.parametrize("mutate,what", [
    (lambda t: np.r_[t[:8], t[9], t[8], t[10:]], "decreasing"),
    (lambda t: np.r_[t[:9], t[8], t[10:]], "duplicated"),
])
def test_force_time_not_increasing(case, tmp_path, mutate, what):
    """Time going backwards / duplicated samples: the friction stage stops (exit 2) with the
    file and spreadsheet row, and writes nothing."""
    raw = case(FRIC)
    p = H.trial_file(raw, "drag_r1")
    d = H.read_table(p)
    d["time_s"] = mutate(d["time_s"].to_numpy())
    H.write_force_table(p, d)
    out = run(raw, tmp_path)
    # the force-ingest job stops before friction (which waits for the stopping fits) runs
    assert_bad_input(out, "ingest:forces", "force/drag_r1.csv, row 11, column time_s",
                     f"time not strictly increasing ({what}")
    assert not (out.results / "tracks" / "forces.parquet").exists()
    assert "friction" not in out.codes


# --- transmission -------------------------------------------------------------------------


def _still_bench(raw):
    p = H.trial_file(raw, "bench_a100_r1")
    d = H.read_table(p)
    for k, c in enumerate(d.columns):  # the tracked points sit still: pixel noise only
        d[c] = H.noisy_constant(len(d), float(d[c].iloc[0]), 0.3, seed=5 + k)
    H.write_dltdv(p, d)


@pytest.mark.parametrize("amplitude,reason", [
    ("0", "drive amplitude 0 in trials.csv: no input motion to fit"),
    ("1", re.compile(r"input does not move \(periodic peak-to-peak \S+ mm vs noise sd \S+ "
                     r"mm\): drive off\?")),
])
def test_bench_trial_without_drive(case, tmp_path, amplitude, reason):
    """A bench trial with zero drive (declared 0, or declared 1 but nothing moves) is
    excluded; the eq. 3 fit on noise gave L_eff/L = 0.001 with a zero-width CI before."""
    raw = case(TRANS)
    _still_bench(raw)
    H.set_cell(raw, "bench_a100_r1", "amplitude", amplitude)
    out = run(raw, tmp_path)
    got = out.excluded()
    assert list(got) == ["bench_a100_r1"]
    if isinstance(reason, str):
        assert got["bench_a100_r1"] == reason
    else:
        assert reason.fullmatch(got["bench_a100_r1"]), got
    q = out.summary["quantities"]
    assert "transmission.effective_length_ratio" not in q
    assert "no usable bench trials: effective length not estimated" in out.stage(
        "transmission")["notes"]
    assert "transmission.amplitude_flatness" in q  # the sweep is unaffected


def test_sweep_with_two_frequencies(case, tmp_path):
    raw = case(lambda df: df["experiment"] == "transmission_sweep")
    H.keep_trials(raw, lambda df: df["trial"].isin(["sweep_f050", "sweep_f100"]))
    out = run(raw, tmp_path)
    assert out.codes["summary"] == 0 and out.summary["quantities"] == {}
    assert "only 2 usable sweep trials: flatness not estimated" in out.stage(
        "transmission")["notes"]


# --- which experiments a dataset has ------------------------------------------------------


def _dry_run_jobs(raw, tmp_path) -> dict[str, int]:
    from test_workflow import _planned_jobs
    from workflow_helpers import run_snakemake

    res = run_snakemake(tmp_path / "work", raw.name, raw.parent, tmp_path / "wf", "all",
                        "--dry-run")
    return _planned_jobs(res.stdout)


def test_dataset_without_transmission(case, tmp_path):
    raw = case(lambda df: ~df["experiment"].str.startswith("transmission"))
    out = run(raw, tmp_path)
    assert out.failed is None
    keys = set(out.summary["quantities"])
    assert keys and not any(k.startswith("transmission.") for k in keys)
    assert "friction.mu_plus" in keys and "claws.p_forward" in keys
    # the workflow plans no transmission or overlay job (the overlay needs the effective
    # length); the viewer draws the recordings without the model's velocity
    jobs = _dry_run_jobs(raw, tmp_path)
    assert not {"transmission", "model_overlay"} & set(jobs), jobs
    assert jobs["viewer"] == 1, jobs
    assert jobs["tracks"] == 2 and jobs["friction"] == 1 and jobs["stopping"] == 1
    assert jobs["locomotion"] == 1


def test_dataset_with_only_locomotion(case, tmp_path):
    raw = case(LOCO)
    out = run(raw, tmp_path)
    assert list(out.codes) == ["ingest:locomotion", "locomotion", "claws", "summary"]
    assert all(k.split(".")[0] in ("locomotion", "claws") for k in out.summary["quantities"])
    jobs = _dry_run_jobs(raw, tmp_path)
    measure = {"tracks", "transmission", "friction", "stopping", "locomotion", "claws",
               "summary", "model_overlay", "viewer"}
    assert {k: v for k, v in jobs.items() if k in measure} == {
        "tracks": 1, "locomotion": 1, "claws": 1, "summary": 1, "viewer": 1}, jobs
    assert jobs.get("figures") == 1, jobs


# --- files a lab may hand over -------------------------------------------------------------


def test_zero_byte_track_file(case, tmp_path):
    raw = case(LOCO)
    H.trial_file(raw, T).write_bytes(b"")
    out = run(raw, tmp_path)
    assert_bad_input(out, "ingest:locomotion", f"tracking/{T}xypts.csv, row 1: empty file")
    assert not (out.results / "tracks").exists()


def test_non_utf8_trials_csv(case, tmp_path):
    raw = case(LOCO)
    b = (raw / "trials.csv").read_bytes()
    (raw / "trials.csv").write_bytes(b.replace(f"{T},".encode(), f"{T}\xe9,".encode("latin-1"),
                                               1))
    out = run(raw, tmp_path)
    assert_bad_input(out, "ingest:locomotion", "trials.csv: cannot parse CSV",
                     "can't decode byte 0xe9")


def test_swapped_cameras_are_reported(tmp_path):
    """cam1/cam2 columns swapped relative to the calibration, on a rig whose cameras look
    from clearly different directions: the median-residual check stops the run."""
    from io_helpers import make_good_dataset

    raw = make_good_dataset(tmp_path / "ds")
    p = raw / "tracks" / "loc_tunnel_f030xypts.csv"
    d = H.read_table(p)
    swap = {c: c.replace("cam1", "camX").replace("cam2", "cam1").replace("camX", "cam2")
            for c in d.columns}
    H.write_dltdv(p, d.rename(columns=swap))
    out = run(raw, tmp_path)
    assert_bad_input(out, "ingest:locomotion", "tracks/loc_tunnel_f030xypts.csv",
                     "median DLT residual")


def test_swapped_cameras_on_a_near_symmetric_rig(case, tmp_path):
    raw = case(LOCO)
    p = H.trial_file(raw, T)
    d = H.read_table(p)
    swap = {c: c.replace("cam1", "camX").replace("cam2", "cam1").replace("camX", "cam2")
            for c in d.columns}
    H.write_dltdv(p, d.rename(columns=swap))
    out = run(raw, tmp_path)
    assert out.failed == "ingest:locomotion"
    assert "camera order looks wrong" in out.stderr, out.stderr[-2000:]


def test_validation_matrix_is_counted():
    """The validation cases of tests/test_validate.py are part of the issue's 25-case
    matrix; keep them there (this guards against the list silently shrinking)."""
    import test_validate

    assert len(test_validate.CASES) >= 60



# --- trial ids that look like missing values, numbers or booleans ---------------------------

ID_SETS = {
    "na_like": ("NA", "nan", "None", "NULL", "N-A", "NaN"),
    "numeric": ("1", "01", "1e3", "TRUE", "0", "False"),
}


def _same_but_ids(a, b, ids: dict[str, str]) -> bool:
    """JSON ``b`` equals ``a`` where each string (value or key) of ``b`` is either the same
    or a renamed id whose original is the string of ``a`` at that place."""
    if isinstance(a, dict) and isinstance(b, dict):
        kb = {(k if k in a else ids.get(k, k)): v for k, v in b.items()}
        return set(a) == set(kb) and all(_same_but_ids(a[k], kb[k], ids) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_but_ids(x, y, ids) for x, y in zip(a, b, strict=True))
    if isinstance(a, str) and isinstance(b, str):
        return a == b or ids.get(b) == a
    return a == b


def _tiny_long_locomotion(root):
    """io_helpers' tiny dataset (3-D tracks) with locomotion tracks long enough (1 s) that
    both locomotion trials are used by the locomotion and claws stages."""
    from io_helpers import _loco_xyz, make_good_dataset

    from threep_analysis.io.dltdv import write_xyzpts

    raw = make_good_dataset(root, two_d=False)
    rng = np.random.default_rng(1)
    (raw / "tracks" / "loc_free_f050xyzres.csv").unlink()
    for trial, n, rate, f, speed in (("loc_tunnel_f030", 600, 600.0, 30.0, 12.0),
                                     ("loc_free_f050", 1000, 1000.0, 50.0, 20.0)):
        xyz = {k: v + rng.normal(0.0, 0.01, v.shape)
               for k, v in _loco_xyz(n, rate, f, speed, rng).items()}
        write_xyzpts(H.trial_file(raw, trial), {"pt1": xyz["body"], "pt2": xyz["claw_front"],
                                                "pt3": xyz["claw_rear"]})
    return raw


@pytest.mark.parametrize("kind", list(ID_SETS))
def test_trial_ids_like_na_or_numbers_give_the_same_results(tmp_path, kind):
    """Every trial renamed to an id pandas would read as NaN, a number or a boolean: every
    result table and JSON is the one of the normal ids with the ids renamed (ids are read
    as text everywhere: threep_analysis.tables.read_result_csv)."""
    from threep_analysis.tables import read_result_csv

    normal = _tiny_long_locomotion(tmp_path / "normal")
    renamed = H.copy_dataset(normal, tmp_path / "renamed")
    df = H.read_trials(renamed)
    back = dict(zip(ID_SETS[kind], df["trial"], strict=True))
    df["trial"] = list(ID_SETS[kind])
    H.write_trials(renamed, df)
    a = H.run_stages(normal, tmp_path / "res_normal")
    b = H.run_stages(renamed, tmp_path / "res_renamed")
    assert a.failed is None and b.failed is None, (a.codes, b.codes, b.stderr)
    files = sorted(p.relative_to(a.results) for p in a.results.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b.results) for p in b.results.rglob("*")
                           if p.is_file())
    fractions = read_result_csv(a.results / "claws" / "fractions.csv")
    assert len(fractions) > 0  # the claws stage used trials (the stage ids broke)
    for rel in files:
        pa, pb = a.results / rel, b.results / rel
        if rel.suffix == ".csv":
            ta, tb = read_result_csv(pa), read_result_csv(pb)
        elif rel.suffix == ".parquet":
            ta, tb = pd.read_parquet(pa), pd.read_parquet(pb)
        else:
            ta = None
        if ta is not None:
            if "trial" in tb.columns:  # rows may be ordered by id: compare per trial
                assert tb["trial"].isin(list(back)).all(), (rel, tb["trial"].tolist())
                tb["trial"] = tb["trial"].map(back).astype(ta["trial"].dtype)
                ta, tb = (t.sort_values("trial", kind="stable").reset_index(drop=True)
                          for t in (ta, tb))
            pd.testing.assert_frame_equal(ta, tb, obj=str(rel))
        elif rel.suffix == ".json":
            assert _same_but_ids(json.loads(pa.read_text()), json.loads(pb.read_text()),
                                 back), rel
