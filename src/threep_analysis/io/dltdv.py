"""Readers and writers for DLTdv (Hedrick's DLTdv5/7/8) and Argus tracking exports.

Files, exactly as DLTdv writes them (one header row, one row per frame, ``NaN`` for
untracked frames):

- ``<prefix>xyzpts.csv``: ``pt1_X,pt1_Y,pt1_Z,pt2_X,...`` (mm) or DLTdv 8.4+ named
  ``body_X,body_Y,body_Z,...``.
- ``<prefix>xypts.csv``: ``pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X,...`` (px) or named
  ``body_cam1_U,body_cam1_V,...`` (``X``/``U`` = image x, ``Y``/``V`` = image y).
- ``<prefix>xyzres.csv``: ``pt1_dltres,...`` (px).

and as the Argus clicker (argus_gui, ``argus-click``: ``save_non_sparse``) writes them,
with the user's track names, which may contain spaces, and columns sorted by name:

- ``<prefix>-xypts.csv``: ``Track 1_cam_1_x,Track 1_cam_1_y,Track 1_cam_2_x,...``.
- ``<prefix>-xyzpts.csv``: ``Track 1_x,Track 1_y,Track 1_z,...``.
- ``<prefix>-xyzres.csv``: one column per track, named by the track alone (``Track 1``).

Reading: empty cells and ``NaN``/``nan`` are NaN; any other non-numeric cell is a
:class:`DataError` naming the file, the 1-based row as a spreadsheet shows it (header =
row 1) and the column. Writing: fixed ``%.6f`` for every value (1 nm for mm, 1e-6 px),
``NaN`` for missing, ``\\n`` line ends, atomic (temporary file then rename).

Low-level ``scan_*`` functions return ``(data, issues)`` instead of raising, so the
validator can report every problem of a file at once.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.atomic import atomic_path
from threep_analysis.io._table import (
    Issue,
    cap_issues,
    raise_issues,
    read_header,
    read_numeric,
    short,
)

MAX_CAMERAS = 16
"""Highest camera number a header may name when ``instruments.cameras.count`` is not
known (with a count, the count is the limit). Camera numbers start at 1."""
MAX_ABS_MM = 1e5
"""Largest |coordinate| (mm) a 3-D track may hold (100 m; anything beyond is corrupt)."""
MAX_ABS_PX = 1e5
"""Largest |pixel coordinate| or DLT residual (px) when the image size is not known."""
IMAGE_MARGIN = 1.0
"""With ``image_height_px`` known, image y may lie this many image heights outside the
image (``-margin h <= v <= (1 + margin) h``) before it is refused as absurd."""

FLOAT_FORMAT = "%.6f"
"""Format of every number written to a DLTdv file (mm, px)."""

_RE_XY = re.compile(r"^(?P<name>.+)_cam_?(?P<cam>\d+)_(?P<axis>[XYUVxyuv])$")
"""DLTdv ``<point>_cam<j>_X`` / ``_U`` and Argus ``<track>_cam_<j>_x``."""
_RE_XYZ = re.compile(r"^(?P<name>.+)_(?P<axis>[XYZxyz])$")
_RE_RES = re.compile(r"^(?P<name>.+)_dltres$")
_RE_NUMBERED = re.compile(r"^pt(\d+)$")


def _parse_header(cols: list[str], kind: str,
                  max_cameras: int | None = None) -> tuple[dict, list[Issue]]:
    """Map DLTdv header columns to ``{name: {...}}`` for ``kind`` in xyz, xy, res.

    Camera numbers are checked (1 .. ``max_cameras``, default :data:`MAX_CAMERAS`)
    before anything is allocated for them; two columns giving the same coordinate of the
    same point (``pt1_X`` and ``pt1_x``, ``pt1_cam1_X`` and ``pt1_cam1_U``) are refused."""
    cam_limit = MAX_CAMERAS if max_cameras is None else max_cameras
    issues: list[Issue] = []
    seen: dict[str, int] = {}
    for j, c in enumerate(cols):
        if c in seen:
            issues.append(Issue(f"row 1, column {j + 1}",
                                f"duplicate column name {short(c)!r}"))
        seen.setdefault(c, j)
    points: dict[str, dict] = {}
    res_names: list[str | None] = []
    if kind == "res":
        res_names, res_issues = _res_names(cols)
        if res_issues:
            return {}, res_issues

    def put(name: str, key, j: int, what: str) -> None:
        slot = points.setdefault(name, {})
        if key in slot:
            if cols[slot[key]] != cols[j]:  # identical names: reported as duplicates above
                issues.append(Issue(f"row 1, columns {slot[key] + 1} and {j + 1}",
                                    f"ambiguous header: {short(cols[slot[key]])!r} and "
                                    f"{short(cols[j])!r} both give {what} of point "
                                    f"{short(name)!r}; keep one"))
            return
        slot[key] = j

    for j, c in enumerate(cols):
        if c == "":
            if all(x == "" for x in cols[j:]):  # trailing comma(s) (spreadsheet export)
                break
            issues.append(Issue(f"row 1, column {j + 1}", "empty column name"))
            continue
        sc = short(c)
        if kind == "xyz":
            if _RE_XY.match(c):
                issues.append(Issue(f"row 1, column {sc}",
                                    "2-D camera column in a 3-D xyzpts file (expected "
                                    "<point>_X,<point>_Y,<point>_Z; is this an xypts file?)"))
                continue
            m = _RE_XYZ.match(c)
            if not m:
                issues.append(Issue(f"row 1, column {sc}", "unknown DLTdv column name (expected "
                                    "<point>_X, <point>_Y, <point>_Z, e.g. pt1_X)"))
                continue
            ax = "XYZ".index(m.group("axis").upper())
            put(m.group("name"), ax, j, f"coordinate {'XYZ'[ax]}")
        elif kind == "xy":
            m = _RE_XY.match(c)
            if not m:
                hint = ("; this looks like a 3-D xyzpts column" if _RE_XYZ.match(c) else "")
                issues.append(Issue(f"row 1, column {sc}", "unknown DLTdv column name (expected "
                                    "<point>_cam<j>_X/_Y or _U/_V, e.g. pt1_cam1_X, or "
                                    f"Argus' <track>_cam_<j>_x/_y){hint}"))
                continue
            ax = 0 if m.group("axis").upper() in "XU" else 1
            digits = m.group("cam")
            cam = int(digits) if len(digits) <= 6 else cam_limit + 1
            if cam < 1:
                issues.append(Issue(f"row 1, column {sc}", "camera numbers start at 1 (cam1, "
                                    "cam2, ...); cam0 is not a DLTdv camera"))
                continue
            if cam > cam_limit:
                num = digits if len(digits) <= 12 else digits[:12] + "..."
                why = (f"but dataset.yaml instruments.cameras.count is {cam_limit}"
                       if max_cameras is not None else f"is above {cam_limit}, the limit "
                       "when dataset.yaml gives no instruments.cameras.count")
                issues.append(Issue(f"row 1, column {sc}", f"camera number {num} {why}"))
                continue
            put(m.group("name"), (cam, ax), j, f"image {'xy'[ax]} in camera {cam}")
        else:
            name = res_names[j]
            if name is None:
                issues.append(Issue(f"row 1, column {sc}",
                                    "unknown DLTdv residual column (expected <point>_dltres)"))
                continue
            put(name, 0, j, "the residual")
    if kind == "xyz":
        for name, axes in points.items():
            missing = [f"{name}_{'XYZ'[a]}" for a in range(3) if a not in axes]
            if missing:
                issues.append(Issue("row 1", f"point {short(name)!r} lacks column(s) "
                                    + ", ".join(missing)))
    elif kind == "xy":
        n_cams_by_point: dict[str, int] = {}
        for name, keys in points.items():
            cams = sorted({k[0] for k in keys})
            n = max(cams)  # at most cam_limit: checked above
            bad = []
            for cam in range(1, n + 1):
                for ax, axn in ((0, "X"), (1, "Y")):
                    if (cam, ax) not in keys:
                        bad.append(f"{short(name)}_cam{cam}_{axn}")
            if bad:
                issues.append(Issue("row 1", f"point {short(name)!r} lacks column(s) "
                                    + ", ".join(bad)))
            n_cams_by_point[name] = n
        if len(set(n_cams_by_point.values())) > 1:
            desc = ", ".join(f"{short(k)}: {v}" for k, v in list(n_cams_by_point.items())[:10])
            issues.append(Issue("row 1", f"points have different numbers of cameras ({desc}); "
                                "every point must have the same cameras"))
    if not points and not issues:
        issues.append(Issue("row 1", "header names no points"))
    return points, cap_issues(issues)


def _res_names(cols: list[str]) -> tuple[list[str | None], list[Issue]]:
    """Point name of each residual column: DLTdv ``<point>_dltres`` or, when no column
    has that suffix, the Argus column named by the track alone (``Track 1``). A header
    mixing both is refused (a bare name among ``_dltres`` columns is a typo)."""
    filled = [c for c in cols if c != ""]
    n_dlt = sum(1 for c in filled if _RE_RES.match(c))
    if 0 < n_dlt < len(filled):
        bad = next(c for c in filled if not _RE_RES.match(c))
        return [], [Issue(f"row 1, column {short(bad)}", "unknown DLTdv residual column "
                          "(expected <point>_dltres, as the other columns; an Argus xyzres "
                          "file names every column by its track alone)")]
    if n_dlt:
        return [(m.group("name") if (m := _RE_RES.match(c)) else None) for c in cols], []
    return [c if c != "" else None for c in cols], []


def _range_issues(data: np.ndarray, cols: list[str], points: dict, kind: str,
                  image_height_px: list | None) -> list[Issue]:
    """Absurd values: |mm| > MAX_ABS_MM, |px| > MAX_ABS_PX, image y more than
    IMAGE_MARGIN heights outside a declared image, negative residuals."""
    issues: list[Issue] = []
    n_cols = data.shape[1]
    lo = np.full(n_cols, -np.inf)
    hi = np.full(n_cols, np.inf)
    unit = [""] * n_cols
    why = [""] * n_cols
    for keys in points.values():
        for key, j in keys.items():
            if kind == "xyz":
                lo[j], hi[j], unit[j], why[j] = (-MAX_ABS_MM, MAX_ABS_MM, "mm",
                                                 "not a plausible lab coordinate")
            elif kind == "res":
                lo[j], hi[j], unit[j], why[j] = 0.0, MAX_ABS_PX, "px", "a DLT residual is >= 0"
            else:
                cam, ax = key
                h = None
                if ax == 1 and isinstance(image_height_px, list) and \
                        len(image_height_px) >= cam and \
                        isinstance(image_height_px[cam - 1], int | float) and \
                        np.isfinite(image_height_px[cam - 1]) and image_height_px[cam - 1] > 0:
                    h = float(image_height_px[cam - 1])
                if h is not None:
                    lo[j], hi[j], unit[j], why[j] = (
                        -IMAGE_MARGIN * h, (1 + IMAGE_MARGIN) * h, "px",
                        f"far outside camera {cam}'s image of height {h:g} px")
                else:
                    lo[j], hi[j], unit[j], why[j] = (-MAX_ABS_PX, MAX_ABS_PX, "px",
                                                     "far outside any image")
    with np.errstate(invalid="ignore"):
        bad_cols = np.flatnonzero(((data < lo) | (data > hi)).any(axis=0)) if data.size else []
    for j in bad_cols:
        col = data[:, j]
        idx = np.flatnonzero((col < lo[j]) | (col > hi[j]))
        i = int(idx[0])
        issues.append(Issue(f"row {i + 2}, column {short(cols[j])}",
                            f"value {col[i]:.6g} {unit[j]} is outside [{lo[j]:g}, {hi[j]:g}] "
                            f"({why[j]}; {idx.size} such cell(s) in this column)"))
    return cap_issues(issues)


def _scan(path: str | os.PathLike, kind: str, max_cameras: int | None = None,
          image_height_px: list | None = None) -> tuple[dict[str, np.ndarray], list[Issue]]:
    p = Path(path)
    cols, issues = read_header(p)
    if cols is None:
        return {}, issues
    points, issues = _parse_header(cols, kind, max_cameras)
    if issues:  # the header decides what the body may hold: do not parse the body
        return {}, issues
    data, num_issues = read_numeric(p, cols)
    issues += num_issues
    if issues or data is None:
        return {}, issues
    issues = _range_issues(data, cols, points, kind, image_height_px)
    if issues:
        return {}, issues
    out: dict[str, np.ndarray] = {}
    for name, keys in points.items():
        if kind == "xyz":
            out[name] = data[:, [keys[0], keys[1], keys[2]]]
        elif kind == "xy":
            n = max(k[0] for k in keys)
            idx = np.array([[keys[(cam, 0)], keys[(cam, 1)]] for cam in range(1, n + 1)])
            out[name] = data[:, idx]
        else:
            out[name] = data[:, keys[0]]
    return out, issues


def scan_xyzpts(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], list[Issue]]:
    """Like :func:`read_xyzpts` but return ``(points, issues)`` instead of raising."""
    return _scan(path, "xyz")


def scan_xypts(path: str | os.PathLike, max_cameras: int | None = None,
               image_height_px: list | None = None
               ) -> tuple[dict[str, np.ndarray], list[Issue]]:
    """Like :func:`read_xypts` but return ``(points, issues)`` instead of raising."""
    return _scan(path, "xy", max_cameras, image_height_px)


def scan_xyzres(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], list[Issue]]:
    """Like :func:`read_xyzres` but return ``(residuals, issues)`` instead of raising."""
    return _scan(path, "res")


def read_xyzpts(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a DLTdv ``*xyzpts.csv``: ``{point name: (n_frames, 3) mm}`` in header order."""
    out, issues = scan_xyzpts(path)
    if issues:
        raise_issues(Path(path), issues)
    return out


