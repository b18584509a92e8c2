"""Files re-saved by a spreadsheet (io._table dialects): ';' or tab separators, decimal
commas, NA / #N/A, UTF-16 with a BOM, CRLF -- read as the same numbers, or refused with
a hint naming what was found. Every variant for tracks, force files, trials.csv and the
calibration."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest
from io_helpers import SPREADSHEET_ENCODINGS, make_good_dataset, spreadsheet_export

from threep_analysis.io._table import (
    Dialect,
    decimal_mark,
    read_dialect,
    read_header,
    read_numeric,
    sniff_separator,
)
from threep_analysis.io.dataset import load_dataset, load_track
from threep_analysis.io.dlt import read_coefs, scan_coefs
from threep_analysis.io.forces import load_force
from threep_analysis.io.validate import errors_of, format_report, validate_dataset

LOC2D = "tracks/loc_tunnel_f030xypts.csv"
LOC3D = "tracks/loc_free_f050xyzpts.csv"
DRAG = "force/drag_1.csv"
CAL = "calibration/rigDLTcoefs.csv"
TRIALS = "trials.csv"
TRACKED = ("loc_tunnel_f030", "loc_free_f050", "stop_tunnel_1", "bench_f010")
FORCES = ("drag_1", "pull_f080")

# (id, separator, decimal comma, line end, encoding): what Excel / LibreOffice write
READ = [
    ("excel_de_csv", ";", True, "\r\n", "utf-8"),
    ("excel_de_csv_utf8_bom", ";", True, "\r\n", "utf-8-bom"),
    ("libreoffice_semicolon_point", ";", False, "\n", "utf-8"),
    ("excel_tab_text", "\t", False, "\r\n", "utf-8"),
    ("excel_unicode_text", "\t", False, "\r\n", "utf-16-le-bom"),
    ("excel_unicode_text_de", "\t", True, "\r\n", "utf-16-le-bom"),
    ("utf16_be_semicolon_de", ";", True, "\n", "utf-16-be-bom"),
    ("comma_crlf_bom", ",", False, "\r\n", "utf-8-bom"),
]


def resave(path, sep=";", decimal_comma=True, line_end="\r\n", encoding="utf-8") -> None:
    text = path.read_text(encoding="utf-8")
    path.write_bytes(SPREADSHEET_ENCODINGS[encoding](
        spreadsheet_export(text, sep, decimal_comma, line_end)))


def _fractional(root):
    df = pd.read_csv(root / TRIALS, dtype=str, keep_default_na=False)
    df.loc[df["trial"] == "bench_f010", "amplitude"] = "0.75"
    df.to_csv(root / TRIALS, index=False)
    return root


@pytest.fixture
def pair(tmp_path):
    """The good dataset (with a fractional amplitude, so trials.csv has a decimal) and a
    copy of it."""
    ref = _fractional(make_good_dataset(tmp_path / "ref"))
    other = tmp_path / "resaved"
    shutil.copytree(ref, other)
    return ref, other


@pytest.mark.parametrize("variant", READ, ids=[v[0] for v in READ])
def test_resaved_dataset_reads_as_the_original(pair, variant):
    """Every CSV of the dataset re-saved (tracks, xyzres, force files, calibration,
    trials.csv): valid, and every track table, force table, the trial table and the
    calibration equal the original's exactly."""
    ref, other = pair
    _, sep, comma, end, enc = variant
    for p in sorted(other.rglob("*.csv")):
        resave(p, sep, comma, end, enc)
    problems = validate_dataset(other)
    assert problems == [], format_report(problems, other)
    a, b = load_dataset(ref), load_dataset(other)
    pd.testing.assert_frame_equal(a.trials, b.trials)
    assert b.trials.loc[b.trials["trial"] == "bench_f010", "amplitude"].item() == 0.75
    for t in TRACKED:
        pd.testing.assert_frame_equal(load_track(a, t), load_track(b, t))
    for t in FORCES:
        pd.testing.assert_frame_equal(load_force(a, t), load_force(b, t))
    np.testing.assert_array_equal(read_coefs(other / CAL), read_coefs(ref / CAL))


