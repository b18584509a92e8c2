"""Camera frame-offset files of DLTdv and Argus (unsynchronised cameras).

Layouts, as the tools write them next to the xypts file (same prefix):

- DLTdv5/7/8 ``<prefix>offsets.csv``: header ``cam1_offset,cam2_offset,...``, one row per
  frame, ``%.6f``; rows where DLTdv recorded nothing are 0 (``DLTdv7.m``, export:
  ``tempData(isnan(tempData))=0``).
- Argus ``<prefix>-offsets.csv``: header ``camera_1,camera_2,...``, one row per frame
  (``argus-click``: ``save_non_sparse``, pandas' default float format, ``NaN``).

What an offset means (both tools): row ``r`` of the xypts file holds, for camera ``j``,
the point clicked on that camera's video frame ``r + offset_j`` -- the tools already put
every camera's points on one clock (DLTdv7.m stores ``uda.xypts(fr, ...)`` while camera
``axn`` shows frame ``round(fr + offset)``; the Argus clicker's ``data_index`` keeps its
arrays "in global-time space"). The rows are therefore used as they are stored, and the
offsets file is read to check that this holds (:func:`scan_offsets`): one column per
camera of the track, as many rows as the track, finite whole-frame values, and one value
per camera over the rows where that camera has a point. A camera whose offset changes
between its points was digitised under two synchronisations (no single clock fits all
its rows); a fractional offset is DLTdv8's sub-frame interpolation, which this pipeline
does not reproduce. Both are refused with the camera, the row and the values.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from threep_analysis.io._table import Issue, cap_issues, read_header, read_numeric, short

_RE_COL = re.compile(r"^(?:cam(?P<a>\d{1,3})_offset|camera_(?P<b>\d{1,3}))$", re.IGNORECASE)


def tracked_cameras(points: dict[str, np.ndarray]) -> np.ndarray:
    """``(n_frames, n_cams)`` bool: where each camera has a point (both image coordinates
    finite) of any point of an xypts file ``{name: (n_frames, n_cams, 2)}``."""
    first = next(iter(points.values()))
    out = np.zeros(first.shape[:2], dtype=bool)
    for a in points.values():
        out |= np.isfinite(a).all(axis=2)
    return out


def scan_offsets(path: Path, n_frames: int, n_cams: int,
                 tracked: np.ndarray | None = None) -> tuple[np.ndarray | None, list[Issue]]:
    """Check an offsets file against its track: ``(offset_frames (n_cams,), issues)``.

    ``tracked``: ``(n_frames, n_cams)`` bool, where each camera has a point
    (:func:`tracked_cameras`); None when only 3-D data exist, then the non-zero values of each
    camera are compared (DLTdv writes 0 where it recorded nothing). A camera with no
    recorded offset gets 0."""
    cols, issues = read_header(path)
    if cols is None:
        return None, issues
    while cols and cols[-1] == "":  # trailing comma(s)
        cols = cols[:-1]
    cams = []
    for j, c in enumerate(cols):
        m = _RE_COL.match(c)
        if not m:
            return None, [Issue(f"row 1, column {j + 1}", f"unknown offsets column "
                                f"{short(c)!r} (expected DLTdv's cam<j>_offset or Argus' "
                                "camera_<j>)")]
        cams.append(int(m.group("a") or m.group("b")))
    if cams != list(range(1, len(cams) + 1)):
        return None, [Issue("row 1", "offsets columns must be cameras 1, 2, ... in order "
                            f"(got {', '.join(map(str, cams[:10]))})")]
    if len(cams) != n_cams:
        return None, [Issue("row 1", f"{len(cams)} camera column(s) but the track has "
                            f"{n_cams} camera(s)")]
    data, issues = read_numeric(path, cols)
    if issues or data is None:
        return None, issues
    if data.shape[0] != n_frames:
        return None, [Issue("", f"{data.shape[0]} rows but the track has {n_frames} frames "
                            "(one offsets row per frame)")]
    out = np.zeros(n_cams)
    issues = []
    for j in range(n_cams):
        col = data[:, j]
        if tracked is not None:
            rows = np.flatnonzero(tracked[:, j] & np.isfinite(col))
        else:
            rows = np.flatnonzero(np.isfinite(col) & (col != 0))
        if rows.size == 0:
            continue
        vals = col[rows]
        frac = np.flatnonzero(vals != np.round(vals))
        if frac.size:
            r = int(rows[frac[0]])
            issues.append(Issue(f"row {r + 2}, column {cols[j]}", f"camera {j + 1} offset "
                                f"{vals[frac[0]]:g} is not a whole number of frames (DLTdv8 "
                                "sub-frame interpolation is not reproduced here); re-export "
                                "with whole-frame offsets"))
            continue
        change = np.flatnonzero(vals != vals[0])
        if change.size:
            r = int(rows[change[0]])
            issues.append(Issue(f"row {r + 2}, column {cols[j]}", f"camera {j + 1} offset "
                                f"changes from {vals[0]:g} (row {int(rows[0]) + 2}) to "
                                f"{vals[change[0]]:g}: its points were digitised under two "
                                "synchronisations, so no single clock fits its rows; "
                                "re-digitise with one offset per camera"))
            continue
        out[j] = vals[0]
    if issues:
        return None, cap_issues(issues)
    return out, []