def read_xypts(path: str | os.PathLike, max_cameras: int | None = None,
               image_height_px: list | None = None) -> dict[str, np.ndarray]:
    """Read a DLTdv or Argus ``*xypts.csv``: ``{point name: (n_frames, n_cams, 2) px}``.

    ``[..., 0]`` is image x (``_X``/``_U``/``_x``), ``[..., 1]`` image y
    (``_Y``/``_V``/``_y``), in the file's own origin convention (DLTdv and Argus:
    bottom-left). ``max_cameras`` (the dataset's
    camera count; default :data:`MAX_CAMERAS`) bounds the camera numbers of the header;
    ``image_height_px`` (per camera, if declared) bounds image y (:data:`IMAGE_MARGIN`).
    """
    out, issues = scan_xypts(path, max_cameras, image_height_px)
    if issues:
        raise_issues(Path(path), issues)
    return out


def read_xyzres(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a DLTdv ``*xyzres.csv``: ``{point name: (n_frames,) px}``."""
    out, issues = scan_xyzres(path)
    if issues:
        raise_issues(Path(path), issues)
    return out


def sibling(path: str | os.PathLike, kind: str) -> Path:
    """The sibling DLTdv file of ``kind`` (``xypts``, ``xyzpts``, ``xyzres``) with the
    same prefix, e.g. ``runAxyzpts.csv`` -> ``runAxypts.csv``. Existence is not checked."""
    p = Path(path)
    m = re.match(r"^(?P<prefix>.*?)(xyzpts|xypts|xyzres)\.csv$", p.name, flags=re.IGNORECASE)
    if not m:
        raise ValueError(f"{p.name} is not a DLTdv xypts/xyzpts/xyzres file name")
    return p.with_name(f"{m.group('prefix')}{kind}.csv")


def _check_names(points: dict, style: str) -> list[str]:
    names = list(points)
    if style == "numbered":
        want = [f"pt{i}" for i in range(1, len(names) + 1)]
        if names != want:
            raise ValueError(f"style 'numbered' needs keys {want} in order, got {names}")
    elif style == "named":
        for n in names:
            if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", str(n)) or re.search(r"_cam\d+$", n):
                raise ValueError(f"point name {n!r} is not a valid DLTdv identifier")
    else:
        raise ValueError(f"style must be 'numbered' or 'named', got {style!r}")
    if not names:
        raise ValueError("no points to write")
    return names


def _write_table(path: str | os.PathLike, header: list[str], columns: list[np.ndarray]) -> None:
    lens = {len(c) for c in columns}
    if len(lens) != 1:
        raise ValueError(f"all points must have the same number of frames, got {sorted(lens)}")
    df = pd.DataFrame(np.column_stack(columns) if columns else np.empty((0, 0)), columns=header)
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format=FLOAT_FORMAT, na_rep="NaN",
                  lineterminator="\n")


def write_xyzpts(path: str | os.PathLike, points: dict[str, np.ndarray],
                 style: str = "numbered") -> None:
    """Write a DLTdv ``*xyzpts.csv`` from ``{name: (n_frames, 3) mm}``.

    ``style="numbered"``: keys must be ``pt1, pt2, ...`` in order; ``"named"``: any
    identifiers (DLTdv 8.4+). Values as ``%.6f``, NaN as ``NaN``; atomic.
    """
    names = _check_names(points, style)
    header, cols = [], []
    for n in names:
        a = np.asarray(points[n], dtype=float)
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"point {n!r}: expected shape (n_frames, 3), got {a.shape}")
        for k, ax in enumerate("XYZ"):
            header.append(f"{n}_{ax}")
            cols.append(a[:, k])
    _write_table(path, header, cols)


def write_xypts(path: str | os.PathLike, points: dict[str, np.ndarray],
                style: str = "numbered") -> None:
    """Write a DLTdv ``*xypts.csv`` from ``{name: (n_frames, n_cams, 2) px}``.

    Numbered style writes ``pt1_cam1_X,pt1_cam1_Y,...``; named style writes DLTdv 8.4+
    ``<name>_cam1_U,<name>_cam1_V,...``. Values as ``%.6f``, NaN as ``NaN``; atomic.
    """
    names = _check_names(points, style)
    ax_names = ("X", "Y") if style == "numbered" else ("U", "V")
    header, cols = [], []
    n_cams_all = set()
    for n in names:
        a = np.asarray(points[n], dtype=float)
        if a.ndim != 3 or a.shape[2] != 2:
            raise ValueError(f"point {n!r}: expected shape (n_frames, n_cams, 2), got {a.shape}")
        n_cams_all.add(a.shape[1])
        for cam in range(a.shape[1]):
            for k in range(2):
                header.append(f"{n}_cam{cam + 1}_{ax_names[k]}")
                cols.append(a[:, cam, k])
    if len(n_cams_all) != 1:
        raise ValueError(f"all points must have the same number of cameras, got {n_cams_all}")
    _write_table(path, header, cols)


def write_xyzres(path: str | os.PathLike, res: dict[str, np.ndarray]) -> None:
    """Write a DLTdv ``*xyzres.csv`` from ``{name: (n_frames,) px}`` (``<name>_dltres``)."""
    names = list(res)
    style = "numbered" if all(_RE_NUMBERED.match(str(n)) for n in names) else "named"
    _check_names(res, style)
    cols = []
    for n in names:
        a = np.asarray(res[n], dtype=float)
        if a.ndim != 1:
            raise ValueError(f"point {n!r}: expected shape (n_frames,), got {a.shape}")
        cols.append(a)
    _write_table(path, [f"{n}_dltres" for n in names], cols)
