"""DLT calibration: DLTdv coefficient files, projection and 3-D reconstruction.

The 11-parameter direct linear transformation (Abdel-Aziz & Karara 1971) as used by
Hedrick's DLTdv and easyWand. Camera ``j`` with coefficients ``L1..L11`` maps a lab point
``(x, y, z)`` in mm to the image point (px)::

    u = (L1 x + L2 y + L3 z + L4) / (L9 x + L10 y + L11 z + 1)
    v = (L5 x + L6 y + L7 z + L8) / (L9 x + L10 y + L11 z + 1)

Coefficient arrays are ``(11, n_cams)`` (one column per camera, DLTdv's layout). Image
coordinates follow DLTdv's convention (origin bottom-left, v up) unless the caller has
already converted them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numba import njit

from threep_analysis.atomic import atomic_path
from threep_analysis.io._table import (
    Dialect,
    Issue,
    cap_issues,
    decimal_mark,
    decode_text,
    not_regular,
    parse_number,
    point_decimal,
    raise_issues,
    sniff_separator,
)

N_COEFS = 11


MAX_COEF_BYTES = 65536
"""A DLT coefficient file larger than this (bytes) is refused before it is read."""
MIN_ROW_SINE = 1e-6
"""A camera whose image-x and image-y coefficient rows (L1-L3, L5-L7) are closer to
parallel than this sine (or zero) gives one equation, not two: refused as degenerate."""
MIN_SYSTEM_CONDITION = 1e-6
"""Smallest allowed ratio of singular values of the (row-normalised) reconstruction
system at the lab origin, all cameras together; below it the calibration cannot
reconstruct a point (identical or collinear cameras)."""


def coef_issues(coefs: np.ndarray) -> list[Issue]:
    """Degenerate calibrations, checked once when the file is read: a camera whose
    coefficients are all zero or whose L1-L3 / L5-L7 rows are (nearly) parallel, and a
    rig whose reconstruction system at the lab origin is singular."""
    issues: list[Issue] = []
    c = np.asarray(coefs, dtype=float)
    for j in range(c.shape[1]):
        if not np.any(c[:, j]):
            issues.append(Issue(f"column {j + 1}", f"camera {j + 1}: all 11 DLT coefficients "
                                "are zero (an empty or failed calibration)"))
            continue
        r1, r2 = c[0:3, j], c[4:7, j]
        n1, n2 = float(np.linalg.norm(r1)), float(np.linalg.norm(r2))
        if n1 == 0.0 or n2 == 0.0 or \
                float(np.linalg.norm(np.cross(r1 / n1, r2 / n2))) < MIN_ROW_SINE:
            issues.append(Issue(f"column {j + 1}", f"camera {j + 1}: degenerate DLT "
                                "coefficients (L1-L3 and L5-L7 are zero or parallel, so the "
                                "camera's image x and y carry the same information); the 3-D "
                                "reconstruction would be singular: recalibrate"))
    if issues or c.shape[1] < 2:
        return issues
    rows = []
    for j in range(c.shape[1]):  # the lab origin seen by camera j at (u, v) = (L4, L8)
        for s, lo in ((c[3, j], 0), (c[7, j], 4)):
            rows.append([s * c[8, j] - c[lo, j], s * c[9, j] - c[lo + 1, j],
                         s * c[10, j] - c[lo + 2, j]])
    a = np.asarray(rows)
    norms = np.linalg.norm(a, axis=1)
    a = a[norms > 0] / norms[norms > 0, None]
    sv = np.linalg.svd(a, compute_uv=False) if a.shape[0] >= 3 else np.zeros(1)
    if sv.size < 3 or not sv[0] > 0 or sv[-1] / sv[0] < MIN_SYSTEM_CONDITION:
        issues.append(Issue("", f"the {c.shape[1]} cameras together cannot reconstruct a "
                            "point (singular DLT system at the lab origin: identical or "
                            "collinear cameras?); recalibrate"))
    return issues


def _coef_rows(text: str) -> tuple[list[list[str]], str]:
    """Non-empty lines split into cells at the file's separator (``,``, or ``;``/tab of
    a spreadsheet export: ``_table.sniff_separator``), without a trailing empty cell on
    every line (a trailing comma, as the track reader accepts)."""
    lines = [ln.rstrip("\r") for ln in text.replace("\r\n", "\n").replace("\r", "\n")
             .split("\n") if ln.strip() != ""]
    sep = sniff_separator(lines)
    rows = [ln.split(sep) for ln in lines]
    while rows and all(len(r) > 1 and r[-1].strip() == "" for r in rows):
        rows = [r[:-1] for r in rows]
    return rows, sep


def _split_decimals(rows: list[list[str]], sep: str) -> bool:
    """A ','-separated file that looks like decimal-comma numbers cut in two: no '.'
    anywhere, and most unsigned digit-only cells (the fractional parts) have 3 digits
    or more (coefficients are never short integers)."""
    if sep != "," or not rows or any("." in c for r in rows for c in r):
        return False
    frac = [len(c.strip()) for r in rows for c in r[1:] if c.strip().isdigit()]
    return bool(frac) and float(np.median(frac)) >= 3


def scan_coefs(path: str | os.PathLike) -> tuple[np.ndarray | None, list[Issue]]:
    """Like :func:`read_coefs` but return ``(coefs or None, issues)`` instead of raising."""
    p = Path(path)
    if not p.is_file():
        return None, [Issue("", f"DLT coefficient file {not_regular(p) or 'not found'}")]
    try:
        size = p.stat().st_size
        if size > MAX_COEF_BYTES:
            return None, [Issue("", f"DLT coefficient file is {size} bytes, more than "
                                f"{MAX_COEF_BYTES} (expected 11 short rows); not read")]
        raw = p.read_bytes()
    except OSError as exc:
        return None, [Issue("", f"cannot read DLT coefficient file "
                            f"({exc.strerror or type(exc).__name__})")]
    text, _, why = decode_text(raw, "the DLT coefficient file")
    if text is None:
        return None, [why or Issue("", "binary content (NUL bytes); expected a text CSV")]
    rows, sep = _coef_rows(text)
    mark = decimal_mark([c for r in rows for c in r], Dialect(sep=sep))
    # a decimal comma (only with ';' or tab separators) is read as a point; a '.' in
    # such a file is refused (point_decimal)
    cells = [[point_decimal(c, mark) for c in r] for r in rows]
    if cells and all(parse_number(x)[1] is not None for x, _ in cells[0]):
        rows, cells = rows[1:], cells[1:]  # a header row (e.g. cam1,cam2), as tracks have
    if not rows:
        return None, [Issue("", "DLT coefficient file is empty (expected 11 rows, one column "
                            "per camera)")]
    n_cols = len(rows[0])
    issues: list[Issue] = []
    for i, r in enumerate(rows, start=1):
        if len(r) != n_cols:
            issues.append(Issue(f"row {i}", f"{len(r)} columns, expected {n_cols} (one per "
                                "camera, as in row 1)"))
    if _split_decimals(rows, sep):
        issues.append(Issue("", "no coefficient has a decimal point: decimal commas in a "
                            "','-separated file cannot be told from the separators (a "
                            "spreadsheet export?); save with '.' decimals or ';' separators"))
    if len(rows) != N_COEFS:
        issues.append(Issue("", f"{len(rows)} rows, expected {N_COEFS} DLT coefficients "
                            "(11 rows, one column per camera, optional header row)"))
    if issues:
        return None, cap_issues(issues)
    out = np.empty((N_COEFS, n_cols))
    for i, r in enumerate(cells):
        for j, (cell, why) in enumerate(r):
            v = None
            if why is None:
                v, why = parse_number(cell)
                if why and cell != rows[i][j]:  # name the cell as the file writes it
                    why = parse_number(rows[i][j])[1]
            if why:
                issues.append(Issue(f"row {i + 1}, column {j + 1}", why))
            elif not np.isfinite(v):
                issues.append(Issue(f"row {i + 1}, column {j + 1}", "coefficient is not finite"))
            else:
                out[i, j] = v
    if issues:
        return None, cap_issues(issues)
    issues = coef_issues(out)
    return (None if issues else out), issues


def read_coefs(path: str | os.PathLike) -> np.ndarray:
    """Read a DLTdv ``*DLTcoefs.csv`` file.

    Format: 11 rows, one comma-separated column per camera (an optional header row and a
    trailing comma on every line are accepted). Degenerate calibrations are refused
    (:func:`coef_issues`).
    Returns an ``(11, n_cams)`` float array. Raises :class:`DataError` naming the file and
    the (1-based) row/column when the file is missing, empty, ragged, non-numeric or
    not 11 rows.
    """
    coefs, issues = scan_coefs(path)
    if issues or coefs is None:
        raise_issues(Path(path), issues)
    return coefs


def write_coefs(path: str | os.PathLike, coefs: np.ndarray) -> None:
    """Atomically write ``(11, n_cams)`` coefficients in DLTdv's layout (``%.10g``)."""
    c = np.asarray(coefs, dtype=float)
    if c.ndim == 1:
        c = c[:, None]
    if c.shape[0] != N_COEFS:
        raise ValueError(f"coefs must have shape (11, n_cams), got {c.shape}")
    text = "".join(",".join(f"{x:.10g}" for x in row) + "\n" for row in c)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _check_coefs(coefs: np.ndarray) -> np.ndarray:
    c = np.asarray(coefs, dtype=float)
    if c.ndim == 1:
        c = c[:, None]
    if c.ndim != 2 or c.shape[0] != N_COEFS:
        raise ValueError(f"coefs must have shape (11, n_cams), got {np.shape(coefs)}")
    return c


