"""Camera profiles (pinhole intrinsics + radial/tangential lens distortion) and undistortion.

The optional ``instruments.cameras.profile`` file of a dataset, in the layout DLTdv8
(``dvSetUndistortion.m``: ``create_Tforms([p(2),p(2)], p(5:6), p(8:12), p(3:4))``) and the
Argus clicker (``argus-click``: ``load_camera``, a 12-column ``-clicker-profile.txt``
written by Argus Wand's ``sbaDriver.fix``) read: one row per camera, 12 numbers separated
by spaces (commas are accepted too; ``#`` starts a comment, as for Argus' ``np.loadtxt``)::

    camera f_px width_px height_px cx_px cy_px aspect_ratio k1 k2 t1 t2 k3

``camera`` is 1, 2, ... in order; ``f`` the focal length and ``(cx, cy)`` the principal
point in pixels, in the image coordinates of the track files the profile belongs to (for
DLTdv and Argus: origin bottom-left, y up -- both tools apply the profile to the points
as they store them); ``k1 k2 k3`` radial and ``t1 t2`` tangential coefficients in OpenCV's
order and meaning (``distCoeffs = (k1, k2, p1, p2, k3)``; DLTdv8's ``undistort_Tform``
and Argus' ``undistort_pts`` -> ``cv2.undistortPoints`` both use it). Both tools ignore
the aspect-ratio column (one focal length for x and y), so a value other than 1 is
refused rather than silently dropped.

Distortion model (pixel ``(u, v)`` -> normalised ``x = (u - cx) / f``, ``y = (v - cy) / f``,
``r2 = x^2 + y^2``)::

    x_d = x (1 + k1 r2 + k2 r2^2 + k3 r2^3) + 2 t1 x y + t2 (r2 + 2 x^2)
    y_d = y (1 + k1 r2 + k2 r2^2 + k3 r2^3) + t1 (r2 + 2 y^2) + 2 t2 x y

:func:`distort_px` applies it; :func:`undistort_px` inverts it by Newton's method to
:data:`UNDISTORT_TOL` (the tools iterate a fixed 3 (DLTdv8) or 5 (OpenCV's default)
fixed-point steps, which is not converged near the corners of a wide-angle image). The
DLT coefficients of a calibration made with a profile (Argus Wand, easyWand with a
profile) map lab points to *undistorted* pixels, so image points are undistorted before
the DLT reconstruction.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from threep_analysis.io._table import Issue, cap_issues, not_regular, parse_number, raise_issues

N_COLUMNS = 12
"""Numbers per camera row: camera f width height cx cy aspect_ratio k1 k2 t1 t2 k3."""
MAX_PROFILE_BYTES = 65536
"""A profile file larger than this (bytes) is refused before it is read."""
UNDISTORT_TOL = 1e-13
"""Newton's method stops when the distorted image of the estimate is this close (in
normalised image units, i.e. times ``f`` in px) to the observed point."""
UNDISTORT_MAX_ITER = 60
"""Newton steps at most; a point not converged by then is NaN (and reported)."""
ASPECT_TOLERANCE = 1e-9
"""``|aspect_ratio - 1|`` allowed (DLTdv8 and Argus use one focal length)."""
BORDER_SAMPLES = 33
"""Points per image edge at which :func:`profile_issues` checks that the distortion can be
inverted inside the image."""

_SPLIT = re.compile(r"[,\s]+")


@dataclass(frozen=True)
class CameraProfile:
    """Per-camera intrinsics, arrays of length ``n_cams`` (``k``: ``(n_cams, 5)``, the
    coefficients ``k1 k2 t1 t2 k3``)."""

    focal_px: np.ndarray
    width_px: np.ndarray
    height_px: np.ndarray
    cx_px: np.ndarray
    cy_px: np.ndarray
    k: np.ndarray

    @property
    def n_cams(self) -> int:
        """Number of cameras (rows of the file)."""
        return int(self.focal_px.shape[0])

    def subset(self, n_cams: int) -> CameraProfile:
        """The first ``n_cams`` cameras."""
        return CameraProfile(self.focal_px[:n_cams], self.width_px[:n_cams],
                             self.height_px[:n_cams], self.cx_px[:n_cams],
                             self.cy_px[:n_cams], self.k[:n_cams])


def _distort_norm(x: np.ndarray, y: np.ndarray, k: np.ndarray):
    """Distorted normalised coordinates, the Jacobian entries and the radial factor; ``k``
    broadcasts as ``(..., 5)`` against ``x``/``y``."""
    k1, k2, t1, t2, k3 = (k[..., i] for i in range(5))
    r2 = x * x + y * y
    rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3)  # d rad / d r2
    xd = x * rad + 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x)
    yd = y * rad + t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y
    jxx = rad + 2.0 * x * x * drad + 2.0 * t1 * y + 6.0 * t2 * x
    jyy = rad + 2.0 * y * y * drad + 6.0 * t1 * y + 2.0 * t2 * x
    jxy = 2.0 * x * y * drad + 2.0 * t1 * x + 2.0 * t2 * y
    return xd, yd, jxx, jxy, jyy, rad


def _check_uv(profile: CameraProfile, uv_px: np.ndarray) -> np.ndarray:
    uv = np.asarray(uv_px, dtype=float)
    if uv.ndim != 3 or uv.shape[2] != 2:
        raise ValueError(f"uv_px must have shape (n_frames, n_cams, 2), got {uv.shape}")
    if uv.shape[1] > profile.n_cams:
        raise ValueError(f"uv_px has {uv.shape[1]} cameras but the profile {profile.n_cams}")
    return uv


def distort_px(profile: CameraProfile, uv_px: np.ndarray) -> np.ndarray:
    """Apply the lens distortion: ideal (pinhole) pixels ``(n, n_cams, 2)`` -> the pixels a
    camera with this profile records. NaN in gives NaN out."""
    uv = _check_uv(profile, uv_px)
    p = profile.subset(uv.shape[1])
    f, cx, cy = p.focal_px[None, :], p.cx_px[None, :], p.cy_px[None, :]
    x = (uv[..., 0] - cx) / f
    y = (uv[..., 1] - cy) / f
    xd, yd, *_ = _distort_norm(x, y, p.k[None, :, :])
    return np.stack([xd * f + cx, yd * f + cy], axis=-1)


def undistort_px(profile: CameraProfile, uv_px: np.ndarray) -> tuple[np.ndarray, int]:
    """Invert the lens distortion: recorded pixels ``(n, n_cams, 2)`` -> ideal pixels.

    Newton's method from the recorded point, all points at once, until the distorted
    estimate is within :data:`UNDISTORT_TOL` (normalised) of the recorded point. Returns
    ``(uv_undistorted, n_failed)``: points that do not converge in
    :data:`UNDISTORT_MAX_ITER` steps (beyond the fold of a strongly distorting model) are
    NaN and counted in ``n_failed``, as are solutions beyond a fold of the model (Jacobian
    determinant <= 0) or through the image centre (radial factor <= 0). NaN in gives NaN
    out (not counted)."""
    uv = _check_uv(profile, uv_px)
    p = profile.subset(uv.shape[1])
    f, cx, cy = p.focal_px[None, :], p.cx_px[None, :], p.cy_px[None, :]
    k = np.broadcast_to(p.k[None, :, :], uv.shape[:2] + (5,))
    xt = (uv[..., 0] - cx) / f
    yt = (uv[..., 1] - cy) / f
    finite = np.isfinite(xt) & np.isfinite(yt)
    x, y = np.where(finite, xt, 0.0), np.where(finite, yt, 0.0)
    xt0, yt0 = x.copy(), y.copy()
    done = ~finite
    for _ in range(UNDISTORT_MAX_ITER):
        xd, yd, jxx, jxy, jyy, _ = _distort_norm(x, y, k)
        fx, fy = xd - xt0, yd - yt0
        done = done | ((np.abs(fx) <= UNDISTORT_TOL) & (np.abs(fy) <= UNDISTORT_TOL))
        if done.all():
            break
        det = jxx * jyy - jxy * jxy
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (jyy * fx - jxy * fy) / det
            dy = (jxx * fy - jxy * fx) / det
        step = ~done & np.isfinite(dx) & np.isfinite(dy)
        x = np.where(step, x - dx, x)
        y = np.where(step, y - dy, y)
    xd, yd, jxx, jxy, jyy, rad = _distort_norm(x, y, k)
    ok = (np.abs(xd - xt0) <= UNDISTORT_TOL) & (np.abs(yd - yt0) <= UNDISTORT_TOL) & \
        (jxx * jyy - jxy * jxy > 0) & (rad > 0)  # beyond a fold, or mirrored: no inverse
    failed = finite & ~ok
    out = np.stack([x * f + cx, y * f + cy], axis=-1)
    out[~finite | failed] = np.nan
    return out, int(failed.sum())


def profile_issues(profile: CameraProfile) -> list[Issue]:
    """Profiles that cannot be the lens of a camera: the distortion cannot be inverted on
    more than half of the border of the image (an error: wrong coefficients or
    convention); a warning when it cannot be inverted on a smaller part of the border
    (strong wide-angle models fold near the corners; points tracked there are refused when
    undistorted)."""
    issues: list[Issue] = []
    s = np.linspace(0.0, 1.0, BORDER_SAMPLES)
    for j in range(profile.n_cams):
        w, h = float(profile.width_px[j]), float(profile.height_px[j])
        border = np.concatenate([np.column_stack([s * w, np.zeros_like(s)]),
                                 np.column_stack([s * w, np.full_like(s, h)]),
                                 np.column_stack([np.zeros_like(s), s * h]),
                                 np.column_stack([np.full_like(s, w), s * h])])
        one = CameraProfile(*(a[j:j + 1] for a in (profile.focal_px, profile.width_px,
                                                    profile.height_px, profile.cx_px,
                                                    profile.cy_px, profile.k)))
        _, n_bad = undistort_px(one, border[:, None, :])
        if 2 * n_bad > border.shape[0]:
            issues.append(Issue(f"row {j + 1}", f"camera {j + 1}: the distortion "
                                f"coefficients cannot be inverted at {n_bad} of "
                                f"{border.shape[0]} points on the border of the {w:g} x {h:g} "
                                "px image (the model folds the image over): wrong "
                                "coefficients or coefficient order (expected k1 k2 t1 t2 k3)?"))
        elif n_bad:
            issues.append(Issue(f"row {j + 1}", f"camera {j + 1}: the distortion "
                                f"coefficients cannot be inverted at {n_bad} of "
                                f"{border.shape[0]} points on the border of the {w:g} x {h:g} "
                                "px image (the model folds there); points tracked in that "
                                "region are refused", warning=True))
    return issues


_LAYOUT_HINTS = {
    10: "this looks like an Argus -camera-<n>-profile.txt (one camera, 5 significant "
        "digits); use the Wand's -clicker-profile.txt (12 columns, every camera)",
    13: "13 columns is Argus' CMei omnidirectional model; only the pinhole radial-"
        "tangential model (12 columns) is supported",
    17: "this looks like an Argus -sba-profile.txt; use the Wand's -clicker-profile.txt "
        "(12 columns: camera f width height cx cy aspect_ratio k1 k2 t1 t2 k3)",
}


def scan_profile(path: str | os.PathLike, n_cams: int | None = None
                 ) -> tuple[CameraProfile | None, list[Issue]]:
    """Like :func:`read_profile` but return ``(profile or None, issues)``."""
    p = Path(path)
    if not p.is_file():
        return None, [Issue("", f"camera profile file {not_regular(p) or 'not found'}")]
    try:
        size = p.stat().st_size
        if size > MAX_PROFILE_BYTES:
            return None, [Issue("", f"camera profile file is {size} bytes, more than "
                                f"{MAX_PROFILE_BYTES} (expected one short row per camera); "
                                "not read")]
        raw = p.read_bytes()
    except OSError as exc:
        return None, [Issue("", f"cannot read camera profile file "
                            f"({exc.strerror or type(exc).__name__})")]
    if b"\x00" in raw:
        return None, [Issue("", "binary content (NUL bytes); expected a text file")]
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return None, [Issue("", "camera profile file is not UTF-8 text")]
    lines = [(i, ln.split("#", 1)[0].strip()) for i, ln in enumerate(text.splitlines(), 1)]
    line_no = [i for i, ln in lines if ln != ""]  # "#" starts a comment, as np.loadtxt
    rows = [[c for c in _SPLIT.split(ln) if c != ""] for _, ln in lines if ln != ""]
    if not rows:
        return None, [Issue("", f"camera profile file is empty (expected one row of "
                            f"{N_COLUMNS} numbers per camera)")]
    issues: list[Issue] = []
    for i, r in zip(line_no, rows, strict=True):
        if len(r) != N_COLUMNS:
            hint = _LAYOUT_HINTS.get(len(r), f"expected {N_COLUMNS}: camera f width height "
                                     "cx cy aspect_ratio k1 k2 t1 t2 k3")
            issues.append(Issue(f"row {i}", f"{len(r)} numbers; {hint}"))
    if issues:
        return None, cap_issues(issues)
    if n_cams is not None and len(rows) != n_cams:
        return None, [Issue("", f"{len(rows)} camera row(s) but dataset.yaml "
                            f"instruments.cameras.count is {n_cams} (one row per camera)")]
    vals = np.empty((len(rows), N_COLUMNS))
    names = ("camera", "f", "width", "height", "cx", "cy", "aspect_ratio", "k1", "k2", "t1",
             "t2", "k3")
    for i, r in enumerate(rows):
        for j, cell in enumerate(r):
            v, why = parse_number(cell)
            loc = f"row {line_no[i]}, column {j + 1} ({names[j]})"
            if why:
                issues.append(Issue(loc, why))
            elif not np.isfinite(v):
                issues.append(Issue(loc, "value is not finite"))
            else:
                vals[i, j] = v
    if issues:
        return None, cap_issues(issues)
    for i in range(len(rows)):
        cam, f, w, h, cx, cy, ar = vals[i, :7]
        loc = f"row {line_no[i]}"
        if cam != i + 1:
            issues.append(Issue(f"{loc}, column 1 (camera)", f"camera number {cam:g}; rows "
                                "must be cameras 1, 2, ... in order"))
        for name, v in (("f", f), ("width", w), ("height", h)):
            if not v > 0:
                issues.append(Issue(loc, f"{name} is {v:g}; must be > 0 px"))
        if abs(ar - 1.0) > ASPECT_TOLERANCE:
            issues.append(Issue(f"{loc}, column 7 (aspect_ratio)", f"aspect ratio {ar:g}; "
                                "DLTdv8 and Argus ignore this column (one focal length), so "
                                "only 1 is accepted"))
    if issues:
        return None, cap_issues(issues)
    prof = CameraProfile(vals[:, 1].copy(), vals[:, 2].copy(), vals[:, 3].copy(),
                         vals[:, 4].copy(), vals[:, 5].copy(), vals[:, 7:12].copy())
    issues = profile_issues(prof)
    return (None if any(not i.warning for i in issues) else prof), issues


def read_profile(path: str | os.PathLike, n_cams: int | None = None) -> CameraProfile:
    """Read a camera profile file (layout in the module docstring). ``n_cams``: the
    dataset's camera count, which the number of rows must equal. Raises
    :class:`~threep_analysis.io.errors.DataError` naming the file, row and column."""
    prof, issues = scan_profile(path, n_cams)
    if prof is None:
        raise_issues(Path(path), [i for i in issues if not i.warning])
    return prof


# --- uncorrected distortion, seen in the DLT residuals ------------------------------------

DISTORTION_MIN_POINTS = 30
"""Reconstructed point-frames needed before the residual trend is judged."""
DISTORTION_MIN_RHO = 0.5
"""Rank correlation between residual and distance from the image centre above which the
residuals are said to grow with that distance."""
DISTORTION_MIN_RATIO = 2.0
"""... and the median residual of the outer third of the points must be this many times
that of the inner third ..."""
DISTORTION_MIN_RES_PX = 0.1
"""... and at least this large (px), above the noise of careful tracking. The threshold is
low on purpose: with two cameras the DLT system has one degree of freedom, and most of a
lens distortion goes into the 3-D points, not into the residual (a GoPro-class k1 = -0.2
over the middle half of the image gave 0.26 px outer-third residuals in the tests)."""


def principal_points(coefs: np.ndarray) -> np.ndarray:
    """The image point ``(u0, v0)`` (px) of each camera's optical axis, from its DLT
    coefficients: ``u0 = (L1 L9 + L2 L10 + L3 L11) / (L9^2 + L10^2 + L11^2)`` and the same
    with ``L5..L7`` for ``v0``. Returns ``(n_cams, 2)``."""
    c = np.asarray(coefs, dtype=float)
    d = c[8:11]
    n2 = (d * d).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.column_stack([(c[0:3] * d).sum(axis=0) / n2, (c[4:7] * d).sum(axis=0) / n2])


def distortion_trend(coefs: np.ndarray, uv_px: np.ndarray,
                     res_px: np.ndarray) -> tuple[float, float, float, float] | None:
    """Do the DLT residuals grow with distance from the image centre (the mark of lens
    distortion the calibration does not model)?

    ``uv_px`` ``(n, n_cams, 2)`` in the calibration's image coordinates, ``res_px`` ``(n,)``
    their reconstruction residuals. A point-frame's distance is the largest, over the
    cameras that saw it, of its distance from that camera's principal point
    (:func:`principal_points`) divided by the largest such distance of the camera. Returns
    ``(rank correlation, median residual inner third, outer third, n)`` when the trend is
    there (:data:`DISTORTION_MIN_RHO`, :data:`DISTORTION_MIN_RATIO`,
    :data:`DISTORTION_MIN_RES_PX`, :data:`DISTORTION_MIN_POINTS`), else None."""
    pp = principal_points(coefs)
    uv = np.asarray(uv_px, dtype=float)
    r = np.hypot(uv[..., 0] - pp[None, :, 0], uv[..., 1] - pp[None, :, 1])  # (n, n_cams)
    scale = np.nanmax(np.where(np.isfinite(r), r, np.nan), axis=0) if r.size else r
    if not np.all(np.isfinite(scale)) or not np.all(scale > 0):
        return None
    with np.errstate(invalid="ignore"):
        rad = np.nanmax(np.where(np.isfinite(r), r / scale[None, :], -np.inf), axis=1)
    res = np.asarray(res_px, dtype=float)
    keep = np.isfinite(res) & np.isfinite(rad)
    n = int(keep.sum())
    if n < DISTORTION_MIN_POINTS:
        return None
    rad, res = rad[keep], res[keep]
    rank_r = np.argsort(np.argsort(rad, kind="stable"), kind="stable").astype(float)
    rank_e = np.argsort(np.argsort(res, kind="stable"), kind="stable").astype(float)
    rho = float(np.corrcoef(rank_r, rank_e)[0, 1])
    order = np.argsort(rad, kind="stable")
    third = n // 3
    inner = float(np.median(res[order[:third]]))
    outer = float(np.median(res[order[-third:]]))
    if rho >= DISTORTION_MIN_RHO and outer >= DISTORTION_MIN_RES_PX and \
            outer >= DISTORTION_MIN_RATIO * inner:
        return rho, inner, outer, n
    return None
