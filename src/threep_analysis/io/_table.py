"""Shared low-level CSV reading for the io readers: header row, numeric body, issues.

Rows are numbered as a spreadsheet shows them (header = row 1, first data row = row 2).

The numeric body is read by a compiled byte parser first (:func:`parse_plain_csv`): it
accepts only the plain layout our writers and DLTdv produce (comma-separated decimal
numbers, ``NaN`` spellings, ``\\n`` or ``\\r\\n`` line ends) and only numbers it can
convert exactly (see there), and gives up on anything else. Then the careful pandas
reader runs instead and produces the values or the row/column-named problems, so
behaviour and messages do not depend on which path ran; on files both accept, the
values are bit-identical (tested).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit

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
    """Read the data rows of a one-header CSV as float; issues for non-numeric cells.

    The compiled parser (:func:`parse_plain_csv`) handles plain files; anything it does
    not accept goes through the careful pandas reader (:func:`read_numeric_careful`)."""
    buf = _read_padded(path)
    if buf is not None:
        data = parse_plain_csv(buf, len(cols), padded=True)
        if data is not None:
            return data, []
    return read_numeric_careful(path, cols)


_PAD = np.array([10] + [0] * 15, dtype=np.uint8)  # sentinel line end + spare bytes
_POW10 = np.array([10.0**k for k in range(23)])  # exact doubles 1e0 .. 1e22


def _read_padded(path: Path) -> np.ndarray | None:
    """The file's bytes followed by ``_PAD`` (one read, no copy), or None."""
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            buf = np.empty(size + _PAD.size, dtype=np.uint8)
            got = fh.readinto(memoryview(buf)[:size])
    except OSError:
        return None
    if got != size:
        return None
    buf[size:] = _PAD
    return buf


