"""Argus and DLTdv5/7/8 exports as the tools write them, lens-distortion profiles and
camera offsets (issue 22, items 1, 3, 4).

The files are written by ``tests/lab_formats.py`` from the tools' published layouts (never
copied files). Scenes are synthetic pinhole rigs with a known distortion profile.
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from io_helpers import good_meta
from lab_formats import (
    write_argus_clicker_profile,
    write_argus_dlt_coefficients,
    write_argus_export,
    write_dltdv_export,
    write_easywand_coefs,
)

from threep_analysis.io.dataset import (
    load_dataset,
    load_track,
    write_dataset_yaml,
    write_trials_csv,
)
from threep_analysis.io.dlt import dlt_look_at, project, read_coefs, reconstruct
from threep_analysis.io.dltdv import read_xypts, read_xyzpts, read_xyzres
from threep_analysis.io.errors import DataError
from threep_analysis.io.offsets import scan_offsets
from threep_analysis.io.profile import (
    CameraProfile,
    distort_px,
    distortion_trend,
    read_profile,
    undistort_px,
)
from threep_analysis.io.validate import errors_of, format_report, validate_dataset

TRACKS = ("Track 1", "Track 2", "Track 3")
ROLES = ("body", "claw_front", "claw_rear")
FOCAL_PX, CX_PX, CY_PX = 600.0, 511.5, 511.5
WIDE_K = np.array([[-0.20, 0.05, 1e-3, -5e-4, 0.0], [-0.18, 0.04, -8e-4, 6e-4, 0.0]])
"""GoPro-class radial distortion (k1 about -0.2) with small tangential terms."""
SCENE_MM = 120.0
"""Extent of the synthetic track along x (the scene size for the 1e-6 criterion)."""


def _rig() -> np.ndarray:
    return np.column_stack([dlt_look_at((150.0, -60.0, 80.0), (0, 0, 0), FOCAL_PX, CX_PX, CY_PX),
                            dlt_look_at((-40.0, -150.0, 90.0), (0, 0, 0), FOCAL_PX, CX_PX,
                                        CY_PX)])


def _profile(k=WIDE_K) -> CameraProfile:
    n = k.shape[0]
    return CameraProfile(np.full(n, FOCAL_PX), np.full(n, 2 * CX_PX), np.full(n, 2 * CY_PX),
                         np.full(n, CX_PX), np.full(n, CY_PX), np.asarray(k, float))


def _scene(n: int = 120) -> dict[str, np.ndarray]:
    """A robot crossing the field of view: body from -60 to +60 mm along x, claws 6 mm
    fore and aft (body-claw distances plausible for the 18 mm robot)."""
    t = np.arange(n) / 600.0
    ph = 2 * np.pi * 30.0 * t
    body = np.column_stack([np.linspace(-SCENE_MM / 2, SCENE_MM / 2, n), 8.0 * np.sin(ph / 4),
                            2.0 + 0.05 * np.sin(2 * ph)])
    front = body + np.column_stack([6.0 + 0.25 * np.sin(ph), np.zeros(n), -2.0 * np.ones(n)])
    rear = body + np.column_stack([-6.0 + 0.25 * np.sin(ph + 1), np.zeros(n), -2.0 * np.ones(n)])
    return dict(zip(ROLES, (body, front, rear), strict=True))


def _argus_dataset(root, *, k=WIDE_K, profile=True, offsets=None, noise_px=0.0):
    """An Argus project as exported: clicker ``-xypts/-xyzpts/-xyzres/-offsets`` of two
    trials, Wand ``-dlt-coefficients.csv`` and ``-clicker-profile.txt``; the image points
    are the pinhole projections distorted with ``k``."""
    import pandas as pd

    rng = np.random.default_rng(7)
    coefs = _rig()
    prof = _profile(k)
    write_argus_dlt_coefficients(root / "calibration" / "wand-dlt-coefficients.csv", coefs)
    write_argus_clicker_profile(root / "calibration" / "wand-clicker-profile.txt",
                                prof.focal_px, prof.cx_px, prof.cy_px, prof.k)
    scene = _scene()
    n = next(iter(scene.values())).shape[0]
    xy, xyz, res = {}, {}, {}
    for track, role in zip(TRACKS, ROLES, strict=True):
        uv = distort_px(prof, project(coefs, scene[role]))
        uv = uv + rng.normal(0.0, noise_px, uv.shape) if noise_px else uv
        uv[40:43, 1] = np.nan  # a gap in camera 2
        xy[track] = uv
        xyz[track] = scene[role].copy()
        xyz[track][40:43] = np.nan
        res[track] = np.where(np.isnan(xyz[track][:, 0]), np.nan, 1e-9)
    off = np.tile([0.0, 12.0], (n, 1)) if offsets is None else offsets
    for name in ("loc_a", "loc_b"):
        write_argus_export(root / "tracks" / name, xy=xy, xyz=xyz, res=res, offsets=off)
    meta = good_meta()
    cams = meta["instruments"]["cameras"]
    cams["calibration"] = "calibration/wand-dlt-coefficients.csv"
    cams["image_height_px"] = [1023, 1023]  # Argus writes the height as 2 cy
    if profile:
        cams["profile"] = "calibration/wand-clicker-profile.txt"
    meta["points"]["locomotion"] = dict(zip(ROLES, TRACKS, strict=True))
    meta["points"]["stopping"] = {"body": "Track 1"}
    write_dataset_yaml(root / "dataset.yaml", meta)
    trials = pd.DataFrame([
        ("loc_a", "locomotion", "tunnel", 30.0, 1.0, 600.0, "tracks/loc_a-xypts.csv"),
        ("loc_b", "locomotion", "free", 30.0, 1.0, 600.0, "tracks/loc_b-xyzpts.csv"),
    ], columns=["trial", "experiment", "setup", "frequency_hz", "amplitude", "rate_hz", "file"])
    trials["notes"] = ""
    write_trials_csv(root / "trials.csv", trials)
    return root, scene


@pytest.fixture
def argus(tmp_path):
    root, scene = _argus_dataset(tmp_path / "argus")
    return root, scene


# --- formats read as exported -------------------------------------------------------------

def test_argus_clicker_files_are_read_as_exported(tmp_path):
    rng = np.random.default_rng(1)
    n = 25
    xy = {t: rng.uniform(0, 1000, (n, 3, 2)) for t in ("Track 1", "Track 10", "Track 2")}
    xy["Track 1"][3, 2] = np.nan
    xyz = {t: rng.uniform(-50, 50, (n, 3)) for t in xy}
    res = {t: rng.uniform(0, 2, n) for t in xy}
    write_argus_export(tmp_path / "trial01", xy=xy, xyz=xyz, res=res)
    header = (tmp_path / "trial01-xypts.csv").read_text().splitlines()[0]
    cols = header.split(",")
    assert cols == sorted(cols) and "Track 1_cam_1_x" in cols  # Argus sorts: Track 10 first
    got = read_xypts(tmp_path / "trial01-xypts.csv")
    assert set(got) == set(xy)
    for t in xy:
        np.testing.assert_array_equal(got[t], xy[t])
        np.testing.assert_array_equal(read_xyzpts(tmp_path / "trial01-xyzpts.csv")[t], xyz[t])
        np.testing.assert_array_equal(read_xyzres(tmp_path / "trial01-xyzres.csv")[t], res[t])


@pytest.mark.parametrize("version", [5, 7, 8])
def test_dltdv_exports_are_read_as_exported(tmp_path, version):
    rng = np.random.default_rng(version)
    n = 30
    xy = {"body": rng.uniform(0, 1000, (n, 2, 2)), "claw": rng.uniform(0, 1000, (n, 2, 2))}
    xy["claw"][5:9, 1] = np.nan
    xyz = {k: rng.uniform(-50, 50, (n, 3)) for k in xy}
    res = {k: rng.uniform(0, 2, n) for k in xy}
    offsets = np.zeros((n, 2))
    offsets[:, 1] = 4.0
    xy["body"][5:9, 1] = np.nan
    offsets[5:9, 1] = np.nan  # no point of camera 2 there: DLTdv records nothing, writes 0
    write_dltdv_export(tmp_path / "run1", xy=xy, xyz=xyz, res=res, offsets=offsets,
                       version=version)
    names = ["pt1", "pt2"] if version < 8 else ["body", "claw"]
    got = read_xypts(tmp_path / "run1xypts.csv")
    assert list(got) == names
    for nm, key in zip(names, xy, strict=True):
        np.testing.assert_allclose(got[nm], xy[key], atol=5e-7)  # %.6f
        np.testing.assert_allclose(read_xyzpts(tmp_path / "run1xyzpts.csv")[nm], xyz[key],
                                   atol=5e-7)
        np.testing.assert_allclose(read_xyzres(tmp_path / "run1xyzres.csv")[nm], res[key],
                                   atol=5e-7)
    assert "0.000000" in (tmp_path / "run1offsets.csv").read_text()
    tracked = np.isfinite(xy["claw"]).all(axis=2) | np.isfinite(xy["body"]).all(axis=2)
    off, issues = scan_offsets(tmp_path / "run1offsets.csv", n, 2, tracked)
    assert issues == [] and off.tolist() == [0.0, 4.0]


def test_calibration_files_of_argus_and_easywand_are_read(tmp_path):
    coefs = _rig()
    write_argus_dlt_coefficients(tmp_path / "a-dlt-coefficients.csv", coefs)
    write_easywand_coefs(tmp_path / "e_dltCoefs.csv", coefs)
    np.testing.assert_array_equal(read_coefs(tmp_path / "a-dlt-coefficients.csv"), coefs)
    np.testing.assert_allclose(read_coefs(tmp_path / "e_dltCoefs.csv"), coefs, rtol=1e-9)


def test_clicker_profile_is_read_as_written(tmp_path):
    prof = _profile()
    path = tmp_path / "wand-clicker-profile.txt"
    write_argus_clicker_profile(path, prof.focal_px, prof.cx_px, prof.cy_px, prof.k)
    first = path.read_text().splitlines()[0].split(" ")
    assert len(first) == 12 and first[0] == "1"
    got = read_profile(path, 2)
    for a in ("focal_px", "cx_px", "cy_px", "k"):
        np.testing.assert_array_equal(getattr(got, a), getattr(prof, a))
    np.testing.assert_array_equal(got.width_px, 2 * prof.cx_px)
    # DLTdv8 reads the same numbers separated by commas or several spaces (importdata)
    path.write_text(path.read_text().replace(" ", ",  "))
    np.testing.assert_array_equal(read_profile(path, 2).k, prof.k)
    # the commented example of docs/data-format.md; messages name the file's line
    doc = ("# camera f width height cx cy aspect_ratio k1 k2 t1 t2 k3\n"
           "1 900.0 1919.0 1079.0 959.5 539.5 1.0 -0.25 0.06 0.0 0.0 0.0\n"
           "2 905.2 1922.0 1080.4 961.0 540.2 1.0 -0.24 0.05 0.0005 -0.0002 0.0\n")
    path.write_text(doc)
    assert read_profile(path, 2).k[1].tolist() == [-0.24, 0.05, 0.0005, -0.0002, 0.0]
    path.write_text(doc.replace("-0.24", "x"))
    with pytest.raises(DataError, match="row 3, column 8 \\(k1\\): not a number"):
        read_profile(path, 2)


# --- distortion ---------------------------------------------------------------------------

def test_undistort_inverts_distort_over_the_whole_image():
    prof = _profile()
    g = np.linspace(0.0, 2 * CX_PX, 41)
    uu, vv = np.meshgrid(g, g)
    uv = np.repeat(np.column_stack([uu.ravel(), vv.ravel()])[:, None, :], 2, axis=1)
    ideal, n_bad = undistort_px(prof, uv)
    assert n_bad == 0
    np.testing.assert_allclose(distort_px(prof, ideal), uv, atol=1e-9)
    # and the other way round from ideal points
    back, n_bad = undistort_px(prof, distort_px(prof, uv))
    assert n_bad == 0
    np.testing.assert_allclose(back, uv, atol=1e-9)


def test_points_beyond_the_fold_of_the_model_are_refused():
    """k1 = -0.4 folds the image at r_d = 0.61 f (where d r_d / d r = 0, r^2 = 1/1.2): a
    point recorded farther from the centre has no undistorted position; nearer ones have."""
    prof = _profile(np.array([[-0.4, 0, 0, 0, 0], [-0.4, 0, 0, 0, 0]]))
    uv = np.array([[[CX_PX + 0.55 * FOCAL_PX, CY_PX], [CX_PX, CY_PX - 0.60 * FOCAL_PX]],
                   [[CX_PX + 0.62 * FOCAL_PX, CY_PX], [CX_PX, CY_PX]]])
    out, n_bad = undistort_px(prof, uv)
    assert n_bad == 1 and np.isnan(out[1, 0]).all() and np.isfinite(out[0]).all()
    np.testing.assert_allclose(distort_px(prof, out[:1]), uv[:1], atol=1e-9)


def test_distorted_points_are_recovered_to_1e_6_of_the_scene(argus):
    root, scene = argus
    ds = load_dataset(root)
    tr = load_track(ds, "loc_a")
    err = max(np.nanmax(np.abs(tr[[f"{r}_x_mm", f"{r}_y_mm", f"{r}_z_mm"]].to_numpy()
                               - scene[r]))
              for r in ROLES)
    assert err <= 1e-6 * SCENE_MM, err
    assert np.nanmax(tr["body_res_px"]) < 1e-6
    # the camera columns stay as tracked (distorted), for overlays on the video
    raw = read_xypts(root / "tracks" / "loc_a-xypts.csv")["Track 1"]
    np.testing.assert_array_equal(tr["body_cam1_u_px"].to_numpy(), raw[:, 0, 0])


def test_without_the_profile_distortion_costs_millimetres(tmp_path):
    root, scene = _argus_dataset(tmp_path / "a", profile=False)
    ds = load_dataset(root, validate=False)
    tr = load_track(ds, "loc_a")
    err = np.nanmax(np.abs(tr[["body_x_mm", "body_y_mm", "body_z_mm"]].to_numpy()
                           - scene["body"]))
    assert err > 1e3 * 1e-6 * SCENE_MM  # the profile matters by orders of magnitude


def test_validate_accepts_an_argus_export_as_exported(argus):
    root, _ = argus
    probs = validate_dataset(root)
    assert probs == [], format_report(probs, root)


def test_uncorrected_distortion_is_a_validate_warning(tmp_path):
    root, _ = _argus_dataset(tmp_path / "a", profile=False, noise_px=0.05)
    probs = validate_dataset(root)
    assert errors_of(probs) == [], format_report(probs, root)
    warn = [p for p in probs if "grows with the distance from the image centre" in p.message]
    assert {p.file for p in warn} == {"tracks/loc_a-xypts.csv"}, format_report(probs, root)
    assert all(p.level == "warning" for p in warn)
    # the same scene with the profile declared: no warning
    root2, _ = _argus_dataset(tmp_path / "b", profile=True, noise_px=0.05)
    assert validate_dataset(root2) == []


def test_pinhole_noise_alone_shows_no_distortion_trend():
    rng = np.random.default_rng(3)
    coefs = _rig()
    xyz = rng.uniform(-60, 60, (400, 3))
    uv = project(coefs, xyz) + rng.normal(0.0, 1.0, (400, 2, 2))
    _, res = reconstruct(coefs, uv)
    assert distortion_trend(coefs, uv, res) is None
    prof = _profile(np.array([[-0.05, 0, 0, 0, 0], [-0.05, 0, 0, 0, 0]]))
    uvd = distort_px(prof, project(coefs, xyz)) + rng.normal(0.0, 0.1, (400, 2, 2))
    _, resd = reconstruct(coefs, uvd)
    assert distortion_trend(coefs, uvd, resd) is not None


# --- what Argus' own reconstruction solves (docs/data-format.md, "Argus") ----------------

def _argus_clicker_system(coefs: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The linear system argus_gui's ``tools.uv_to_xyz`` builds for one frame, as read in
    its source: rows are written at ``A[k]`` and ``A[k + 1]`` for camera ``k`` (not
    ``2k``, ``2k + 1``), so each camera's v row is overwritten by the next camera's u row
    and the last rows stay zero; solved by ``lstsq``."""
    n = uv.shape[0]
    a = np.zeros((2 * n, 3))
    b = np.zeros(2 * n)
    for k in range(n):
        L = coefs[:, k]
        u, v = uv[k]
        a[k] = [u * L[8] - L[0], u * L[9] - L[1], u * L[10] - L[2]]
        a[k + 1] = [v * L[8] - L[4], v * L[9] - L[5], v * L[10] - L[6]]
        b[k] = L[3] - u
        b[k + 1] = L[7] - v
    return np.linalg.lstsq(a, b, rcond=None)[0]


