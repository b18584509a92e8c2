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
from threep_analysis.io._table import (
    Issue,
    cap_issues,
    raise_issues,
    read_header,
    read_numeric,
    short,
)
from threep_analysis.io.errors import log_warning

if TYPE_CHECKING:
    from threep_analysis.io.dataset import Dataset

FORCE_COLUMNS = ("time_s", "force_mN", "stage_mm")
RATE_TOLERANCE = 0.01
"""Allowed relative deviation of the median sampling interval from ``1 / rate_hz``."""
GAP_FACTOR = 1.5
"""An interval longer than this many nominal intervals is a gap (dropped samples)."""
JITTER_TOLERANCE = 0.25
"""An interval within ``1 +- JITTER_TOLERANCE`` nominal intervals is regular; one outside
that (and not a gap) is an uneven step."""
MAX_GAP_INTERVALS = 3.5
"""Longest gap accepted with a warning, in nominal intervals (up to 2 dropped samples in a
row); a longer gap is refused."""
MAX_UNEVEN_FRACTION = 0.01
"""Dropped samples plus uneven steps accepted with a warning, as a fraction of the
samples; more are refused. The friction estimators use ``time_s`` itself (peak times,
drive-cycle windows by time, gaps excluded from the "quiet" windows), so an accepted
dropped sample does not shift the analysis."""
MAX_ABS_STAGE_MM = 1e5
"""Largest |stage_mm| a trace may hold (100 m; anything beyond is corrupt)."""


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
    1 % of ``1 / rate_hz``, dropped samples (interval > ``GAP_FACTOR`` nominal) and
    uneven steps (outside ``1 +- JITTER_TOLERANCE``): accepted with a warning issue
    (``Issue.warning``) when each gap is at most ``MAX_GAP_INTERVALS`` intervals and they
    total at most ``MAX_UNEVEN_FRACTION`` of the samples, refused beyond; no NaN force or
    stage, ``|stage_mm| <= MAX_ABS_STAGE_MM`` and ``|force_mN| <= rating_mN`` (first row
    and count named). Rows are spreadsheet rows (header = row 1).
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
            if c == "" and all(x == "" for x in cols[j:]):
                break  # trailing comma(s) on every line, as the track reader accepts
            issues.append(Issue(f"row 1, column {j + 1}", f"unknown column {short(c)!r} "
                                "(expected time_s, force_mN and, for claw_drag, stage_mm)"))
        elif cols.index(c) != j:
            issues.append(Issue(f"row 1, column {j + 1}", f"duplicate column {c!r}"))
    issues = cap_issues(issues)
    if issues:  # the header decides what the body may hold: do not parse the body
        return None, issues
    data, num_issues = read_numeric(p, cols)
    issues += num_issues
    if issues or data is None:
        return None, issues
    df = pd.DataFrame({c: data[:, cols.index(c)] for c in FORCE_COLUMNS if c in cols})
    n = len(df)
    if n < 2:
        issues.append(Issue("", f"{n} samples; a force trace needs at least 2"))
        return None, issues
    df, dup_issues = _drop_repeated_rows(df)
    issues += dup_issues
    n = len(df)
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
            else:
                issues += _step_issues(dt, nominal, n)
    for c in ("force_mN", "stage_mm"):
        if c in df and not df[c].notna().all():
            i, k = _first_and_count(df[c].isna().to_numpy())
            issues.append(Issue(f"row {i + 2}, column {c}", f"missing/NaN value ({k} row(s))"))
    if "stage_mm" in df:
        st = df["stage_mm"].to_numpy()
        far = np.abs(np.nan_to_num(st)) > MAX_ABS_STAGE_MM
        if far.any():
            i, k = _first_and_count(far)
            issues.append(Issue(f"row {i + 2}, column stage_mm", f"|stage| {abs(st[i]):.6g} mm "
                                f"is above {MAX_ABS_STAGE_MM:g} mm (corrupt value; {k} rows)"))
    if rating_mN is not None:
        f = df["force_mN"].to_numpy()
        over = np.abs(np.nan_to_num(f)) > rating_mN
        if over.any():
            i, k = _first_and_count(over)
            issues.append(Issue(f"row {i + 2}, column force_mN",
                                f"|force| {abs(f[i]):.6g} mN exceeds the sensor rating "
                                f"{rating_mN:g} mN (overload; {k} samples)"))
    errors = [i for i in issues if not i.warning]
    return (None if errors else df), issues


