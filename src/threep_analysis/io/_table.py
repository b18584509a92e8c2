"""Shared low-level CSV reading for the io readers: header row, numeric body, issues.

Rows are numbered as a spreadsheet shows them (header = row 1, first data row = row 2).

The numeric body is read by a compiled byte parser first (:func:`parse_plain_csv`): it
accepts only the plain layout our writers and DLTdv produce (comma-separated decimal
numbers, ``NaN`` spellings, ``\\n`` or ``\\r\\n`` line ends) and only numbers it can
convert exactly (see there), and gives up on anything else. Then the careful reader
(:func:`read_numeric_careful`, every cell through :func:`parse_number`) runs instead and produces the values or the row/column-named problems, so
behaviour and messages do not depend on which path ran; on files both accept, the
values are bit-identical (tested).

Files re-saved by a spreadsheet (``;`` or tab separators, decimal commas with them,
UTF-16 with a BOM) are recognised per file (:func:`read_dialect`) and read as the same
numbers, or refused with a hint when they are ambiguous (docs/data-format.md,
"Spreadsheet re-saves").
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from threep_analysis.io.errors import (
    DataError,
    cap_message,
)

NA_VALUES = ["", "NaN", "nan", "NAN", "NA", "#N/A"]
"""Cells read as NaN: empty, NaN, nan, NAN, and the "not available" of R and
spreadsheets, NA and #N/A (the only spellings of "untracked")."""

NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
"""The one number grammar of every data file and of trials.csv: an optional sign, ASCII
decimal digits with an optional point, an optional exponent. Other spellings Python's
``float`` accepts (``1_0``, ``inf``, ``infinity``, non-ASCII digits, ...) are refused."""

MAX_HEADER_BYTES = 65536
"""A header row longer than this (bytes) is refused before anything is allocated."""
MAX_COLUMNS = 2048
"""A header with more cells than this is refused."""
MAX_FILE_BYTES = 512 * 2**20
"""A data file larger than this (512 MiB, ~10^7 rows of 9 DLTdv columns) is refused
before it is read."""
MAX_ROW_BYTES_PER_CELL = 48
"""Bytes one cell may need (``-12345.123456789e-10`` plus the comma, generously): a file
larger than ``(rows allowed) x columns x this`` cannot be a table of this header."""
MAX_ROWS = 5_000_000
"""Most data rows a data file may have (DLTdv or force trace)."""
MAX_QUOTED_CHARS = 40
"""A cell or column name quoted in a message is cut to this many characters."""
MAX_REPEATS = 3
"""Occurrences of one kind of problem listed per file; the rest are counted
("and N more like this")."""


@dataclass(frozen=True)
class Issue:
    """One problem found in a file: ``location`` (e.g. ``row 5, column pt1_X``) and text
    (both bounded by :func:`cap_message`).

    ``warning``: accepted, but reported (validate report and run log) instead of refused."""

    location: str
    message: str
    warning: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "location", cap_message(self.location))
        object.__setattr__(self, "message", cap_message(self.message))


def quoted(text: str) -> str:
    """``repr`` of ``text`` cut to :data:`MAX_QUOTED_CHARS` (bounded messages)."""
    if len(text) > MAX_QUOTED_CHARS:
        return repr(text[:MAX_QUOTED_CHARS]) + f"... ({len(text)} characters)"
    return repr(text)


def not_regular(path: Path) -> str | None:
    """``"is not a regular file (a FIFO)"`` (a folder, socket, device) when something
    other than a regular file is at ``path``; None when nothing is there (or a regular
    file). Callers put it where they would say "not found"; such a path is never opened
    (a FIFO would block the reader)."""
    import stat

    try:
        mode = path.stat().st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISREG(mode):
        return None
    kind = next((k for test, k in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                                   (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"),
                                   (stat.S_ISBLK, "a device")) if test(mode)),
                "an unknown kind of file")
    return f"is not a regular file ({kind})"


