"""Length units of raw data (io.units): m | cm | mm converted once at ingest, and the
plausibility of track lengths against the robot's declared size."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml
from io_helpers import make_good_dataset

from threep_analysis.io.dataset import load_dataset, load_track
from threep_analysis.io.dlt import read_coefs, write_coefs
from threep_analysis.io.dltdv import read_xyzpts
from threep_analysis.io.units import (
    MM_PER_UNIT,
    PLAUSIBLE_FACTOR,
    likely_unit,
    slide_deceleration_mm_s2,
    to_mm,
    unit_mismatch,
)
from threep_analysis.io.validate import errors_of, format_report, validate_dataset

CAL = "calibration/rigDLTcoefs.csv"


def _set_unit(root, unit: str) -> None:
    p = root / "dataset.yaml"
    meta = yaml.safe_load(p.read_text())
    meta["units"]["length"] = unit
    p.write_text(yaml.safe_dump(meta, sort_keys=False))


def convert_dataset(root, unit: str) -> None:
    """Rewrite the mm dataset ``root`` as a lab working in ``unit`` would have it: every
    xyzpts file in ``unit`` (10 significant digits, as a DLTdv export in metres has) and
    the calibration made with a wand in ``unit`` (lab point x_u = x_mm / k). Pixel files,
    bench tracks (scaled by mm_per_px) and force files stay as they are."""
    k = MM_PER_UNIT[unit]
    for p in sorted(root.rglob("*xyzpts.csv")):
        df = pd.read_csv(p)
        (df / k).to_csv(p, index=False, float_format="%.10g", na_rep="NaN")
    c = read_coefs(root / CAL).copy()
    c[[0, 1, 2, 4, 5, 6, 8, 9, 10]] *= k
    write_coefs(root / CAL, c)


TRACKED = ("loc_tunnel_f030", "loc_free_f050", "stop_tunnel_1", "bench_f010")


@pytest.mark.parametrize("unit", ["m", "cm"])
def test_dataset_in_other_unit_validates_and_ingests_to_the_same_mm_tracks(tmp_path, unit):
    ref = make_good_dataset(tmp_path / "mm")
    other = tmp_path / unit
    shutil.copytree(ref, other)
    convert_dataset(other, unit)
    _set_unit(other, unit)
    problems = validate_dataset(other)
    assert problems == [], format_report(problems, other)
    a, b = load_dataset(ref), load_dataset(other)
    for trial in TRACKED:
        ta, tb = load_track(a, trial), load_track(b, trial)
        assert list(ta.columns) == list(tb.columns)
        mm_cols = [c for c in ta.columns if c.endswith("_mm")]
        assert mm_cols
        # xyzpts values were %.6f mm; as %.10g in m/cm they round to < 1e-9 relative
        np.testing.assert_allclose(tb[mm_cols].to_numpy(), ta[mm_cols].to_numpy(),
                                   rtol=1e-8, atol=1e-9)
        px = [c for c in ta.columns if c.endswith("_px")]
        np.testing.assert_allclose(tb[px].to_numpy(), ta[px].to_numpy(), rtol=1e-6,
                                   atol=1e-9)


@pytest.mark.parametrize("unit, guess", [("m", "metres"), ("cm", "centimetres")])
def test_dataset_in_other_unit_declared_mm_is_refused_naming_the_unit(tmp_path, unit, guess):
    root = make_good_dataset(tmp_path / "ds")
    convert_dataset(root, unit)
    errors = errors_of(validate_dataset(root))
    files = {p.file for p in errors}
    assert {"tracks/loc_tunnel_f030xypts.csv", "tracks/loc_free_f050xyzpts.csv",
            "tracks/stop_tunnel_1xyzpts.csv"} <= files, format_report(errors, root)
    for p in errors:
        assert f"look like {guess}; set units.length: {unit}" in p.message, str(p)


@pytest.mark.parametrize("unit", ["m", "cm"])
def test_stopping_only_dataset_is_checked(tmp_path, unit):
    """A dataset of stopping trials alone (no claw distances to compare) is checked by
    the deceleration of its slides; declared correctly it is valid."""
    root = make_good_dataset(tmp_path / "ds")
    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    df[df["experiment"] == "stopping"].to_csv(root / "trials.csv", index=False)
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["points"] = {"stopping": meta["points"]["stopping"]}
    del meta["instruments"]["cameras"], meta["instruments"]["bench_camera"]
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    assert validate_dataset(root) == []
    convert_dataset(root, unit)
    errors = errors_of(validate_dataset(root))
    assert len(errors) == 1 and errors[0].file == "tracks/stop_tunnel_1xyzpts.csv"
    assert f"set units.length: {unit}" in errors[0].message
    _set_unit(root, unit)
    assert validate_dataset(root) == []
    track = load_track(load_dataset(root), "stop_tunnel_1")
    assert track["body_x_mm"].max() == pytest.approx(0.140625, rel=1e-6)


def test_sweep_xyz_track_in_mm_is_plausible(tmp_path):
    from test_validate import sweep_xyz_trial

    root = make_good_dataset(tmp_path / "ds")
    sweep_xyz_trial(root)
    assert validate_dataset(root) == []
    track = load_track(load_dataset(root), "sweep_f020")
    assert "output_front_x_mm" in track


def test_every_factor_10_error_leaves_the_window():
    """The window spans a factor 10 (typical x/÷ sqrt(10)): every plausible value moved by
    a unit error (10, 100, 1000 either way) is refused, and the unit it came from is
    the one named."""
    assert PLAUSIBLE_FACTOR**2 == pytest.approx(10.0)
    typical = 0.5
    lo, hi = typical / PLAUSIBLE_FACTOR, typical * PLAUSIBLE_FACTOR
    for true in np.geomspace(lo * 1.0001, hi / 1.0001, 41):
        for unit_true, unit_declared in (("m", "mm"), ("cm", "mm"), ("mm", "m"),
                                         ("mm", "cm"), ("m", "cm"), ("cm", "m")):
            # data in unit_true read as unit_declared: the number means a length
            # k_declared / k_true times the true one
            measured = true * MM_PER_UNIT[unit_declared] / MM_PER_UNIT[unit_true]
            msg = unit_mismatch("distance", measured, unit_declared, unit_declared,
                                measured, "body lengths", typical)
            assert msg is not None
            assert likely_unit(measured, unit_declared, lo, hi) == unit_true
        assert unit_mismatch("distance", true, "mm", "mm", true, "body lengths",
                             typical) is None


def test_to_mm():
    a = np.array([[1.0, np.nan, -2.5]])
    np.testing.assert_array_equal(to_mm(a, "m"), [[1000.0, np.nan, -2500.0]])
    np.testing.assert_array_equal(to_mm(a, "cm"), [[10.0, np.nan, -25.0]])
    np.testing.assert_array_equal(to_mm(a, "mm"), a)


@pytest.mark.parametrize("rate_hz, a_mm_s2, v0, cruise_s", [
    (500.0, 3200.0, 30.0, 0.0), (2000.0, 2500.0, 150.0, 0.0), (1000.0, 8000.0, 60.0, 0.0),
    (2000.0, 3200.0, 120.0, 0.3), (500.0, 1500.0, 40.0, 1.0)])
def test_slide_deceleration_recovers_a_constant_deceleration(rate_hz, a_mm_s2, v0, cruise_s):
    """With or without a cruise at v0 before the release (the stopping fit allows one)."""
    rng = np.random.default_rng(3)
    ts = cruise_s + v0 / a_mm_s2
    n = int(2.0 * ts * rate_hz) + 40
    t = np.arange(n) / rate_hz
    u = np.clip(t - cruise_s, 0.0, v0 / a_mm_s2)
    s = v0 * np.minimum(t, cruise_s) + v0 * u - 0.5 * a_mm_s2 * u**2
    direction = np.array([0.6, 0.8, 0.0])
    xyz = 10.0 + s[:, None] * direction + rng.normal(0.0, 1e-4, (n, 3))
    a = slide_deceleration_mm_s2(xyz, rate_hz)
    assert a is not None and a == pytest.approx(a_mm_s2, rel=0.1)


def test_slide_deceleration_is_none_for_no_slide():
    t = np.arange(200) / 500.0
    moving = np.column_stack([40.0 * t, 0 * t, 0 * t])  # never stops
    assert slide_deceleration_mm_s2(moving, 500.0) is None
    rng = np.random.default_rng(0)
    still = rng.normal(0.0, 0.01, (200, 3))  # at rest throughout (noise only)
    assert slide_deceleration_mm_s2(still, 500.0) is None
    assert slide_deceleration_mm_s2(moving[:5], 500.0) is None


def test_bench_lengths_are_declared_mm_and_not_converted(tmp_path):
    """mm_per_px is in mm whatever units.length says: bench tracks do not change."""
    ref = make_good_dataset(tmp_path / "mm")
    other = tmp_path / "m"
    shutil.copytree(ref, other)
    convert_dataset(other, "m")
    _set_unit(other, "m")
    a = load_track(load_dataset(ref), "bench_f010")
    b = load_track(load_dataset(other), "bench_f010")
    pd.testing.assert_frame_equal(a, b)
    assert math.isclose(float(a["input_x_mm"].iloc[0]), 400.0 * 0.005)


def test_xyzpts_reader_itself_is_unit_free(tmp_path):
    """The DLTdv reader returns the file's numbers; only io.units converts."""
    root = make_good_dataset(tmp_path / "ds")
    before = read_xyzpts(root / "tracks/loc_free_f050xyzpts.csv")
    convert_dataset(root, "m")
    after = read_xyzpts(root / "tracks/loc_free_f050xyzpts.csv")
    np.testing.assert_allclose(after["pt1"] * 1000.0, before["pt1"], rtol=1e-9)


