"""Force-sensor traces: reading, checking and writing ``time_s,force_mN[,stage_mm]`` CSVs.

Used by the claw-friction experiments (``claw_drag`` with the stage position,
``claw_self_pull``). Positive force = claws resisting being dragged backward.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from threep_analysis.atomic import atomic_path
from threep_analysis.io._table import Issue, raise_issues, read_header, read_numeric

if TYPE_CHECKING:
    from threep_analysis.io.dataset import Dataset

FORCE_COLUMNS = ("time_s", "force_mN", "stage_mm")
RATE_TOLERANCE = 0.01
"""Allowed relative deviation of the median sampling interval from ``1 / rate_hz``."""
GAP_FACTOR = 1.5
"""An interval longer than this many nominal intervals is reported as dropped samples."""


def _first_and_count(mask: np.ndarray) -> tuple[int, int]:
    idx = np.flatnonzero(mask)
    return int(idx[0]), int(idx.size)


def scan_force(
    path: str | os.PathLike,
    *,
    rate_hz: float | None = None,
    rating_mN: float | None = None,
    need_stage: bool = False,
) -> tuple[pd.DataFrame | None, list[Issue]]:
    """Read and check a force trace; return ``(table or None, issues)`` (never raises).

    Checks: required columns (``time_s``, ``force_mN``, and ``stage_mm`` when
    ``need_stage``), no unknown columns, numeric cells, at least 2 samples, time finite
    and strictly increasing (first offending row named), median sampling interval within
    1 % of ``1 / rate_hz`` and no dropped samples (interval > 1.5 nominal), no NaN force
    or stage, and ``|force_mN| <= rating_mN`` (first row and count named). Rows are
    spreadsheet rows (header = row 1).
    """
    p = Path(path)
    cols, issues = read_header(p)
    if cols is None:
        return None, issues
    allowed = set(FORCE_COLUMNS)
    need = ["time_s", "force_mN"] + (["stage_mm"] if need_stage else [])
    for c in need:
        if c not in cols:
            issues.append(Issue("row 1", f"missing column {c!r} (a force trace has "
                                f"{', '.join(need)})"))
    for j, c in enumerate(cols):
        if c not in allowed:
            issues.append(Issue(f"row 1, column {j + 1}", f"unknown column {c!r} (expected "
                                "time_s, force_mN and, for claw_drag, stage_mm)"))
        elif cols.index(c) != j:
            issues.append(Issue(f"row 1, column {j + 1}", f"duplicate column {c!r}"))
    data, num_issues = read_numeric(p, cols)
    issues += num_issues
    if issues or data is None:
        return None, issues
    df = pd.DataFrame({c: data[:, cols.index(c)] for c in FORCE_COLUMNS if c in cols})
    n = len(df)
    if n < 2:
        issues.append(Issue("", f"{n} samples; a force trace needs at least 2"))
        return None, issues
    t = df["time_s"].to_numpy()
    if not np.all(np.isfinite(t)):
        i, k = _first_and_count(~np.isfinite(t))
        issues.append(Issue(f"row {i + 2}, column time_s", f"time is missing/NaN ({k} row(s))"))
    else:
        dt = np.diff(t)
        if np.any(dt <= 0):
            i, k = _first_and_count(dt <= 0)
            what = "duplicated" if dt[i] == 0 else "decreasing"
            issues.append(Issue(f"row {i + 3}, column time_s",
                                f"time not strictly increasing ({what}: {t[i + 1]:.9g} after "
                                f"{t[i]:.9g}; {k} such row(s))"))
        elif rate_hz is not None and np.isfinite(rate_hz) and rate_hz > 0:
            nominal = 1.0 / rate_hz
            med = float(np.median(dt))
            if abs(med / nominal - 1.0) > RATE_TOLERANCE:
                issues.append(Issue("column time_s",
                                    f"median sampling interval {med:.6g} s ({1 / med:.6g} Hz) "
                                    f"differs from rate_hz = {rate_hz:g} in trials.csv by more "
                                    f"than {RATE_TOLERANCE:.0%}"))
            elif np.any(dt > GAP_FACTOR * nominal):
                i, k = _first_and_count(dt > GAP_FACTOR * nominal)
                issues.append(Issue(f"row {i + 3}, column time_s",
                                    f"gap of {dt[i]:.6g} s in the time column (dropped samples; "
                                    f"{k} gaps longer than {GAP_FACTOR} sampling intervals)"))
    for c in ("force_mN", "stage_mm"):
        if c in df and not df[c].notna().all():
            i, k = _first_and_count(df[c].isna().to_numpy())
            issues.append(Issue(f"row {i + 2}, column {c}", f"missing/NaN value ({k} row(s))"))
    if rating_mN is not None:
        f = df["force_mN"].to_numpy()
        over = np.abs(np.nan_to_num(f)) > rating_mN
        if over.any():
            i, k = _first_and_count(over)
            issues.append(Issue(f"row {i + 2}, column force_mN",
                                f"|force| {abs(f[i]):.6g} mN exceeds the sensor rating "
                                f"{rating_mN:g} mN (overload; {k} samples)"))
    return (None if issues else df), issues


def read_force(path: str | os.PathLike, *, rate_hz: float | None = None,
               rating_mN: float | None = None, need_stage: bool = False) -> pd.DataFrame:
    """Read a force CSV, raising :class:`DataError` for any problem :func:`scan_force` finds."""
    df, issues = scan_force(path, rate_hz=rate_hz, rating_mN=rating_mN, need_stage=need_stage)
    if issues or df is None:
        raise_issues(Path(path), issues)
    return df


def load_force(ds: Dataset, trial_id: str) -> pd.DataFrame:
    """Force trace of one trial: columns ``time_s, force_mN`` and ``stage_mm`` if present.

    Checked against the trial's ``rate_hz`` and the sensor's ``rating_mN``; ``stage_mm``
    is required for ``claw_drag``. Raises :class:`DataError` naming the file and row.
    """
    row = ds.trial(trial_id)
    rating = ds.meta.get("instruments", {}).get("force_sensor", {}).get("rating_mN")
    path = ds.path_of(trial_id)
    df, issues = scan_force(path, rate_hz=float(row["rate_hz"]), rating_mN=rating,
                            need_stage=row["experiment"] == "claw_drag")
    if issues or df is None:
        raise_issues(Path(row["file"]), issues)
    return df


def write_force(path: str | os.PathLike, time_s: np.ndarray, force_mN: np.ndarray,
                stage_mm: np.ndarray | None = None) -> None:
    """Atomically write a force CSV (``%.9g``, ``NaN`` for missing, ``\\n`` line ends)."""
    cols = {"time_s": np.asarray(time_s, float), "force_mN": np.asarray(force_mN, float)}
    if stage_mm is not None:
        cols["stage_mm"] = np.asarray(stage_mm, float)
    if len({len(v) for v in cols.values()}) != 1:
        raise ValueError("time_s, force_mN and stage_mm must have the same length")
    with atomic_path(path) as tmp:
        pd.DataFrame(cols).to_csv(tmp, index=False, float_format="%.9g", na_rep="NaN",
                                  lineterminator="\n")