def short(text: str) -> str:
    """``text`` cut to :data:`MAX_QUOTED_CHARS` characters (for column names)."""
    return text if len(text) <= MAX_QUOTED_CHARS else text[:MAX_QUOTED_CHARS] + "..."


# --- dialects: files re-saved by a spreadsheet ----------------------------------------

SEPARATORS = (",", ";", "\t")
"""Cell separators read: comma (CSV), semicolon and tab (spreadsheet exports)."""
SNIFF_ROWS = 5
"""Data rows after the header that must agree with a ';' or tab header."""
_SEP_NAMES = {",": "','", ";": "';'", "\t": "tab"}


@dataclass(frozen=True)
class Dialect:
    """How a text table is written: ``encoding`` ``utf-8`` (with or without BOM) or
    ``utf-16`` (with its BOM), cell separator ``sep`` (:data:`SEPARATORS`). The decimal
    mark is decided from the cells (:func:`decimal_mark`)."""

    encoding: str = "utf-8"
    sep: str = ","

    @property
    def plain(self) -> bool:
        """UTF-8 and comma-separated: the layout the compiled parser reads directly."""
        return self.encoding == "utf-8" and self.sep == ","

    def bytes_per_char(self) -> int:
        return 2 if self.encoding == "utf-16" else 1


def decode_text(raw: bytes, what: str = "the file") -> tuple[str | None, str, Issue | None]:
    """``(text, encoding, None)`` or ``(None, "", issue)``: UTF-8 (a BOM is dropped) or
    UTF-16 with a byte-order mark (Excel's "Unicode text"); UTF-16 without a BOM, other
    code pages and NUL bytes are refused with a hint (``what`` names the part read)."""
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        try:
            text = raw.decode("utf-16")
        except UnicodeDecodeError as exc:
            return None, "", Issue("", f"UTF-16 text with a broken character (byte "
                                   f"{exc.start + 1}); save as 'CSV UTF-8'")
        if "\x00" in text:
            return None, "", Issue("", "binary content (NUL characters); expected a text CSV")
        return text, "utf-16", None
    if b"\x00" in raw:
        if _looks_utf16(raw):
            return None, "", Issue("row 1", "UTF-16 text without a byte-order mark (every "
                                   "other byte is NUL); save as 'CSV UTF-8'")
        return None, "", None  # binary: the caller words its own refusal
    try:
        return raw.decode("utf-8-sig"), "utf-8", None
    except UnicodeDecodeError as exc:
        row = raw[: exc.start].count(b"\n") + 1
        return None, "", Issue(f"row {row}", f"not UTF-8 text (byte {exc.start + 1} of "
                               f"{what}; a spreadsheet's 'CSV' in a Windows code page? save "
                               "as 'CSV UTF-8')")


def _looks_utf16(raw: bytes) -> bool:
    """ASCII text in UTF-16 without a BOM: every other byte of the start is NUL."""
    sample = raw[:64]
    if len(sample) < 4:
        return False
    even, odd = sample[0::2], sample[1::2]
    return any(a.count(0) == len(a) and 0 not in b and b.isascii()
               for a, b in ((odd, even), (even, odd)))


def sniff_separator(lines: list[str]) -> str:
    """The cell separator of a table from its first line and up to :data:`SNIFF_ROWS`
    more: ``;`` or tab when the first line has it and no ``,`` (a header), or has it
    and every following (non-empty) line has it as often (a header-less table such as
    a calibration, ``1,5;2,5``); otherwise ``,``. Like csv.Sniffer, but only these three and
    decided by consistency, so a ``,`` inside a ``;`` file (a decimal comma) or a stray
    ``;`` in a comma file does not fool it."""
    first = lines[0] if lines else ""
    found = [sep for sep in (";", "\t") if sep in first]
    if "," not in first and len(found) == 1:
        return found[0]  # the header decides; ragged rows are then reported by number
    rest = [ln for ln in lines[1:1 + SNIFF_ROWS] if ln.strip() != ""]
    for sep in (";", "\t"):
        n = first.count(sep)
        if n and all(ln.count(sep) == n for ln in rest):
            return sep
    return ","


