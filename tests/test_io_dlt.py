"""Tests of DLT projection, reconstruction and dltres (threep_analysis.io.dlt)."""

from __future__ import annotations

import numpy as np
import pytest
from io_helpers import look_at_coefs, rig_coefs

from threep_analysis.io.dlt import (
    dlt_from_pinhole,
    project,
    read_coefs,
    reconstruct,
    write_coefs,
)
from threep_analysis.io.errors import DataError


def _points(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-20.0, 20.0, size=(n, 3))


def test_pinhole_matches_explicit_projection():
    rng = np.random.default_rng(1)
    # random proper rotation via QR
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    t = np.array([3.0, -2.0, 200.0])
    f, cx, cy = 1800.0, 640.0, 480.0
    coefs = dlt_from_pinhole(f, cx, cy, q, t)
    assert coefs.shape == (11,)
    xyz = _points(50, 2)
    xc = xyz @ q.T + t
    u = f * xc[:, 0] / xc[:, 2] + cx
    v = f * xc[:, 1] / xc[:, 2] + cy
    uv = project(coefs[:, None], xyz)
    assert uv.shape == (50, 1, 2)
    np.testing.assert_allclose(uv[:, 0, 0], u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(uv[:, 0, 1], v, rtol=0, atol=1e-9)


def test_reconstruct_noise_free_sub_micron():
    coefs = rig_coefs(2)
    xyz = _points(1000, 3)
    uv = project(coefs, xyz)
    rec, res = reconstruct(coefs, uv)
    assert np.max(np.abs(rec - xyz)) < 1e-4  # mm, i.e. 0.1 um
    assert np.nanmax(res) < 1e-6


def _dltres_by_hand(coefs, uv_frame):
    """Independent per-frame DLTdv dltres: lstsq on the 2n x 3 system, reprojection RMSE."""
    used = [j for j in range(coefs.shape[1]) if np.all(np.isfinite(uv_frame[j]))]
    rows, rhs = [], []
    for j in used:
        L = coefs[:, j]
        u, v = uv_frame[j]
        rows.append([u * L[8] - L[0], u * L[9] - L[1], u * L[10] - L[2]])
        rhs.append(L[3] - u)
        rows.append([v * L[8] - L[4], v * L[9] - L[5], v * L[10] - L[6]])
        rhs.append(L[7] - v)
    x, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    sq = 0.0
    for j in used:
        L = coefs[:, j]
        den = L[8] * x[0] + L[9] * x[1] + L[10] * x[2] + 1
        ur = (L[0] * x[0] + L[1] * x[1] + L[2] * x[2] + L[3]) / den
        vr = (L[4] * x[0] + L[5] * x[1] + L[6] * x[2] + L[7]) / den
        sq += (ur - uv_frame[j][0]) ** 2 + (vr - uv_frame[j][1]) ** 2
    return x, np.sqrt(sq / (2 * len(used) - 3))


@pytest.mark.parametrize("n_cams", [2, 3, 4])
def test_reconstruct_with_noise_matches_hand_dltres(n_cams):
    coefs = rig_coefs(n_cams)
    xyz = _points(200, 4)
    rng = np.random.default_rng(5)
    uv = project(coefs, xyz) + rng.normal(0.0, 0.5, size=(200, n_cams, 2))
    if n_cams >= 3:
        uv[::7, 0, :] = np.nan  # one camera missing in some frames
    rec, res = reconstruct(coefs, uv)
    assert np.all(np.isfinite(rec)) and np.all(res > 0)
    for i in [0, 7, 13, 101, 199]:
        x_hand, r_hand = _dltres_by_hand(coefs, uv[i])
        np.testing.assert_allclose(rec[i], x_hand, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res[i], r_hand, rtol=1e-9)
    # noise of 0.5 px should give a few-hundredths-mm error at ~150 mm, 2000 px focal
    assert np.median(np.linalg.norm(rec - xyz, axis=1)) < 0.2


def test_missing_camera_two_cams_gives_nan():
    coefs = rig_coefs(2)
    xyz = _points(10, 6)
    uv = project(coefs, xyz)
    uv[3, 1, :] = np.nan
    uv[5, 0, 0] = np.nan  # only u missing: camera not usable
    rec, res = reconstruct(coefs, uv)
    assert np.all(np.isnan(rec[[3, 5]])) and np.all(np.isnan(res[[3, 5]]))
    ok = np.setdiff1d(np.arange(10), [3, 5])
    assert np.max(np.abs(rec[ok] - xyz[ok])) < 1e-4


def test_missing_camera_three_cams_still_exact():
    coefs = rig_coefs(3)
    xyz = _points(30, 7)
    uv = project(coefs, xyz)
    uv[::3, 2, :] = np.nan
    uv[1::3, 0, :] = np.nan
    rec, res = reconstruct(coefs, uv)
    assert np.max(np.abs(rec - xyz)) < 1e-4
    assert np.nanmax(res) < 1e-6


def test_coefs_round_trip(tmp_path):
    coefs = rig_coefs(3)
    p = tmp_path / "calibration" / "rigDLTcoefs.csv"
    write_coefs(p, coefs)
    back = read_coefs(p)
    assert back.shape == (11, 3)
    np.testing.assert_allclose(back, coefs, rtol=1e-9)
    lines = p.read_text().splitlines()
    assert len(lines) == 11 and all(ln.count(",") == 2 for ln in lines)


def test_read_coefs_errors(tmp_path):
    p = tmp_path / "badDLTcoefs.csv"
    p.write_text("\n".join(["1,2"] * 10) + "\n")
    with pytest.raises(DataError, match="10 rows, expected 11"):
        read_coefs(p)
    p.write_text("\n".join(["1,2"] * 5 + ["1,x"] + ["1,2"] * 5) + "\n")
    with pytest.raises(DataError, match="row 6, column 2"):
        read_coefs(p)
    with pytest.raises(DataError, match="not found"):
        read_coefs(tmp_path / "missing.csv")


def test_look_at_camera_sees_origin_at_principal_point():
    c = look_at_coefs((100.0, 50.0, 80.0), focal_px=1500.0, cx_px=400.0, cy_px=300.0)
    uv = project(c[:, None], np.zeros((1, 3)))
    np.testing.assert_allclose(uv[0, 0], [400.0, 300.0], atol=1e-9)
    up = project(c[:, None], np.array([[0.0, 0.0, 5.0]]))
    assert up[0, 0, 1] > 300.0  # lab up is image up (bottom-left origin)


def test_degenerate_rig_gives_nan_not_crash():
    c1 = rig_coefs(1)
    coefs = np.column_stack([c1, c1])  # the same camera twice: depth is unobservable
    xyz = _points(5, 8)
    rec, res = reconstruct(coefs, project(coefs, xyz))
    assert np.isnan(rec).all() and np.isnan(res).all()


def test_reconstruct_rejects_wrong_shapes():
    coefs = rig_coefs(2)
    with pytest.raises(ValueError):
        reconstruct(coefs, np.zeros((4, 3, 2)))
    with pytest.raises(ValueError):
        reconstruct(coefs, np.zeros((4, 4)))