@pytest.mark.parametrize("spelling", ["NA", "#N/A"])
def test_na_spellings_are_untracked(pair, spelling):
    ref, other = pair
    p = other / LOC2D
    p.write_text(p.read_text().replace("NaN", spelling))
    assert spelling in p.read_text()
    assert validate_dataset(other) == []
    a, b = load_dataset(ref), load_dataset(other)
    pd.testing.assert_frame_equal(load_track(a, "loc_tunnel_f030"),
                                  load_track(b, "loc_tunnel_f030"))


def _errors(root, file):
    return [p for p in errors_of(validate_dataset(root)) if p.file == file]


FILES = [LOC3D, DRAG, TRIALS, CAL]


@pytest.mark.parametrize("rel", FILES)
def test_decimal_comma_with_comma_separators_is_refused(good, rel):
    """1,5 in a ','-separated file is two cells or one number: never guessed."""
    resave(good / rel, sep=",", decimal_comma=True, line_end="\n")
    errs = _errors(good, rel)
    assert errs, format_report(validate_dataset(good), good)
    assert any("decimal comma" in p.message and "save with '.' decimals or ';' separators"
               in p.message for p in errs), format_report(errs, good)


def _dot_in_decimal_comma_file(path, row: int, col: int, value: str) -> None:
    """A ';'/decimal-comma file with one cell written with a '.' (1.500: 1500 with a
    thousands separator, or 1.5?)."""
    lines = path.read_bytes().decode("utf-8").split("\r\n")
    cells = lines[row].split(";")
    cells[col] = value
    lines[row] = ";".join(cells)
    path.write_bytes("\r\n".join(lines).encode("utf-8"))


@pytest.mark.parametrize("rel, row, col, where", [
    (LOC3D, 5, 1, "row 6, column pt1_Y"),
    (DRAG, 3, 1, "row 4, column force_mN"),
    (TRIALS, 3, 5, "row 4, column rate_hz"),
    (CAL, 2, 0, "row 3, column 1"),
])
def test_point_in_a_decimal_comma_file_is_refused(good, rel, row, col, where):
    resave(good / rel)
    _dot_in_decimal_comma_file(good / rel, row, col, "1.500")
    errs = _errors(good, rel)
    assert any(p.location == where and "'1.500' has a '.' but this file writes decimals "
               "with ','" in p.message for p in errs), format_report(errs, good)


@pytest.mark.parametrize("rel", FILES)
def test_utf16_without_bom_is_refused_with_a_hint(good, rel):
    text = (good / rel).read_text(encoding="utf-8")
    (good / rel).write_bytes(text.encode("utf-16-le"))
    errs = _errors(good, rel)
    assert any("UTF-16 text without a byte-order mark" in p.message and "CSV UTF-8" in
               p.message for p in errs), format_report(errs, good)


@pytest.mark.parametrize("rel, what", [(LOC3D, "not UTF-8 text"), (DRAG, "not UTF-8 text"),
                                       (TRIALS, "cannot parse CSV (not UTF-8 text"),
                                       (CAL, "not UTF-8 text")])
def test_windows_code_page_is_refused_with_a_hint(good, rel, what):
    p = good / rel
    text = p.read_text(encoding="utf-8")
    first, rest = text.split("\n", 1)
    if rel == CAL:
        first = first + ",\u00b5"
    elif rel == TRIALS:
        rest = rest.replace("tracks/", "tr\u00e4cks/", 1)
    else:
        first = first.replace("_", "\u00b5", 1)
    p.write_bytes((first + "\n" + rest).encode("cp1252"))
    errs = _errors(good, rel)
    assert any(what in p.message and "Windows code page" in p.message and
               "CSV UTF-8" in p.message for p in errs), format_report(errs, good)


@pytest.fixture
def good(tmp_path):
    return _fractional(make_good_dataset(tmp_path / "ds"))


# --- bounds hold for every dialect ---------------------------------------------------------