def decimal_mark(cells, dialect: Dialect) -> str:
    """``,`` when the separator is not a comma and some cell has a comma (a decimal
    comma: unambiguous with ``;`` or tab separators); ``.`` otherwise."""
    if dialect.sep == ",":
        return "."
    return "," if any("," in c for c in cells) else "."


def point_decimal(cell: str, mark: str) -> tuple[str, str | None]:
    """``cell`` with a decimal comma made a point, or ``(cell, reason)`` for a cell with a
    ``.`` in a file whose decimal mark is the comma (``1.500`` may be a thousands
    separator: refused, never guessed)."""
    if mark != ",":
        return cell, None
    if "." in cell:
        return cell, (f"{quoted(cell.strip())} has a '.' but this file writes decimals with "
                      "',' (a thousands separator?); save the numbers without thousands "
                      "separators")
    return cell.replace(",", "."), None


def describe(dialect: Dialect, mark: str = ".") -> str:
    """``';'-separated, decimal comma, UTF-16`` for messages and docs."""
    parts = [f"{_SEP_NAMES[dialect.sep]}-separated"]
    if mark == ",":
        parts.append("decimal comma")
    if dialect.encoding != "utf-8":
        parts.append(dialect.encoding.upper())
    return ", ".join(parts)


def read_dialect(path: Path) -> tuple[Dialect | None, list[Issue]]:
    """The dialect of a table file from its first bytes (encoding) and first lines
    (separator; :func:`sniff_separator`); ``(None, issues)`` if it cannot be read."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(2 * MAX_HEADER_BYTES + 2)
    except OSError as exc:
        return None, [Issue("", f"cannot read file ({exc.strerror or type(exc).__name__})")]
    return _dialect_of(head), []


def _dialect_of(head: bytes) -> Dialect:
    """:func:`read_dialect` of a file's first ``2 * MAX_HEADER_BYTES + 2`` bytes."""
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):
        head = head[: len(head) // 2 * 2]
        text = head.decode("utf-16", errors="replace")
        enc = "utf-16"
    else:
        enc = "utf-8"
        text = head.decode("utf-8", errors="replace")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if len(lines) > 1 and len(head) > 2 * MAX_HEADER_BYTES:
        lines = lines[:-1]  # the last line may be cut
    return Dialect(enc, sniff_separator(lines))


def parse_number(cell: str) -> tuple[float | None, str | None]:
    """The one cell parser: ``(value, None)`` or ``(None, reason)``.

    Surrounding spaces and one pair of double quotes are ignored. ``NA_VALUES`` give NaN;
    anything else must match :data:`NUMBER_RE` and be finite as a double (``1e400`` is
    refused: it overflows)."""
    s = cell.strip()
    if len(s) >= 2 and s[0] == s[-1] == '"':
        s = s[1:-1].strip()
    if s in NA_VALUES:
        return float("nan"), None
    if not NUMBER_RE.fullmatch(s):
        if s.lstrip("+-").lower() in ("inf", "infinity"):
            return None, f"infinite value {quoted(s)} (only finite numbers or NaN allowed)"
        return None, f"not a number: {quoted(s)}"
    v = float(s)
    if not np.isfinite(v):
        return None, f"number {quoted(s)} is out of range (overflows a double)"
    return v, None


def _kind_key(issue: Issue) -> str:
    strip = re.compile(r"'[^']*'|\"[^\"]*\"|[-+0-9.e]+")
    return strip.sub("#", re.sub(r"column \S+", "column", issue.location)) + "|" + \
        strip.sub("#", issue.message)


def cap_issues(issues: list[Issue], n: int = MAX_REPEATS) -> list[Issue]:
    """The first ``n`` issues of each kind (same text up to numbers and quoted values),
    then one ``and K more like this`` issue per kind."""
    count: dict[str, int] = {}
    out: list[Issue] = []
    last: dict[str, Issue] = {}
    for i in issues:
        k = _kind_key(i)
        count[k] = count.get(k, 0) + 1
        if count[k] <= n:
            out.append(i)
            last[k] = i
    for k, c in count.items():
        if c > n:
            first = last[k]
            out.append(Issue("", f"and {c - n} more like this ({first.message[:60]}...)",
                             first.warning))
    return out


def raise_issues(path: Path, issues: list[Issue]) -> None:
    """Raise one DataError for ``issues`` of ``path`` (``.problems``: one line each)."""
    if not issues:
        issues = [Issue("", "unreadable or malformed file")]
    issues = cap_issues(issues)
    lines = [f"{path}, {i.location}: {i.message}" if i.location else f"{path}: {i.message}"
             for i in issues]
    raise DataError(lines[0] if len(lines) == 1 else f"{len(lines)} problems in {path}: "
                    + "; ".join(lines[:5]) + ("; ..." if len(lines) > 5 else ""), lines)


def read_header(path: Path) -> tuple[list[str] | None, list[Issue]]:
    """The stripped header cells of a CSV, or ``(None, issues)``.

    At most :data:`MAX_HEADER_BYTES` (twice that for UTF-16) are read for the header;
    a longer first line, NUL bytes, text that is neither UTF-8 nor UTF-16 with a BOM
    (:func:`decode_text`) or more than :data:`MAX_COLUMNS` cells are refused (without
    quoting the file's bytes). Cells are split at the separator :func:`read_dialect`
    finds (``,``, ``;`` or tab)."""
    if not path.is_file():
        return None, [Issue("", f"file {not_regular(path) or 'not found'}")]
    try:
        with open(path, "rb") as fh:
            head = fh.read(2 * MAX_HEADER_BYTES + 2)
    except OSError as exc:
        return None, [Issue("", f"cannot read file ({exc.strerror or type(exc).__name__})")]
    dialect = _dialect_of(head)
    if dialect.encoding == "utf-16":
        t = head[: len(head) // 2 * 2].decode("utf-16", errors="replace")
        ends = [k for k in (t.find("\n"), t.find("\r")) if k >= 0]
        nl = min(ends) if ends else -1
        text = t if nl < 0 else t[:nl]
        if len(text) > MAX_HEADER_BYTES or (nl < 0 and len(head) > 2 * MAX_HEADER_BYTES):
            return None, [Issue("row 1", f"header row longer than {MAX_HEADER_BYTES} "
                                "characters (not a DLTdv or force CSV)")]
        if "\x00" in text:
            return None, [Issue("row 1", "binary content (NUL characters); expected a text "
                                "CSV")]
        if "\ufffd" in text:
            return None, [Issue("row 1", "UTF-16 text with a broken character in the "
                                "header; save as 'CSV UTF-8'")]
    else:
        ends = [k for k in (head.find(b"\n"), head.find(b"\r")) if k >= 0]
        nl = min(ends) if ends else -1  # \n, \r\n or a lone \r (classic Mac) ends it
        first = head if nl < 0 else head[:nl]
        if len(first) > MAX_HEADER_BYTES:
            return None, [Issue("row 1", f"header row longer than {MAX_HEADER_BYTES} bytes "
                                "(not a DLTdv or force CSV)")]
        decoded, _, why = decode_text(first, "the header")
        if decoded is None:
            if why is not None:
                return None, [Issue("row 1", why.message)]
            return None, [Issue("row 1", "binary content (NUL bytes); expected a text CSV")]
        text = decoded
    text = text.rstrip("\r\n")
    if text.strip() == "":
        return None, [Issue("row 1", "empty file or empty header row (expected a DLTdv header)")]
    cols = [c.strip().strip('"') for c in text.split(dialect.sep)]
    if len(cols) > MAX_COLUMNS:
        return None, [Issue("row 1", f"{len(cols)} header cells, more than the limit "
                            f"{MAX_COLUMNS}")]
    return cols, []


def _size_issue(path: Path, n_cols: int, bytes_per_char: int = 1) -> Issue | None:
    try:
        size = path.stat().st_size
    except OSError as exc:
        return Issue("", f"cannot read file ({exc.strerror or type(exc).__name__})")
    need = (MAX_HEADER_BYTES + MAX_ROWS * max(n_cols, 1) * MAX_ROW_BYTES_PER_CELL) * \
        bytes_per_char
    limit = min(MAX_FILE_BYTES, need)
    if size > limit:
        return Issue("", f"file is {size} bytes, more than a table of {n_cols} column(s) "
                     f"may need (limit {limit} bytes); not read")
    return None


def read_numeric(path: Path, cols: list[str]) -> tuple[np.ndarray | None, list[Issue]]:
    """Read the data rows of a one-header CSV as float; issues for bad cells or rows.

    The file's size is checked against the header first (:func:`_size_issue`), and NUL
    bytes are refused before parsing. The compiled parser (:func:`parse_plain_csv`)
    handles plain files; anything it does not accept goes through the careful reader
    (:func:`read_numeric_careful`), which uses :func:`parse_number` for every cell.

    A spreadsheet dialect (:func:`read_dialect`: ``;`` or tab separators, decimal
    commas, UTF-16) is decoded to text, rewritten as plain CSV for the compiled parser
    when that is exact (separators to ``,``, decimal commas to ``.``), else read by the
    careful reader, which names the original cells."""
    dialect, issues = read_dialect(path)
    if dialect is None:
        return None, issues
    big = _size_issue(path, len(cols), dialect.bytes_per_char())
    if big is not None:
        return None, [big]
    if not dialect.plain:
        text, _, why = read_text(path)
        if text is None:
            return None, [why]
        data = _plain_from_dialect(text, dialect, len(cols))
        unnamed = [j for j, c in enumerate(cols) if c == ""]
        if data is not None and unnamed and not np.isnan(data[:, unnamed]).all():
            data = None
        if data is not None and data.shape[0] <= MAX_ROWS:
            return data, []
        return _careful_text(text, cols, dialect)
    buf = _read_padded(path)
    if buf is not None:
        body = buf[: buf.size - _PAD.size]
        nul = np.flatnonzero(body == 0)
        if nul.size:
            row = int(np.count_nonzero(body[: nul[0]] == 10)) + 1
            return None, [Issue(f"row {row}", "binary content (NUL bytes); expected a text "
                                "CSV; not parsed")]
        data = parse_plain_csv(buf, len(cols), padded=True)
        unnamed = [j for j, c in enumerate(cols) if c == ""]
        if data is not None and unnamed and not np.isnan(data[:, unnamed]).all():
            data = None  # a value under an empty column name: the careful reader says where
        if data is not None:
            if data.shape[0] > MAX_ROWS:
                return None, [Issue("", f"{data.shape[0]} data rows, more than {MAX_ROWS}")]
            return data, []
    return read_numeric_careful(path, cols)


def read_text(path: Path) -> tuple[str | None, bytes, Issue | None]:
    """A whole text file: ``(text, bytes, None)``, or ``(None, bytes, issue)`` when it cannot
    be read or decoded (:func:`decode_text`; NUL bytes: :func:`nul_issue`)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        return None, b"", Issue("", f"cannot read file ({exc.strerror or type(exc).__name__})")
    text, _, why = decode_text(raw)
    if text is None:
        return None, raw, why or nul_issue(raw)
    return text, raw, None


def nul_issue(raw: bytes) -> Issue:
    """The refusal of ``raw`` holding NUL bytes, naming the row of the first."""
    row = raw[: max(raw.find(b"\x00"), 0)].count(b"\n") + 1
    return Issue(f"row {row}", "binary content (NUL bytes); expected a text CSV; not parsed")


def _plain_from_dialect(text: str, dialect: Dialect, n_cols: int) -> np.ndarray | None:
    """The compiled parser on ``text`` rewritten as plain CSV (separator to ``,``, a
    decimal comma to ``.``), or None when that would not be exact (a ``.`` in a
    decimal-comma file, a ``,`` the rewrite would turn into a separator)."""
    nl = text.find("\n")
    body = text[nl + 1:] if nl >= 0 else ""
    mark = decimal_mark((body,), dialect)
    if mark == "," and "." in body:
        return None  # ambiguous cells: the careful reader names them
    plain = text.replace(",", ".") if mark == "," else text
    plain = plain.replace(dialect.sep, ",")
    buf = np.frombuffer(plain.encode("utf-8"), dtype=np.uint8)
    return parse_plain_csv(buf, n_cols)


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
    """The careful reader of :func:`read_numeric`: every cell through
    :func:`parse_number`, every row's cell count against the header's.

    A row with more cells than the header, or fewer (a truncated row, last or mid-file),
    is refused with its row number; the only exception is the header's own trailing
    empty-named columns (a trailing comma on every line, as spreadsheets and DLTdv
    exports write): rows may have or lack them, and their cells must be empty. Empty
    lines are skipped; ``\n``, ``\r\n`` and lone ``\r`` line ends are accepted. The
    file's dialect (separator, decimal mark, UTF-8 or UTF-16) is the one
    :func:`read_header` used. Problems are capped per kind (:func:`cap_issues`)."""
    text, raw, why = read_text(path)
    if text is None:
        return None, [why]
    return _careful_text(text, cols, _dialect_of(raw[: 2 * MAX_HEADER_BYTES + 2]))


def _careful_text(text: str, cols: list[str], dialect: Dialect
                  ) -> tuple[np.ndarray | None, list[Issue]]:
    n_cols = len(cols)
    n_named = n_cols
    while n_named > 0 and cols[n_named - 1] == "":
        n_named -= 1
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    mark = decimal_mark(lines[1:], dialect)
    sep = dialect.sep
    issues: list[Issue] = []
    values: list[list[float]] = []
    nan = float("nan")
    for li in range(1, len(lines)):
        line = lines[li]
        if line.strip() == "":
            continue
        r = li + 1
        cells = line.split(sep)
        k = len(cells)
        if k > n_cols or k < n_named:
            what = "more" if k > n_cols else "fewer"
            hint = ""
            if k > n_cols and sep == "," and "." not in line:
                hint = ("; decimal commas in a ','-separated file cannot be told from the "
                        "separators (a spreadsheet export?): save with '.' decimals or ';' "
                        "separators")
            issues.append(Issue(f"row {r}", f"{k} cells but the header has {n_named} columns "
                                f"({what} cells than the header: a shifted or truncated row?)"
                                + hint))
            continue
        row_vals = [nan] * n_cols
        for j, cell in enumerate(cells):
            if j >= n_named:
                if cell.strip() != "":
                    issues.append(Issue(f"row {r}, column {j + 1}",
                                        f"value {quoted(cell.strip())} in a column without a "
                                        "header name"))
                continue
            num, why = point_decimal(cell, mark)
            if why is None:
                v, why = parse_number(num)
            if why:
                if num != cell and why.startswith("not a number"):
                    why = f"not a number: {quoted(cell.strip())}"
                issues.append(Issue(f"row {r}, column {short(cols[j])}", why))
            else:
                row_vals[j] = v
        values.append(row_vals)
        if len(values) > MAX_ROWS:
            return None, [Issue("", f"more than {MAX_ROWS} data rows")]
    if issues:
        return None, cap_issues(issues)
    if not values:
        return np.empty((0, n_cols)), []
    return np.array(values, dtype=float), []