def test_argus_clicker_reconstruction_drops_equations():
    """Exact data: Argus' system and DLT least squares agree. Noisy data: Argus' 3-D is
    the exact solution of camera 1's u and camera 2's u and v -- camera 1's v is never
    used -- so it differs from the least-squares point by an amount that grows with the
    image noise."""
    rng = np.random.default_rng(11)
    # two cameras 4.8 m from the scene (mm), GoPro-like focal length
    coefs = np.column_stack([dlt_look_at((4800.0, -1500.0, 800.0), (0, 0, 0), 900.0, 959.5,
                                         539.5),
                             dlt_look_at((-1200.0, -4800.0, 900.0), (0, 0, 0), 900.0, 959.5,
                                         539.5)])
    xyz = rng.uniform(-500, 500, (200, 3))
    uv = project(coefs, xyz)
    argus_exact = np.array([_argus_clicker_system(coefs, uv[i]) for i in range(200)])
    np.testing.assert_allclose(argus_exact, xyz, atol=1e-6)
    noisy = uv + rng.normal(0.0, 1.0, uv.shape)
    lsq, _ = reconstruct(coefs, noisy)
    argus_noisy = np.array([_argus_clicker_system(coefs, noisy[i]) for i in range(200)])
    # Argus' answer ignores camera 1's v: changing it does not move Argus' point
    moved = noisy.copy()
    moved[:, 0, 1] += 5.0
    argus_moved = np.array([_argus_clicker_system(coefs, moved[i]) for i in range(200)])
    np.testing.assert_allclose(argus_moved, argus_noisy, atol=1e-9)
    diff = np.linalg.norm(argus_noisy - lsq, axis=1)
    assert np.median(diff) > 0.5  # mm: 1 px of noise at 4.8 m