def _sweep_xypts_trials(root, gains):
    """transmission_sweep trials (single-camera xypts, pixels = mm / mm_per_px) at 20,
    40, ... Hz whose output stroke is ``gain`` x eq. 3's for the declared robot (an
    actuator rolling off at high frequency has gains below 1)."""
    from threep_analysis.io.dltdv import write_xypts
    from threep_analysis.model.kinematics import output_displacement_mm

    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["points"]["transmission_sweep"] = {"output_front": "pt1", "output_rear": "pt2"}
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    rob, mmpp = meta["robot"], meta["instruments"]["bench_camera"]["mm_per_px"]
    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    rows = []
    for k, gain in enumerate(gains):
        f = 20.0 * (k + 1)
        t = np.arange(400) / (20.0 * f)
        li = rob["input_amplitude_um"] * 1e-3 * 0.5 * (1 - np.cos(2 * np.pi * f * t))
        lo = gain * output_displacement_mm(li, rob["link_length_mm"], rob["alpha0_deg"])
        a = np.column_stack([np.full_like(t, 500.0), 300.0 + lo / mmpp])[:, None, :]
        b = np.column_stack([np.full_like(t, 520.0), 200.0 - lo / mmpp])[:, None, :]
        rel = f"bench/sweep_f{int(f):03d}xypts.csv"
        write_xypts(root / rel, {"pt1": a, "pt2": b})
        row = {c: "" for c in df.columns}
        row.update(trial=f"sweep_f{int(f):03d}", experiment="transmission_sweep",
                   setup="bench", frequency_hz=f"{f:g}", amplitude="1",
                   rate_hz=f"{20 * f:g}", file=rel)
        rows.append(row)
    pd.concat([df, pd.DataFrame(rows)]).to_csv(root / "trials.csv", index=False)