def _drop_repeated_rows(df: pd.DataFrame) -> tuple[pd.DataFrame, list[Issue]]:
    """Rows that repeat the previous row exactly (same time and same values: a DAQ that
    wrote a buffered sample twice) are dropped, with a warning, when they are at most
    :data:`MAX_UNEVEN_FRACTION` of the samples. More, or a repeated time with other values,
    are left for the time check to refuse (which of two samples is right cannot be told).
    The drop counts with the gaps: the row after a dropped repeat is one interval on."""
    t = df["time_s"].to_numpy()
    same_t = np.diff(t) == 0
    if not same_t.any():
        return df, []
    vals = df.to_numpy()
    same_row = same_t & np.all((vals[1:] == vals[:-1]) | (np.isnan(vals[1:]) & np.isnan(vals[:-1])),
                               axis=1)
    if not np.array_equal(same_row, same_t):
        return df, []  # a repeated time with different values: refused by the time check
    k = int(same_row.sum())
    if k > MAX_UNEVEN_FRACTION * len(df):
        return df, []  # too many: refused by the time check ("duplicated")
    i = int(np.flatnonzero(same_row)[0])
    keep = np.concatenate([[True], ~same_row])
    return df.loc[keep].reset_index(drop=True), [Issue(
        f"row {i + 3}, column time_s", f"{k} row(s) repeat the previous row exactly (same "
        f"time and values; first at "
        f"t = {t[i + 1]:.9g} s): dropped (at most {MAX_UNEVEN_FRACTION:.0%} of samples)",
        warning=True)]


def _step_issues(dt: np.ndarray, nominal: float, n: int) -> list[Issue]:
    """Gaps (dropped samples) and uneven steps of an increasing time column: one warning
    issue when few and short (see the module's limits), else one refusing issue."""
    r = dt / nominal
    gap = r > GAP_FACTOR
    uneven = ~gap & (np.abs(r - 1.0) > JITTER_TOLERANCE)
    if not gap.any() and not uneven.any():
        return []
    dropped = int(np.sum(np.maximum(np.rint(r[gap]) - 1.0, 1.0)))
    n_bad = dropped + int(uneven.sum())
    first = int(np.flatnonzero(gap | uneven)[0])
    longest = float(r[gap].max()) if gap.any() else 0.0
    what = []
    if gap.any():
        what.append(f"{int(gap.sum())} gap(s) in the time column, about {dropped} dropped "
                    f"sample(s), longest {longest:.3g} sampling intervals")
    if uneven.any():
        what.append(f"{int(uneven.sum())} uneven step(s) beyond +-{JITTER_TOLERANCE:.0%} of "
                    "the sampling interval")
    desc = "; ".join(what) + f" (first: a step of {dt[first]:.6g} s)"
    loc = f"row {first + 3}, column time_s"
    if longest > MAX_GAP_INTERVALS or n_bad > MAX_UNEVEN_FRACTION * n:
        return [Issue(loc, f"{desc}: more than the {MAX_UNEVEN_FRACTION:.0%} of samples or "
                      f"gaps longer than {MAX_GAP_INTERVALS:g} intervals the analysis accepts; "
                      "re-export the trace without dropped samples")]
    return [Issue(loc, f"{desc}: accepted (at most {MAX_UNEVEN_FRACTION:.0%} of samples, "
                  f"gaps up to {MAX_GAP_INTERVALS:g} intervals; the analysis uses time_s)",
                  warning=True)]


def read_force(path: str | os.PathLike, *, rate_hz: float | None = None,
               rating_mN: float | None = None, need_stage: bool = False) -> pd.DataFrame:
    """Read a force CSV, raising :class:`DataError` for any problem :func:`scan_force` finds."""
    df, issues = scan_force(path, rate_hz=rate_hz, rating_mN=rating_mN, need_stage=need_stage)
    if df is None:
        raise_issues(Path(path), [i for i in issues if not i.warning])
    _log_warnings(str(path), issues)
    return df


def _log_warnings(file: str, issues: list[Issue]) -> None:
    for i in issues:
        if i.warning:
            log_warning(f"{file}, {i.location}: {i.message}")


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
    if df is None:
        raise_issues(Path(row["file"]), [i for i in issues if not i.warning])
    _log_warnings(str(row["file"]), issues)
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