# --- offsets ------------------------------------------------------------------------------

def test_constant_offsets_are_honoured_as_stored(argus):
    root, scene = argus
    off = (root / "tracks" / "loc_a-offsets.csv").read_text().splitlines()
    assert off[0] == "camera_1,camera_2" and off[1] == "0.0,12.0"
    tr = load_track(load_dataset(root), "loc_a")
    np.testing.assert_allclose(tr["body_x_mm"].to_numpy()[:40], scene["body"][:40, 0],
                               atol=1e-9)


def _offsets(root, fn):
    p = root / "tracks" / "loc_a-offsets.csv"
    lines = p.read_text().splitlines()
    lines = fn(lines)
    p.write_text("\n".join(lines) + "\n")


def _change_at(row, text):
    def f(lines):
        lines[row] = text
        return lines
    return f


def _profile_edit(fn):
    def f(root):
        p = root / "calibration" / "wand-clicker-profile.txt"
        p.write_text(fn(p.read_text()))
    return f


def _row_cell(row, col, value):
    def f(text):
        rows = [r.split(" ") for r in text.splitlines()]
        rows[row][col] = value
        return "\n".join(" ".join(r) for r in rows) + "\n"
    return f


def _link_out(rel):
    def f(root):
        dst = root / rel
        out = root.parent / ("outside_" + dst.name)
        shutil.move(dst, out)
        os.symlink(out, dst)
    return f


