"""Shared low-level CSV reading for the io readers: header row, numeric body, issues.

Rows are numbered as a spreadsheet shows them (header = row 1, first data row = row 2).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.io.errors import DataError

NA_VALUES = ["", "NaN", "nan", "NAN"]
"""Cells read as NaN: empty, NaN, nan, NAN."""


@dataclass(frozen=True)
class Issue:
    """One problem found in a file: ``location`` (e.g. ``row 5, column pt1_X``) and text."""

    location: str
    message: str


def raise_issues(path: Path, issues: list[Issue]) -> None:
    """Raise one DataError for ``issues`` of ``path`` (``.problems``: one line each)."""
    if not issues:
        issues = [Issue("", "unreadable or malformed file")]
    lines = [f"{path}, {i.location}: {i.message}" if i.location else f"{path}: {i.message}"
             for i in issues]
    raise DataError(lines[0] if len(lines) == 1 else f"{len(lines)} problems in {path}: "
                    + "; ".join(lines[:5]) + ("; ..." if len(lines) > 5 else ""), lines)


def read_header(path: Path) -> tuple[list[str] | None, list[Issue]]:
    """The stripped header cells of a CSV, or ``(None, issues)``."""
    if not path.is_file():
        return None, [Issue("", "file not found")]
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            first = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        return None, [Issue("", f"cannot read file ({exc})")]
    first = first.rstrip("\r\n")
    if first.strip() == "":
        return None, [Issue("row 1", "empty file or empty header row (expected a DLTdv header)")]
    cols = [c.strip().strip('"') for c in first.split(",")]
    return cols, []


def read_numeric(path: Path, cols: list[str]) -> tuple[np.ndarray | None, list[Issue]]:
    """Read the data rows of a one-header CSV as float; issues for non-numeric cells."""
    issues: list[Issue] = []
    try:
        df = pd.read_csv(
            path,
            header=None,
            skiprows=1,
            names=list(range(len(cols))),
            na_values=NA_VALUES,
            keep_default_na=False,
            skip_blank_lines=True,
            encoding="utf-8-sig",
            dtype=None,
            engine="c",
        )
    except pd.errors.EmptyDataError:
        return np.empty((0, len(cols))), []
    except (pd.errors.ParserError, ValueError) as exc:
        msg = str(exc)
        m = re.search(r"line (\d+), saw (\d+)", msg)
        if m:
            return None, [Issue(f"row {int(m.group(1))}",
                                f"{m.group(2)} cells but the header has {len(cols)} columns")]
        return None, [Issue("", f"cannot parse CSV ({msg.strip()})")]
    out = np.empty((len(df), len(cols)))
    for j in range(len(cols)):
        s = df[j]
        if pd.api.types.is_numeric_dtype(s) and not pd.api.types.is_bool_dtype(s):
            out[:, j] = s.to_numpy(dtype=float, na_value=np.nan)
            continue
        raw = s.astype(object)
        num = pd.to_numeric(raw, errors="coerce")
        bad = num.isna().to_numpy() & raw.notna().to_numpy()
        if bad.any():
            idx = np.flatnonzero(bad)
            first = int(idx[0])
            more = f" ({idx.size} such cells in this column)" if idx.size > 1 else ""
            issues.append(Issue(f"row {first + 2}, column {cols[j]}",
                                f"not a number: {str(raw.iloc[first])!r}{more}"))
        out[:, j] = num.to_numpy(dtype=float, na_value=np.nan)
    return (None if issues else out), issues


