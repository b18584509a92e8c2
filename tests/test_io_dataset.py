"""Tests of dataset loading and tidy track tables (threep_analysis.io.dataset, io.forces)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml
from io_helpers import make_good_dataset, rig_coefs

from threep_analysis.io.dataset import load_dataset, load_track, load_tracks
from threep_analysis.io.dlt import project, reconstruct
from threep_analysis.io.dltdv import read_xypts, read_xyzpts, read_xyzres, write_xypts
from threep_analysis.io.errors import DataError
from threep_analysis.io.forces import load_force
from threep_analysis.io.validate import validate_dataset

LOC2D = "tracks/loc_tunnel_f030xypts.csv"


@pytest.fixture(params=["numbered", "named"])
def ds(request, tmp_path):
    return load_dataset(make_good_dataset(tmp_path / "ds", style=request.param))


def test_dataset_basics(ds):
    assert ds.name == "io-test"
    assert list(ds.trials["trial"])[:2] == ["loc_tunnel_f030", "loc_free_f050"]
    assert ds.trials["rate_hz"].dtype == float
    assert np.isnan(ds.trial("drag_1")["frequency_hz"])
    assert set(ds.roles("locomotion")) == {"body", "claw_front", "claw_rear"}
    p = ds.path_of("loc_free_f050")
    assert p.is_absolute() and p.is_relative_to(ds.root.resolve())
    c = ds.calibration("loc_tunnel_f030")
    np.testing.assert_allclose(c, rig_coefs(2), rtol=1e-9)
    with pytest.raises(DataError, match="unknown trial"):
        ds.trial("nope")


def test_2d_track_is_reconstructed(ds):
    df = load_track(ds, "loc_tunnel_f030")
    assert list(df.columns[:3]) == ["trial", "frame", "time_s"]
    for role in ("body", "claw_front", "claw_rear"):
        for c in ("x_mm", "y_mm", "z_mm", "res_px"):
            assert f"{role}_{c}" in df
        for j in (1, 2):
            assert f"{role}_cam{j}_u_px" in df and f"{role}_cam{j}_v_px" in df
    assert len(df) == 60 and (df["trial"] == "loc_tunnel_f030").all()
    np.testing.assert_allclose(df["time_s"].to_numpy(), np.arange(60) / 600.0)
    # helper wrote body z = 2 + 0.05 sin(2 phase) mm with 0.2 px noise
    z = df["body_z_mm"].to_numpy()
    ok = np.isfinite(z)
    assert ok.sum() == 56  # camera 2 missing in 4 frames -> NaN with two cameras
    assert np.all(np.abs(z[ok] - 2.0) < 0.2)
    assert np.nanmedian(df["body_res_px"]) < 1.0
    # the table's camera columns reproduce the reconstruction
    uv = np.stack([df[[f"body_cam{j}_u_px", f"body_cam{j}_v_px"]].to_numpy() for j in (1, 2)], 1)
    xyz, _ = reconstruct(ds.calibration("loc_tunnel_f030"), uv)
    np.testing.assert_allclose(xyz, df[["body_x_mm", "body_y_mm", "body_z_mm"]].to_numpy())


def test_3d_track_uses_sibling_residuals(ds):
    df = load_track(ds, "loc_free_f050")
    name = ds.roles("locomotion")["claw_front"]
    res = read_xyzres(ds.root / "tracks/loc_free_f050xyzres.csv")[name]
    np.testing.assert_array_equal(df["claw_front_res_px"].to_numpy(), res)
    xyz = read_xyzpts(ds.root / "tracks/loc_free_f050xyzpts.csv")[name]
    np.testing.assert_array_equal(df[["claw_front_x_mm", "claw_front_y_mm",
                                      "claw_front_z_mm"]].to_numpy(), xyz)
    assert not any("_cam" in c for c in df.columns)


def test_3d_track_with_sibling_xypts_gets_camera_columns(ds):
    xyz = read_xyzpts(ds.root / "tracks/stop_tunnel_1xyzpts.csv")
    coefs = ds.calibration("loc_tunnel_f030")
    write_xypts(ds.root / "tracks/stop_tunnel_1xypts.csv",
                {k: project(coefs, v) for k, v in xyz.items()},
                style="numbered" if "pt1" in xyz else "named")
    df = load_track(ds, "stop_tunnel_1")
    assert "body_cam2_v_px" in df and df["body_res_px"].isna().all()
    assert validate_dataset(ds.root) == []


def test_bench_track_is_planar_and_scaled(ds):
    df = load_track(ds, "bench_f010")
    assert [c for c in df.columns if c.endswith("_mm")] == ["input_x_mm", "input_y_mm",
                                                             "output_x_mm", "output_y_mm"]
    raw = read_xypts(ds.root / "bench/bench_f010xypts.csv")
    name = ds.roles("transmission_bench")["output"]
    np.testing.assert_allclose(df["output_y_mm"].to_numpy(), raw[name][:, 0, 1] * 0.005)


def test_top_left_origin_is_flipped(tmp_path):
    root = make_good_dataset(tmp_path / "ds")
    ref = load_track(load_dataset(root), "loc_tunnel_f030")
    pts = read_xypts(root / LOC2D)
    write_xypts(root / LOC2D, {k: np.stack([v[..., 0], 1024.0 - v[..., 1]], -1)
                               for k, v in pts.items()})
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["instruments"]["cameras"]["image_origin"] = "top_left"
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta))
    assert validate_dataset(root) == []
    df = load_track(load_dataset(root), "loc_tunnel_f030")
    np.testing.assert_allclose(df["body_z_mm"], ref["body_z_mm"], atol=1e-5)
    # and declaring the wrong origin is caught by the residual check
    meta["instruments"]["cameras"]["image_origin"] = "bottom_left"
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta))
    assert any("median DLT residual" in p.message for p in validate_dataset(root))


def test_load_tracks_concatenates(ds):
    df = load_tracks(ds, ["loc_tunnel_f030", "loc_free_f050"])
    assert len(df) == 60 + 80
    assert list(pd.unique(df["trial"])) == ["loc_tunnel_f030", "loc_free_f050"]
    assert df.loc[df["trial"] == "loc_free_f050", "body_cam1_u_px"].isna().all()
    assert load_tracks(ds, []).empty


def test_load_force(ds):
    drag = load_force(ds, "drag_1")
    assert list(drag.columns) == ["time_s", "force_mN", "stage_mm"]
    pull = load_force(ds, "pull_f080")
    assert list(pull.columns) == ["time_s", "force_mN"] and len(pull) == 400


def test_load_dataset_raises_with_all_problems(tmp_path):
    root = make_good_dataset(tmp_path / "ds")
    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[0, "experiment"] = "locomtion"
    df.loc[4, "rate_hz"] = "-5"
    df.to_csv(root / "trials.csv", index=False)
    with pytest.raises(DataError) as ei:
        load_dataset(root)
    probs = ei.value.problems
    assert any("locomtion" in p for p in probs) and any("rate_hz must be > 0" in p for p in probs)
    assert "2 problems" in str(ei.value)


def test_path_of_refuses_escape_without_validation(tmp_path):
    root = make_good_dataset(tmp_path / "ds")
    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[1, "file"] = "../../etc/passwdxyzpts.csv"
    df.to_csv(root / "trials.csv", index=False)
    ds = load_dataset(root, validate=False)
    with pytest.raises(DataError, match="escapes"):
        ds.path_of("loc_free_f050")


def test_load_track_bad_cell_is_data_error(tmp_path):
    root = make_good_dataset(tmp_path / "ds")
    ds = load_dataset(root)
    lines = (root / LOC2D).read_text().splitlines()
    lines[5] = "x" + lines[5][1:]
    (root / LOC2D).write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"row 6, column pt1_cam1_X"):
        load_track(ds, "loc_tunnel_f030")


def test_experiments_restricts_file_checks(tmp_path):
    root = make_good_dataset(tmp_path / "ds")
    (root / "force/drag_1.csv").write_text("time_s,force_mN,stage_mm\n0,1,x\n")
    assert any("drag_1" in p.file for p in validate_dataset(root))
    assert validate_dataset(root, experiments=["locomotion"]) == []
    ds = load_dataset(root, experiments=["locomotion", "stopping"])
    assert len(ds.trials) == 6
    with pytest.raises(DataError, match="drag_1.csv"):
        load_dataset(root, experiments=["claw_drag"])


def _add_trial(root, row: dict) -> None:
    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    pd.concat([df, pd.DataFrame([row])], ignore_index=True).to_csv(root / "trials.csv",
                                                                   index=False)


@pytest.mark.parametrize("kind", ["xypts", "xyzpts"])
def test_transmission_sweep_trial(tmp_path, kind):
    root = make_good_dataset(tmp_path / "ds")
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["points"]["transmission_sweep"] = {"output_front": "pt1", "output_rear": "pt2"}
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    t = np.arange(300) / 3000.0
    y = 100.0 + 40.0 * np.sin(2 * np.pi * 100.0 * t)
    rel = f"bench/sweep_f100{kind}.csv"
    if kind == "xypts":
        a = np.stack([np.full_like(y, 200.0), y], -1)[:, None, :]
        write_xypts(root / rel, {"pt1": a, "pt2": a + 5.0})
    else:
        from threep_analysis.io.dltdv import write_xyzpts

        a = np.column_stack([np.zeros_like(y), y * 0.005, np.zeros_like(y)])
        write_xyzpts(root / rel, {"pt1": a, "pt2": a + 1.0})
    _add_trial(root, dict(trial="sweep_f100", experiment="transmission_sweep", setup="bench",
                          frequency_hz="100", amplitude="1", rate_hz="3000", file=rel, notes=""))
    assert validate_dataset(root) == []
    df = load_track(load_dataset(root), "sweep_f100")
    np.testing.assert_allclose(df["output_front_y_mm"].to_numpy(), np.round(y, 6) * 0.005,
                               atol=1e-6)  # %.6f of px or mm
    assert ("output_rear_z_mm" in df) == (kind == "xyzpts")