PROFILE = "calibration/wand-clicker-profile.txt"
OFFSETS = "tracks/loc_a-offsets.csv"

BAD_FILES = [
    # (id, breaker, file reported by validate, message substring)
    ("profile_ten_columns", _profile_edit(lambda t: "\n".join(
        " ".join(r.split(" ")[:1] + r.split(" ")[1:2] + r.split(" ")[4:12]) for r in
        t.splitlines()) + "\n"), PROFILE, "row 1: 10 numbers; this looks like an Argus "
     "-camera-<n>-profile.txt"),
    ("profile_one_camera_row", _profile_edit(lambda t: t.splitlines()[0] + "\n"), PROFILE,
     "1 camera row(s) but dataset.yaml instruments.cameras.count is 2"),
    ("profile_nan_k1", _profile_edit(_row_cell(1, 7, "NaN")), PROFILE,
     "row 2, column 8 (k1): value is not finite"),
    ("profile_inf_focal", _profile_edit(_row_cell(0, 1, "inf")), PROFILE,
     "row 1, column 2 (f): infinite value 'inf'"),
    ("profile_text_cell", _profile_edit(_row_cell(0, 4, "centre")), PROFILE,
     "row 1, column 5 (cx): not a number"),
    ("profile_aspect_ratio", _profile_edit(_row_cell(0, 6, "1.1")), PROFILE,
     "aspect ratio 1.1; DLTdv8 and Argus ignore this column"),
    ("profile_camera_order", _profile_edit(_row_cell(0, 0, "2")), PROFILE,
     "camera number 2; rows must be cameras 1, 2, ... in order"),
    ("profile_folds_the_image", _profile_edit(_row_cell(0, 7, "-5")), PROFILE,
     "camera 1: the distortion coefficients cannot be inverted at 129 of 132 points on the "
     "border"),
    ("profile_empty", _profile_edit(lambda t: "\n"), PROFILE, "camera profile file is empty"),
    ("profile_binary", lambda r: (r / PROFILE).write_bytes(b"1 2\x00 3\n"), PROFILE,
     "binary content"),
    ("profile_symlink_out", _link_out(PROFILE), "dataset.yaml",
     "key instruments.cameras.profile: path 'calibration/wand-clicker-profile.txt' resolves "
     "outside the dataset folder"),
    ("profile_missing", lambda r: (r / PROFILE).unlink(), "dataset.yaml",
     "camera profile file 'calibration/wand-clicker-profile.txt' not found"),
    ("offsets_change", lambda r: _offsets(r, _change_at(30, "0.0,13.0")), OFFSETS,
     "row 31, column camera_2: camera 2 offset changes from 12 (row 2) to 13"),
    ("offsets_fractional", lambda r: _offsets(r, lambda ls: [ls[0]] + [
        "0.0,12.5" for _ in ls[1:]]), OFFSETS, "offset 12.5 is not a whole number of frames"),
    ("offsets_three_cameras", lambda r: _offsets(r, lambda ls: [ls[0] + ",camera_3"] + [
        x + ",0.0" for x in ls[1:]]), OFFSETS,
     "3 camera column(s) but the track has 2 camera(s)"),
    ("offsets_unknown_column", lambda r: _offsets(r, lambda ls: ["cam_one,camera_2"] + ls[1:]),
     OFFSETS, "unknown offsets column 'cam_one'"),
    ("offsets_inf", lambda r: _offsets(r, _change_at(5, "0.0,inf")), OFFSETS,
     "row 6, column camera_2"),
    ("offsets_short", lambda r: _offsets(r, lambda ls: ls[:50]), OFFSETS,
     "49 rows but the track has 120 frames"),
    ("offsets_symlink_out", _link_out(OFFSETS), OFFSETS,
     "sibling offsets file: path 'tracks/loc_a-offsets.csv' resolves outside"),
]