def _set_mm_per_px(root, value):
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["instruments"]["bench_camera"]["mm_per_px"] = value
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def test_sweep_stroke_is_checked_at_the_lowest_frequency(tmp_path):
    """An actuator that rolls off to 0.1 of its stroke at high frequency is valid (only
    the lowest drive frequency is compared with eq. 3); a mm_per_px 10x off is refused,
    once, on the lowest-frequency trial."""
    root = make_good_dataset(tmp_path / "ds")
    _sweep_xypts_trials(root, [1.0, 0.8, 0.3, 0.1])
    assert validate_dataset(root) == []
    _set_mm_per_px(root, 0.05)  # the pixels stay: every length 10x too large
    errors = errors_of(validate_dataset(root))
    sweep = [p for p in errors if "sweep" in p.file]
    assert [p.file for p in sweep] == ["bench/sweep_f020xypts.csv"], format_report(errors, root)
    assert "instruments.bench_camera.mm_per_px looks 10x too large" in sweep[0].message
    assert "checked at the lowest transmission_sweep drive frequency, 20 Hz" in \
        sweep[0].message


def test_still_bench_input_is_left_to_the_analysis(tmp_path):
    """A bench whose input does not move (drive off, pixel noise only) is no unit error:
    validation passes it and the transmission stage reports it (its reason)."""
    from threep_analysis.io.dltdv import read_xypts, write_xypts

    root = make_good_dataset(tmp_path / "ds")
    p = root / "bench/bench_f010xypts.csv"
    pts = read_xypts(p)
    rng = np.random.default_rng(1)
    pts["pt1"] = 400.0 + rng.normal(0.0, 0.4, pts["pt1"].shape)
    write_xypts(p, pts)
    assert validate_dataset(root) == []
    _set_mm_per_px(root, 0.0005)  # a wrong scale is still not an error without motion
    assert validate_dataset(root) == []