def parse_plain_csv(buf: np.ndarray, n_cols: int, padded: bool = False) -> np.ndarray | None:
    """Data rows (after the first line) of CSV bytes ``buf`` as an (n_rows, n_cols) float
    array, or None if the file is not plain enough for this parser.

    Accepted: rows of exactly ``n_cols`` comma-separated cells, each empty, ``NaN``,
    ``nan``, ``NAN`` (NaN) or a decimal number ``[+-]digits[.digits][(e|E)[+-]digits]``
    with at least one and at most 18 digits; ``\\n`` or ``\\r\\n`` line ends; empty
    lines skipped. A number is converted only when one IEEE operation makes it exact
    (integer mantissa at most 2**53, decimal exponent within +-22), so the result is the
    correctly rounded value, as pandas' parser gives; the integer ``-0`` is refused (in an
    all-integer column pandas reads it as int64 +0). Anything else -- quotes, spaces,
    other text, ragged rows, a lone ``\\r`` inside the file, non-ASCII bytes -- returns
    None so the caller uses the careful reader. The header line is skipped, not parsed.
    ``padded``: ``buf`` already ends with the 16 sentinel bytes ``_PAD`` (a line end and
    15 NUL, as :func:`read_numeric` reads files); otherwise they are appended (a copy)."""
    if n_cols < 1:
        return None
    b = np.ascontiguousarray(buf, dtype=np.uint8)
    if not padded:
        b = np.concatenate((b, _PAD))
    n = b.size - _PAD.size
    # a row takes at least n_cols bytes (n_cols - 1 commas and a line end); pages of
    # ``out`` beyond the rows written are never touched
    out = np.empty((n // max(n_cols, 1) + 1) * n_cols)
    n_vals = _parse_plain_kernel(b, n, n_cols, out, _POW10)
    if n_vals < 0:
        return None
    return out[:n_vals].reshape(n_vals // n_cols, n_cols)


@njit(cache=True, error_model="numpy")
def _parse_plain_kernel(b, n, n_cols, out, pow10):  # pragma: no cover - compiled
    """Parse the body of ``b[:n]`` (``b[n:]`` = ``_PAD`` sentinels) into the flat ``out``;
    returns the number of values written or -1 (not a plain file).

    Indices are cast to unsigned when reading (they are never negative), which spares
    numba's negative-index wraparound on every byte (2-3x faster); ``error_model="numpy"``
    drops the zero-division check (the divisors are powers of ten)."""
    i = 0
    # skip the header line (a quote in it could hide a line break: refuse)
    while b[np.uint64(i)] != 10:
        c = b[np.uint64(i)]
        if c == 34 or (c == 13 and b[np.uint64(i + 1)] != 10):
            return -1
        i += 1
    i += 1
    k = 0
    nan = np.nan
    while i < n:
        c = b[np.uint64(i)]
        if c == 10:  # empty line: skipped
            i += 1
            continue
        if c == 13:
            if b[np.uint64(i + 1)] == 10:
                i += 2
                continue
            return -1
        row_end = k + n_cols
        while True:  # one cell per iteration; i at the cell's first byte
            c = b[np.uint64(i)]
            # fast path with few data-dependent branches, for [-]d{1,5}.d{6} followed by
            # , \n or \r (the %.6f our writers produce); the general code below handles
            # everything else and gives the same value for these cells (tested)
            neg = c == 45
            j = i + 1 if neg else i
            e0 = np.int64(b[np.uint64(j)]) - 48
            e1 = np.int64(b[np.uint64(j + 1)]) - 48
            e2 = np.int64(b[np.uint64(j + 2)]) - 48
            e3 = np.int64(b[np.uint64(j + 3)]) - 48
            e4 = np.int64(b[np.uint64(j + 4)]) - 48
            t1 = np.uint64(e1) <= 9
            t2 = t1 & (np.uint64(e2) <= 9)
            t3 = t2 & (np.uint64(e3) <= 9)
            t4 = t3 & (np.uint64(e4) <= 9)
            n_int = 1 + np.int64(t1) + np.int64(t2) + np.int64(t3) + np.int64(t4)
            iv = e0
            iv = iv * 10 + e1 if t1 else iv
            iv = iv * 10 + e2 if t2 else iv
            iv = iv * 10 + e3 if t3 else iv
            iv = iv * 10 + e4 if t4 else iv
            q = j + n_int + 1  # first decimal
            f0 = np.int64(b[np.uint64(q)]) - 48
            f1 = np.int64(b[np.uint64(q + 1)]) - 48
            f2 = np.int64(b[np.uint64(q + 2)]) - 48
            f3 = np.int64(b[np.uint64(q + 3)]) - 48
            f4 = np.int64(b[np.uint64(q + 4)]) - 48
            f5 = np.int64(b[np.uint64(q + 5)]) - 48
            sep = b[np.uint64(q + 6)]
            fast = (
                (np.uint64(e0) <= 9)
                & (b[np.uint64(q - 1)] == 46)
                & (np.uint64(f0) <= 9) & (np.uint64(f1) <= 9) & (np.uint64(f2) <= 9)
                & (np.uint64(f3) <= 9) & (np.uint64(f4) <= 9) & (np.uint64(f5) <= 9)
                & ((sep == 44) | (sep == 10) | (sep == 13))
            )
            if fast:
                mant = iv * 1000000 + (
                    ((((f0 * 10 + f1) * 10 + f2) * 10 + f3) * 10 + f4) * 10 + f5
                )
                v = float(mant) / pow10[6]
                if neg:
                    v = -v
                i = q + 6
            elif c == 44 or c == 10 or c == 13:  # empty cell
                v = nan
            elif c == 78 or c == 110:  # N / n: NaN, nan, NAN
                c1 = b[np.uint64(i + 1)]
                c2 = b[np.uint64(i + 2)]
                if not ((c == 78 and c1 == 97 and c2 == 78) or (c == 110 and c1 == 97
                        and c2 == 110) or (c == 78 and c1 == 65 and c2 == 78)):
                    return -1
                v = nan
                i += 3
            else:
                neg = c == 45
                if neg or c == 43:
                    i += 1
                mant = 0
                start = i
                while True:
                    d = np.int64(b[np.uint64(i)]) - 48
                    if d < 0 or d > 9:
                        break
                    mant = mant * 10 + d
                    i += 1
                nd = i - start
                exp10 = 0
                plain_int = True
                if b[np.uint64(i)] == 46:
                    plain_int = False
                    i += 1
                    fs = i
                    # common case (our writers' %.6f): exactly 6 decimals, no loop
                    d1 = np.int64(b[np.uint64(i)]) - 48
                    d2 = np.int64(b[np.uint64(i + 1)]) - 48
                    d3 = np.int64(b[np.uint64(i + 2)]) - 48
                    d4 = np.int64(b[np.uint64(i + 3)]) - 48
                    d5 = np.int64(b[np.uint64(i + 4)]) - 48
                    d6 = np.int64(b[np.uint64(i + 5)]) - 48
                    d7 = np.int64(b[np.uint64(i + 6)]) - 48
                    if ((d1 | d2 | d3 | d4 | d5 | d6) & ~np.int64(15)) == 0 and (
                        d1 <= 9 and d2 <= 9 and d3 <= 9 and d4 <= 9 and d5 <= 9 and d6 <= 9
                    ) and not (0 <= d7 <= 9):
                        mant = mant * 1000000 + (
                            ((((d1 * 10 + d2) * 10 + d3) * 10 + d4) * 10 + d5) * 10 + d6
                        )
                        i += 6
                    while True:
                        d = np.int64(b[np.uint64(i)]) - 48
                        if d < 0 or d > 9:
                            break
                        mant = mant * 10 + d
                        i += 1
                    exp10 = fs - i
                    nd += i - fs
                if nd == 0 or nd > 18 or mant > 9007199254740992:  # 2**53
                    return -1
                c = b[np.uint64(i)]
                if c == 101 or c == 69:  # e / E
                    plain_int = False
                    i += 1
                    eneg = b[np.uint64(i)] == 45
                    if eneg or b[np.uint64(i)] == 43:
                        i += 1
                    es = i
                    e = 0
                    while True:
                        d = np.int64(b[np.uint64(i)]) - 48
                        if d < 0 or d > 9:
                            break
                        if e < 100000:
                            e = e * 10 + d
                        i += 1
                    if i == es:
                        return -1
                    exp10 += -e if eneg else e
                if neg and mant == 0 and plain_int:
                    return -1
                v = float(mant)
                if mant != 0 and exp10 != 0:
                    if 0 < exp10 <= 22:
                        v = v * pow10[exp10]
                    elif -22 <= exp10 < 0:
                        v = v / pow10[-exp10]
                    else:
                        return -1
                if neg:
                    v = -v
            out[np.uint64(k)] = v
            k += 1
            c = b[np.uint64(i)]
            if c == 44:  # another cell must follow in this row
                if k >= row_end:
                    return -1
                i += 1
                continue
            if c == 10:
                i += 1
                break
            if c == 13 and b[np.uint64(i + 1)] == 10:
                i += 2
                break
            return -1
        if k != row_end:
            return -1
    return k


def read_numeric_careful(
    path: Path, cols: list[str]
) -> tuple[np.ndarray | None, list[Issue]]:
    """The pandas reader of :func:`read_numeric`: any CSV pandas accepts, one issue per
    column with non-numeric cells (first such row named), or a ragged-row issue."""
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