def test_utf16_sparse_file_is_refused_before_reading(tmp_path):
    p = tmp_path / "bigxyzpts.csv"
    p.write_bytes("pt1_X\tpt1_Y\tpt1_Z\r\n".encode("utf-16") + "1\t2\t3\r\n".encode("utf-16-le"))
    with open(p, "r+b") as fh:
        fh.truncate(2 * 2**30)
    cols, issues = read_header(p)
    assert cols == ["pt1_X", "pt1_Y", "pt1_Z"] and issues == []
    data, issues = read_numeric(p, cols)
    assert data is None and "more than a table of 3 column(s)" in issues[0].message


def test_utf16_nul_character_is_refused(tmp_path):
    p = tmp_path / "axyzpts.csv"
    p.write_bytes("pt1_X\tpt1_Y\tpt1_Z\r\n1\t2\x00\t3\r\n".encode("utf-16"))
    cols, _ = read_header(p)
    data, issues = read_numeric(p, cols)
    assert data is None and "NUL" in issues[0].message


def test_semicolon_file_with_nul_bytes_is_refused(tmp_path):
    p = tmp_path / "axyzpts.csv"
    p.write_bytes(b"pt1_X;pt1_Y;pt1_Z\n1;2;3\n" + b"\x00" * 40 + b"\n")
    cols, _ = read_header(p)
    data, issues = read_numeric(p, cols)
    assert data is None and issues[0].location == "row 3" and "NUL" in issues[0].message


def test_utf16_overlong_header_is_refused(tmp_path):
    p = tmp_path / "axyzpts.csv"
    p.write_bytes(("pt1_X\t" * 20000 + "\r\n").encode("utf-16"))
    cols, issues = read_header(p)
    assert cols is None and "header row longer than 65536" in issues[0].message


def test_too_many_semicolon_columns_are_refused(tmp_path):
    p = tmp_path / "axyzpts.csv"
    p.write_text(";".join(f"p{k}_X" for k in range(3000)) + "\n")
    cols, issues = read_header(p)
    assert cols is None and "3000 header cells" in issues[0].message


# --- the sniffing rules --------------------------------------------------------------------


@pytest.mark.parametrize("lines, sep", [
    (["a,b,c", "1,2,3"], ","),
    (["a;b;c", "1,5;2;3"], ";"),
    (["a\tb", "1,5\t2"], "\t"),
    (["1,5;2,5", "-0,25;3,75"], ";"),   # a header-less calibration with decimal commas
    (["1.5,2.5", "0.25,3.75"], ","),
    (["a;b", "1;2;3"], ";"),              # the header decides; the row is reported
    (["note; one,b", "x,y"], ","),        # ';' inside a comma file's header
    ([], ","),
])
def test_separator_sniffing(lines, sep):
    assert sniff_separator(lines) == sep


def test_decimal_mark_only_with_a_non_comma_separator():
    assert decimal_mark(["1,5"], Dialect(sep=";")) == ","
    assert decimal_mark(["1.5", "2"], Dialect(sep=";")) == "."
    assert decimal_mark(["1,5"], Dialect(sep=",")) == "."


def test_dialect_of_a_file(tmp_path):
    p = tmp_path / "t.csv"
    p.write_bytes("a\tb\r\n1,5\t2\r\n".encode("utf-16"))
    assert read_dialect(p) == (Dialect("utf-16", "\t"), [])


def test_calibration_variants_read_the_same(tmp_path):
    ref = make_good_dataset(tmp_path / "ds") / CAL
    want = read_coefs(ref)
    for _, sep, comma, end, enc in READ:
        p = tmp_path / f"c{len(sep)}{comma}{enc}DLTcoefs.csv"
        p.write_bytes(SPREADSHEET_ENCODINGS[enc](spreadsheet_export(
            "cam1,cam2\n" + ref.read_text(), sep, comma, end)))
        got, issues = scan_coefs(p)
        assert issues == [] and np.array_equal(got, want), (sep, comma, enc, issues)