@pytest.mark.parametrize("case", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_profile_and_offsets_files_are_refused(argus, case):
    """validate names the file, the row/column and the problem; ingest (load_track, as the
    pipeline's jobs call it) refuses the trial with a DataError, never a traceback."""
    _id, breaker, file, needle = case
    root, _ = argus
    breaker(root)
    probs = validate_dataset(root)
    text = format_report(probs, root)
    assert any(p.file == file and needle in f"{p.location}: {p.message}" and p.level == "error"
               for p in probs), text
    assert str(root.parent / "outside_") not in text  # a link's target is never echoed
    ds = load_dataset(root, validate=False)
    with pytest.raises(DataError) as exc:
        load_track(ds, "loc_a")
    assert "Traceback" not in str(exc.value)


def test_dltdv_offsets_next_to_a_dltdv_track_are_checked(tmp_path):
    """DLTdv7 writes 0 where it recorded no offset (camera 2 untracked in rows 20-23 of the
    test dataset's xypts): accepted; a different offset in a tracked row is refused."""
    from io_helpers import make_good_dataset

    root = make_good_dataset(tmp_path / "ds")
    pts = read_xypts(root / "tracks" / "loc_tunnel_f030xypts.csv")
    n = next(iter(pts.values())).shape[0]
    off = np.zeros((n, 2))
    off[:, 1] = 7.0
    off[20:24, 1] = np.nan  # written as 0 by DLTdv
    write_dltdv_export(root / "tracks" / "loc_tunnel_f030", offsets=off, version=7)
    assert (root / "tracks" / "loc_tunnel_f030offsets.csv").read_text().splitlines()[21] == \
        "0.000000,0.000000"
    assert validate_dataset(root) == []
    off[30, 1] = 8.0
    write_dltdv_export(root / "tracks" / "loc_tunnel_f030", offsets=off, version=7)
    text = format_report(validate_dataset(root), root)
    assert "tracks/loc_tunnel_f030offsets.csv, row 32, column cam2_offset: camera 2 offset " \
        "changes from 7 (row 2) to 8" in text, text


def test_argus_sparse_save_is_refused_with_a_hint(argus):
    import pandas as pd

    root, _ = argus
    (root / "tracks" / "loc_a-xypts.tsv").write_text("Row\tColumn\tEntry\n1\t1\t512.0\n")
    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[df["trial"] == "loc_a", "file"] = "tracks/loc_a-xypts.tsv"
    df.to_csv(root / "trials.csv", index=False)
    text = format_report(validate_dataset(root), root)
    assert "'tracks/loc_a-xypts.tsv' is not a .csv file (an Argus sparse save" in text, text


@pytest.mark.parametrize("name, ok", [("Track 1", True), ("head-tip", True), ("pt1", True),
                                      ("Track 1 ", False), ("1st", False), ("a/b", False),
                                      ("x" * 65, False)])
def test_point_names_in_the_point_map(argus, name, ok):
    from threep_analysis.io.dataset import write_dataset_yaml as save
    from threep_analysis.io.validate import load_yaml

    root, _ = argus
    meta, _ = load_yaml(root / "dataset.yaml")
    meta["points"]["stopping"]["body"] = name
    save(root / "dataset.yaml", meta)
    bad = [p for p in validate_dataset(root) if "points.stopping.body" in
           f"{p.location} {p.message}"]
    assert (bad == []) == ok, bad


def test_profile_applies_in_the_files_own_coordinates_with_top_left_origin(tmp_path):
    """A top-left tracker with a profile measured in its own (top-left) pixels: the points
    are undistorted first, then flipped to the calibration's bottom-left convention."""
    from threep_analysis.io.validate import load_yaml

    root, scene = _argus_dataset(tmp_path / "a")
    h = 1023.0
    coefs = _rig()
    prof_tl = _profile()
    prof_tl = CameraProfile(prof_tl.focal_px, prof_tl.width_px, prof_tl.height_px,
                            prof_tl.cx_px, h - prof_tl.cy_px, prof_tl.k)
    xy = {}
    for track, role in zip(TRACKS, ROLES, strict=True):
        ideal_tl = project(coefs, scene[role])
        ideal_tl[..., 1] = h - ideal_tl[..., 1]
        xy[track] = distort_px(prof_tl, ideal_tl)
    write_argus_export(root / "tracks" / "loc_a", xy=xy)
    write_argus_clicker_profile(root / PROFILE, prof_tl.focal_px, prof_tl.cx_px,
                                prof_tl.cy_px, prof_tl.k)
    meta, _ = load_yaml(root / "dataset.yaml")
    meta["instruments"]["cameras"]["image_origin"] = "top_left"
    meta["instruments"]["cameras"]["image_height_px"] = [h, h]
    write_dataset_yaml(root / "dataset.yaml", meta)
    tr = load_track(load_dataset(root), "loc_a")
    err = np.nanmax(np.abs(tr[["body_x_mm", "body_y_mm", "body_z_mm"]].to_numpy()
                           - scene["body"]))
    assert err <= 1e-6 * SCENE_MM, err
