"""Readers and writers for DLTdv (Hedrick's DLTdv5/7/8) tracking exports.

Files, exactly as DLTdv writes them (one header row, one row per frame, ``NaN`` for
untracked frames):

- ``<prefix>xyzpts.csv``: ``pt1_X,pt1_Y,pt1_Z,pt2_X,...`` (mm) or DLTdv 8.4+ named
  ``body_X,body_Y,body_Z,...``.
- ``<prefix>xypts.csv``: ``pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X,...`` (px) or named
  ``body_cam1_U,body_cam1_V,...`` (``X``/``U`` = image x, ``Y``/``V`` = image y).
- ``<prefix>xyzres.csv``: ``pt1_dltres,...`` (px).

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
from threep_analysis.io._table import Issue, raise_issues, read_header, read_numeric

FLOAT_FORMAT = "%.6f"
"""Format of every number written to a DLTdv file (mm, px)."""

_RE_XY = re.compile(r"^(?P<name>.+)_cam(?P<cam>\d+)_(?P<axis>[XYUVxyuv])$")
_RE_XYZ = re.compile(r"^(?P<name>.+)_(?P<axis>[XYZxyz])$")
_RE_RES = re.compile(r"^(?P<name>.+)_dltres$")
_RE_NUMBERED = re.compile(r"^pt(\d+)$")


def _parse_header(cols: list[str], kind: str) -> tuple[dict, list[Issue]]:
    """Map DLTdv header columns to ``{name: {...}}`` for ``kind`` in xyz, xy, res."""
    issues: list[Issue] = []
    seen: dict[str, int] = {}
    for j, c in enumerate(cols):
        if c in seen:
            issues.append(Issue(f"row 1, column {j + 1}", f"duplicate column name {c!r}"))
        seen.setdefault(c, j)
    points: dict[str, dict] = {}
    for j, c in enumerate(cols):
        if c == "":
            if j == len(cols) - 1:  # a trailing comma on every line (spreadsheet export)
                continue
            issues.append(Issue(f"row 1, column {j + 1}", "empty column name"))
            continue
        if kind == "xyz":
            if _RE_XY.match(c):
                issues.append(Issue(f"row 1, column {c}",
                                    "2-D camera column in a 3-D xyzpts file (expected "
                                    "<point>_X,<point>_Y,<point>_Z; is this an xypts file?)"))
                continue
            m = _RE_XYZ.match(c)
            if not m:
                issues.append(Issue(f"row 1, column {c}", "unknown DLTdv column name (expected "
                                    "<point>_X, <point>_Y, <point>_Z, e.g. pt1_X)"))
                continue
            ax = "XYZ".index(m.group("axis").upper())
            points.setdefault(m.group("name"), {})[ax] = j
        elif kind == "xy":
            m = _RE_XY.match(c)
            if not m:
                hint = ("; this looks like a 3-D xyzpts column" if _RE_XYZ.match(c) else "")
                issues.append(Issue(f"row 1, column {c}", "unknown DLTdv column name (expected "
                                    f"<point>_cam<j>_X/_Y or _U/_V, e.g. pt1_cam1_X){hint}"))
                continue
            ax = 0 if m.group("axis").upper() in "XU" else 1
            cam = int(m.group("cam"))
            points.setdefault(m.group("name"), {})[(cam, ax)] = j
        else:
            m = _RE_RES.match(c)
            if not m:
                issues.append(Issue(f"row 1, column {c}",
                                    "unknown DLTdv residual column (expected <point>_dltres)"))
                continue
            points.setdefault(m.group("name"), {})[0] = j
    if kind == "xyz":
        for name, axes in points.items():
            missing = [f"{name}_{'XYZ'[a]}" for a in range(3) if a not in axes]
            if missing:
                issues.append(Issue("row 1", f"point {name!r} lacks column(s) "
                                    + ", ".join(missing)))
    elif kind == "xy":
        n_cams_by_point: dict[str, int] = {}
        for name, keys in points.items():
            cams = sorted({k[0] for k in keys})
            n = max(cams)
            bad = []
            for cam in range(1, n + 1):
                for ax, axn in ((0, "X"), (1, "Y")):
                    if (cam, ax) not in keys:
                        bad.append(f"{name}_cam{cam}_{axn}")
            if bad:
                issues.append(Issue("row 1", f"point {name!r} lacks column(s) " + ", ".join(bad)))
            n_cams_by_point[name] = n
        if len(set(n_cams_by_point.values())) > 1:
            desc = ", ".join(f"{k}: {v}" for k, v in n_cams_by_point.items())
            issues.append(Issue("row 1", f"points have different numbers of cameras ({desc}); "
                                "every point must have the same cameras"))
    if not points and not issues:
        issues.append(Issue("row 1", "header names no points"))
    return points, issues


def _scan(path: str | os.PathLike, kind: str) -> tuple[dict[str, np.ndarray], list[Issue]]:
    p = Path(path)
    cols, issues = read_header(p)
    if cols is None:
        return {}, issues
    points, issues = _parse_header(cols, kind)
    data, num_issues = read_numeric(p, cols)
    issues += num_issues
    if issues or data is None:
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


def scan_xypts(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], list[Issue]]:
    """Like :func:`read_xypts` but return ``(points, issues)`` instead of raising."""
    return _scan(path, "xy")


def scan_xyzres(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], list[Issue]]:
    """Like :func:`read_xyzres` but return ``(residuals, issues)`` instead of raising."""
    return _scan(path, "res")


def read_xyzpts(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a DLTdv ``*xyzpts.csv``: ``{point name: (n_frames, 3) mm}`` in header order."""
    out, issues = scan_xyzpts(path)
    if issues:
        raise_issues(Path(path), issues)
    return out


def read_xypts(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a DLTdv ``*xypts.csv``: ``{point name: (n_frames, n_cams, 2) px}``.

    ``[..., 0]`` is image x (``_X``/``_U``), ``[..., 1]`` image y (``_Y``/``_V``), in the
    file's own origin convention (DLTdv: bottom-left).
    """
    out, issues = scan_xypts(path)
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