def project(coefs: np.ndarray, xyz_mm: np.ndarray) -> np.ndarray:
    """Project lab points (mm) into every camera (px).

    ``coefs`` (11, n_cams), ``xyz_mm`` (n, 3) -> ``uv_px`` (n, n_cams, 2). NaN in gives
    NaN out. Vectorized over points and cameras.
    """
    c = _check_coefs(coefs)
    xyz = np.asarray(xyz_mm, dtype=float)
    if xyz.ndim == 1:
        xyz = xyz[None, :]
    if xyz.shape[-1] != 3:
        raise ValueError(f"xyz_mm must have shape (n, 3), got {np.shape(xyz_mm)}")
    den = xyz @ c[8:11] + 1.0  # (n, n_cams)
    u = (xyz @ c[0:3] + c[3]) / den
    v = (xyz @ c[4:7] + c[7]) / den
    return np.stack([u, v], axis=-1)


def reconstruct(coefs: np.ndarray, uv_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reconstruct 3-D lab points (mm) from image points in two or more cameras.

    ``coefs`` (11, n_cams); ``uv_px`` (n_frames, n_cams, 2) in DLTdv image coordinates,
    NaN where a camera did not see the point. A camera is used in a frame when both its u
    and v are finite.

    Per frame this is DLTdv's ``dlt_reconstruct``: the linear least-squares solution of the
    ``2 n_used x 3`` system ``(u L9 - L1) x + (u L10 - L2) y + (u L11 - L3) z = L4 - u`` (and
    the same for v with ``L5..L8``), solved through the 3x3 normal equations in closed
    form (adjugate / determinant; mathematically the same least-squares solution). Frames
    whose cameras are degenerate (singular system) are NaN.

    The residual ``res_px`` is DLTdv8's ``dltres``, the "real" reprojection RMSE of
    ``dlt_reconstruct_v2``/``rrmse`` (Hedrick, DLTdv8): ``sqrt(sum over used cameras of
    (u_reproj - u)^2 + (v_reproj - v)^2) / (2 n_used - 3))`` in px. (The older DLTdv5/7
    ``dlt_reconstruct`` reported the algebraic residual, which is the same quantity scaled
    by each camera's projective denominator.) With exactly two cameras the dof is 1.

    Compiled with numba (one pass per frame, no temporaries); the same arithmetic as
    :func:`reconstruct_reference`, the numpy implementation the tests compare it with.

    Returns ``(xyz_mm (n, 3), res_px (n,))``; both NaN where fewer than two cameras saw the
    point.
    """
    c = _check_coefs(coefs)
    uv = np.asarray(uv_px, dtype=float)
    if uv.ndim != 3 or uv.shape[2] != 2:
        raise ValueError(f"uv_px must have shape (n_frames, n_cams, 2), got {np.shape(uv_px)}")
    if uv.shape[1] != c.shape[1]:
        raise ValueError(f"uv_px has {uv.shape[1]} cameras but coefs has {c.shape[1]}")
    return _reconstruct_kernel(np.ascontiguousarray(c), np.ascontiguousarray(uv))


@njit(cache=True)
def _reconstruct_kernel(c, uv):  # pragma: no cover - compiled
    """Per-frame normal equations, closed-form 3x3 solve and reprojection RMSE."""
    n = uv.shape[0]
    n_cams = uv.shape[1]
    xyz = np.empty((n, 3))
    res = np.empty(n)
    for i in range(n):
        m00 = 0.0
        m01 = 0.0
        m02 = 0.0
        m11 = 0.0
        m12 = 0.0
        m22 = 0.0
        r0 = 0.0
        r1 = 0.0
        r2 = 0.0
        n_used = 0
        for j in range(n_cams):
            uu = uv[i, j, 0]
            vv = uv[i, j, 1]
            if not (np.isfinite(uu) and np.isfinite(vv)):
                continue
            n_used += 1
            for k in range(2):
                lo = 4 * k
                off = 3 + 4 * k
                s = uu if k == 0 else vv
                a0 = s * c[8, j] - c[lo, j]
                a1 = s * c[9, j] - c[lo + 1, j]
                a2 = s * c[10, j] - c[lo + 2, j]
                b = c[off, j] - s
                m00 += a0 * a0
                m01 += a0 * a1
                m02 += a0 * a2
                m11 += a1 * a1
                m12 += a1 * a2
                m22 += a2 * a2
                r0 += a0 * b
                r1 += a1 * b
                r2 += a2 * b
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        c11 = m00 * m22 - m02 * m02
        c12 = m01 * m02 - m00 * m12
        c22 = m00 * m11 - m01 * m01
        det = m00 * c00 + m01 * c01 + m02 * c02
        scale = (m00 + m11 + m22) ** 3
        if n_used < 2 or not (abs(det) > 1e-14 * scale):
            xyz[i, 0] = np.nan
            xyz[i, 1] = np.nan
            xyz[i, 2] = np.nan
            res[i] = np.nan
            continue
        inv_det = 1.0 / det
        x = (c00 * r0 + c01 * r1 + c02 * r2) * inv_det
        y = (c01 * r0 + c11 * r1 + c12 * r2) * inv_det
        z = (c02 * r0 + c12 * r1 + c22 * r2) * inv_det
        xyz[i, 0] = x
        xyz[i, 1] = y
        xyz[i, 2] = z
        d2 = 0.0
        for j in range(n_cams):
            uu = uv[i, j, 0]
            vv = uv[i, j, 1]
            if not (np.isfinite(uu) and np.isfinite(vv)):
                continue
            den = x * c[8, j] + y * c[9, j] + z * c[10, j] + 1.0
            if den == 0.0:  # the point on the camera's focal plane: no reprojection
                d2 = np.nan
                break
            du = (x * c[0, j] + y * c[1, j] + z * c[2, j] + c[3, j]) / den - uu
            dv = (x * c[4, j] + y * c[5, j] + z * c[6, j] + c[7, j]) / den - vv
            d2 += du * du + dv * dv
        res[i] = np.sqrt(d2 / (2.0 * n_used - 3.0))
    return xyz, res


def reconstruct_reference(coefs: np.ndarray, uv_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference (numpy) implementation of :func:`reconstruct`; same inputs and outputs.

    Kept for tests of the compiled kernel (same arithmetic, frames vectorised).

    ``coefs`` (11, n_cams); ``uv_px`` (n_frames, n_cams, 2) in DLTdv image coordinates,
    NaN where a camera did not see the point. A camera is used in a frame when both its u
    and v are finite.

    Per frame this is DLTdv's ``dlt_reconstruct``: the linear least-squares solution of the
    ``2 n_used x 3`` system ``(u L9 - L1) x + (u L10 - L2) y + (u L11 - L3) z = L4 - u`` (and
    the same for v with ``L5..L8``). It is solved here for all frames at once through the
    batched 3x3 normal equations (mathematically the same least-squares solution; absent
    cameras contribute zero rows; the 3x3 systems are solved in closed form). Frames
    whose cameras are degenerate (singular system) are NaN.

    The residual ``res_px`` is DLTdv8's ``dltres``, the "real" reprojection RMSE of
    ``dlt_reconstruct_v2``/``rrmse`` (Hedrick, DLTdv8): ``sqrt(sum over used cameras of
    (u_reproj - u)^2 + (v_reproj - v)^2) / (2 n_used - 3))`` in px. (The older DLTdv5/7
    ``dlt_reconstruct`` reported the algebraic residual, which is the same quantity scaled
    by each camera's projective denominator.) With exactly two cameras the dof is 1.

    Returns ``(xyz_mm (n, 3), res_px (n,))``; both NaN where fewer than two cameras saw the
    point.
    """
    c = _check_coefs(coefs)
    uv = np.asarray(uv_px, dtype=float)
    if uv.ndim != 3 or uv.shape[2] != 2:
        raise ValueError(f"uv_px must have shape (n_frames, n_cams, 2), got {np.shape(uv_px)}")
    n, n_cams, _ = uv.shape
    if n_cams != c.shape[1]:
        raise ValueError(f"uv_px has {n_cams} cameras but coefs has {c.shape[1]}")
    present = np.isfinite(uv).all(axis=2)  # (n, n_cams)
    n_used = present.sum(axis=1)
    # 6 unique entries of the symmetric normal matrix A^T A and the 3 of A^T b, per frame
    m00 = np.zeros(n)
    m01, m02, m11, m12, m22 = (np.zeros(n) for _ in range(5))
    r0, r1, r2 = (np.zeros(n) for _ in range(3))
    for j in range(n_cams):  # loop over cameras only; frames are vectorized
        m = present[:, j]
        for k, (lo, off) in enumerate(((0, 3), (4, 7))):
            s = np.where(m, uv[:, j, k], 0.0)
            w = m.astype(float)
            a0 = (s * c[8, j] - c[lo, j]) * w
            a1 = (s * c[9, j] - c[lo + 1, j]) * w
            a2 = (s * c[10, j] - c[lo + 2, j]) * w
            b = (c[off, j] - s) * w
            m00 += a0 * a0
            m01 += a0 * a1
            m02 += a0 * a2
            m11 += a1 * a1
            m12 += a1 * a2
            m22 += a2 * a2
            r0 += a0 * b
            r1 += a1 * b
            r2 += a2 * b
    # closed-form solve of the symmetric 3x3 systems (adjugate / determinant)
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    det = m00 * c00 + m01 * c01 + m02 * c02
    scale = (m00 + m11 + m22) ** 3
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = (n_used >= 2) & (np.abs(det) > 1e-14 * scale)
        inv_det = np.where(ok, 1.0 / np.where(ok, det, 1.0), np.nan)
        xyz = np.column_stack([
            (c00 * r0 + c01 * r1 + c02 * r2) * inv_det,
            (c01 * r0 + c11 * r1 + c12 * r2) * inv_det,
            (c02 * r0 + c12 * r1 + c22 * r2) * inv_det,
        ])
    res = np.full(n, np.nan)
    if ok.any():
        reproj = project(c, xyz[ok])  # (n_ok, n_cams, 2)
        d2 = np.where(present[ok][:, :, None], (reproj - uv[ok]) ** 2, 0.0).sum(axis=(1, 2))
        res[ok] = np.sqrt(d2 / (2.0 * n_used[ok] - 3.0))
    return xyz, res


def dlt_from_pinhole(
    focal_px: float,
    cx_px: float,
    cy_px: float,
    R: np.ndarray,
    t_mm: np.ndarray,
) -> np.ndarray:
    """The 11 DLT coefficients of an ideal, distortion-free pinhole camera.

    The camera frame point is ``X_c = R @ X + t_mm`` (lab ``X`` in mm, ``R`` a 3x3 rotation
    lab -> camera, ``t_mm`` the lab origin in camera coordinates, ``X_c[2] > 0`` in front
    of the camera). The image point is ``u = focal_px X_c[0]/X_c[2] + cx_px``,
    ``v = focal_px X_c[1]/X_c[2] + cy_px``; choose ``R`` so the camera's +y axis points up
    in the image to obtain DLTdv's bottom-left-origin convention. The 3x4 matrix
    ``K [R | t]`` is normalised so that its (3, 4) entry (``L12``) is 1, which requires
    ``t_mm[2] != 0``. Returns an ``(11,)`` array ``L1..L11``.
    """
    r = np.asarray(R, dtype=float).reshape(3, 3)
    t = np.asarray(t_mm, dtype=float).reshape(3)
    if abs(t[2]) < 1e-12:
        raise ValueError("t_mm[2] must be non-zero (lab origin on the camera's focal plane)")
    k = np.array([[focal_px, 0.0, cx_px], [0.0, focal_px, cy_px], [0.0, 0.0, 1.0]])
    p = k @ np.column_stack([r, t])
    p = p / p[2, 3]
    return np.concatenate([p[0], p[1], p[2, :3]])


def dlt_look_at(position_mm, target_mm, focal_px: float, cx_px: float,
                cy_px: float) -> np.ndarray:
    """DLT coefficients (11,) of an ideal pinhole camera at ``position_mm`` (mm) looking at
    ``target_mm``. Image x is the camera's right, image y its up (DLTdv's bottom-left
    origin); lab z is up (the camera's up is lab y when it looks straight down)."""
    pos = np.asarray(position_mm, dtype=float)
    fwd = np.asarray(target_mm, dtype=float) - pos
    fwd /= np.linalg.norm(fwd)
    up0 = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    right = np.cross(fwd, up0)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    r = np.vstack([right, up, fwd])
    return dlt_from_pinhole(focal_px, cx_px, cy_px, r, -r @ pos)
