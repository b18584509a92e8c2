"""Round-trip and error tests of the DLTdv readers/writers (threep_analysis.io.dltdv)."""

from __future__ import annotations

import numpy as np
import pytest

from threep_analysis.io.dltdv import (
    read_xypts,
    read_xyzpts,
    read_xyzres,
    sibling,
    write_xypts,
    write_xyzpts,
    write_xyzres,
)
from threep_analysis.io.errors import DataError


def _as_written(a: np.ndarray) -> np.ndarray:
    """What a %.6f text round trip gives, computed independently of the reader."""
    flat = [float(f"{x:.6f}") if np.isfinite(x) else np.nan for x in np.ravel(a)]
    return np.array(flat).reshape(np.shape(a))


def _xyz_points(names, n=40, seed=0):
    rng = np.random.default_rng(seed)
    out = {}
    for k, nm in enumerate(names):
        a = rng.normal(0, 30, size=(n, 3))
        a[5 + k : 12 + k] = np.nan  # a NaN run
        out[nm] = a
    return out


@pytest.mark.parametrize("style,names", [("numbered", ["pt1", "pt2", "pt3"]),
                                         ("named", ["body", "claw_front", "claw_rear"])])
def test_xyzpts_round_trip(tmp_path, style, names):
    pts = _xyz_points(names)
    p = tmp_path / f"trial{style}xyzpts.csv"
    write_xyzpts(p, pts, style=style)
    header = p.read_text().splitlines()[0]
    assert header.split(",")[:3] == [f"{names[0]}_X", f"{names[0]}_Y", f"{names[0]}_Z"]
    back = read_xyzpts(p)
    assert list(back) == names
    for nm in names:
        assert back[nm].shape == (40, 3)
        np.testing.assert_array_equal(back[nm], _as_written(pts[nm]))  # NaN == NaN here
        assert np.isnan(back[nm][5:12]).all() if nm == names[0] else True


@pytest.mark.parametrize("style,names,axes", [("numbered", ["pt1", "pt2"], ("X", "Y")),
                                              ("named", ["body", "claw"], ("U", "V"))])
def test_xypts_round_trip(tmp_path, style, names, axes):
    rng = np.random.default_rng(1)
    pts = {nm: rng.uniform(0, 1024, size=(25, 3, 2)) for nm in names}
    pts[names[0]][3:9, 1, :] = np.nan
    p = tmp_path / "runxypts.csv"
    write_xypts(p, pts, style=style)
    header = p.read_text().splitlines()[0].split(",")
    assert header[:4] == [f"{names[0]}_cam1_{axes[0]}", f"{names[0]}_cam1_{axes[1]}",
                          f"{names[0]}_cam2_{axes[0]}", f"{names[0]}_cam2_{axes[1]}"]
    assert len(header) == 2 * 3 * 2
    back = read_xypts(p)
    for nm in names:
        assert back[nm].shape == (25, 3, 2)
        np.testing.assert_array_equal(back[nm], _as_written(pts[nm]))
    assert np.isnan(back[names[0]][3:9, 1]).all() and np.isfinite(back[names[0]][3:9, 0]).all()


def test_xyzres_round_trip(tmp_path):
    res = {"pt1": np.array([0.1, np.nan, 0.25]), "pt2": np.array([1.0, 2.0, np.nan])}
    p = tmp_path / "runxyzres.csv"
    write_xyzres(p, res)
    assert p.read_text().splitlines()[0] == "pt1_dltres,pt2_dltres"
    back = read_xyzres(p)
    np.testing.assert_array_equal(back["pt1"], res["pt1"])
    np.testing.assert_array_equal(back["pt2"], res["pt2"])


def test_writer_is_deterministic_and_writes_NaN(tmp_path):
    pts = _xyz_points(["pt1"])
    a, b = tmp_path / "axyzpts.csv", tmp_path / "bxyzpts.csv"
    write_xyzpts(a, pts)
    write_xyzpts(b, pts)
    assert a.read_bytes() == b.read_bytes()
    assert "NaN,NaN,NaN" in a.read_text()
    assert "\r" not in a.read_text()


def test_empty_and_nan_cells_read_as_nan(tmp_path):
    p = tmp_path / "hxyzpts.csv"
    p.write_text("pt1_X,pt1_Y,pt1_Z\n1,2,3\n,,\nnan,NaN,3.5\n")
    a = read_xyzpts(p)["pt1"]
    assert np.isnan(a[1]).all() and np.isnan(a[2, :2]).all() and a[2, 2] == 3.5


def test_trailing_comma_on_every_line_is_ignored(tmp_path):
    """A spreadsheet or MATLAB export that ends every line with a comma: an empty last
    column. It is ignored; an empty column name elsewhere is reported by number."""
    p = tmp_path / "txyzpts.csv"
    p.write_text("pt1_X,pt1_Y,pt1_Z,\n1,2,3,\n4,5,6,\n")
    np.testing.assert_array_equal(read_xyzpts(p)["pt1"], [[1, 2, 3], [4, 5, 6]])
    q = tmp_path / "uxyzpts.csv"
    q.write_text("pt1_X,,pt1_Y,pt1_Z\n1,,2,3\n")
    with pytest.raises(DataError, match="row 1, column 2: empty column name"):
        read_xyzpts(q)


def test_non_numeric_cell_names_row_and_column(tmp_path):
    p = tmp_path / "hxyzpts.csv"
    p.write_text("pt1_X,pt1_Y,pt1_Z\n1,2,3\n1,2,3\n1,oops,3\n")
    with pytest.raises(DataError) as ei:
        read_xyzpts(p)
    msg = str(ei.value)
    assert "hxyzpts.csv" in msg and "row 4" in msg and "column pt1_Y" in msg and "oops" in msg


@pytest.mark.parametrize("header,needle", [
    ("pt1_X,pt1_Y", "pt1_Z"),
    ("pt1_X,pt1_Y,pt1_Z,pt2_X,pt2_Q,pt2_Z", "unknown DLTdv column"),
    ("pt1_X,pt1_Y,pt1_Z,pt1_X", "duplicate"),
    ("pt1_cam1_X,pt1_cam1_Y", "xypts"),
])
def test_bad_xyz_headers(tmp_path, header, needle):
    p = tmp_path / "bxyzpts.csv"
    n = header.count(",") + 1
    p.write_text(header + "\n" + ",".join(["1"] * n) + "\n")
    with pytest.raises(DataError, match=needle):
        read_xyzpts(p)


@pytest.mark.parametrize("header,needle", [
    ("pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X", "pt1_cam2_Y"),
    ("pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X,pt1_cam2_Y,pt2_cam1_X,pt2_cam1_Y", "different numbers"),
    ("pt1_X,pt1_Y,pt1_Z", "xyzpts"),
])
def test_bad_xy_headers(tmp_path, header, needle):
    p = tmp_path / "bxypts.csv"
    n = header.count(",") + 1
    p.write_text(header + "\n" + ",".join(["1"] * n) + "\n")
    with pytest.raises(DataError, match=needle):
        read_xypts(p)


def test_numbered_style_requires_pt_keys(tmp_path):
    with pytest.raises(ValueError, match="numbered"):
        write_xyzpts(tmp_path / "xxyzpts.csv", {"body": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="numbered"):
        write_xyzpts(tmp_path / "xxyzpts.csv", {"pt2": np.zeros((3, 3)), "pt1": np.zeros((3, 3))})


def test_ragged_row_is_reported(tmp_path):
    p = tmp_path / "rxyzpts.csv"
    p.write_text("pt1_X,pt1_Y,pt1_Z\n1,2,3\n1,2,3,4\n")
    with pytest.raises(DataError, match="row 3"):
        read_xyzpts(p)


def test_sibling_names(tmp_path):
    assert sibling(tmp_path / "tr01xyzpts.csv", "xypts").name == "tr01xypts.csv"
    assert sibling(tmp_path / "tr01xypts.csv", "xyzres").name == "tr01xyzres.csv"
    with pytest.raises(ValueError):
        sibling(tmp_path / "force.csv", "xypts")


# --------------------------------------------------------------------------------------
# compiled fast path (io._table.parse_plain_csv) against the careful reader


def _bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """Same shape, NaN at the same places, every other value bit for bit (sign of 0 too)."""
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    ok = ~np.isnan(a)
    return np.array_equal(a[ok].view(np.int64), b[ok].view(np.int64))


def _random_token(rng) -> str:
    r = rng.random()
    if r < 0.08:
        return str(rng.choice(["", "NaN", "nan", "NAN"]))
    if r < 0.15:
        return str(rng.choice(["-0", "+0", "0", "-0.0", "-0.000000", "00012", "1e5", "1E-3",
                               "-.5", "5.", "+7.25e+2", "0e400", "1e23", "2.5e-22",
                               "123456789012345678", "9007199254740993", "9007199254740992",
                               "1.7976931348623157e308", "0.1", "1e", "1.2.3", "--1", " 1",
                               "1 ", '"1"', "inf", "-nan", "1,5", "TRUE"]))
    if r < 0.5:  # near the writers' %.6f: 1-7 integer digits, 5-7 decimals
        t = "".join(rng.choice(list("0123456789"), int(rng.integers(1, 8))))
        t += "." + "".join(rng.choice(list("0123456789"), int(rng.integers(5, 8))))
        return str(rng.choice(["", "", "-", "+"])) + t + str(rng.choice(["", "", "", "e1"]))
    nd = int(rng.integers(1, 20))
    s = "".join(rng.choice(list("0123456789"), nd))
    k = int(rng.integers(0, nd + 1))
    t = s[:k] + ("." if rng.random() < 0.8 else "") + s[k:]
    if rng.random() < 0.2:
        t += str(rng.choice(["e", "E"])) + str(rng.choice(["", "+", "-"])) + str(
            rng.integers(0, 30))
    if rng.random() < 0.3:
        t = str(rng.choice(["+", "-"])) + t
    return t


def test_fast_parser_matches_careful_reader_bit_for_bit(tmp_path):
    """Every file the compiled parser accepts gives exactly the careful reader's values;
    files it refuses fall back (read_numeric still equals the careful reader)."""
    from threep_analysis.io._table import (
        parse_plain_csv,
        read_header,
        read_numeric,
        read_numeric_careful,
    )

    rng = np.random.default_rng(0)
    accepted = refused = 0
    for f in range(800):
        ncol = int(rng.integers(1, 5))
        rows = [",".join(_random_token(rng) for _ in range(ncol))
                for _ in range(int(rng.integers(0, 6)))]
        if rng.random() < 0.1 and rows:
            rows.insert(int(rng.integers(0, len(rows))), "")
        eol = str(rng.choice(["\n", "\r\n"]))
        text = (",".join(f"c{j}" for j in range(ncol)) + eol + eol.join(rows)
                + (eol if rng.random() < 0.7 else ""))
        p = tmp_path / f"f{f}.csv"
        p.write_bytes(text.encode())
        cols, _ = read_header(p)
        ref, issues = read_numeric_careful(p, cols)
        fast = parse_plain_csv(np.frombuffer(p.read_bytes(), np.uint8), len(cols))
        got, got_issues = read_numeric(p, cols)
        assert got_issues == issues, text
        if ref is not None:
            assert _bits_equal(got, ref), text
        if fast is None:
            refused += 1
            continue
        accepted += 1
        assert ref is not None and not issues, text
        assert _bits_equal(fast, ref), text
    assert accepted > 100 and refused > 100  # both paths exercised


def test_fast_parser_on_written_tracks_with_nan_runs(tmp_path):
    """Files as the writer makes them (%.6f, NaN runs, negative values, 2 px to 5e3 px)
    take the fast path and read exactly what the careful reader reads."""
    from threep_analysis.io._table import parse_plain_csv, read_header, read_numeric_careful

    rng = np.random.default_rng(3)
    n = 3000
    pts = {}
    for k, nm in enumerate(["pt1", "pt2", "pt3"]):
        a = rng.uniform(-50, 5000, size=(n, 2, 2)) * 10.0 ** rng.uniform(-3, 0, size=(n, 2, 2))
        a[rng.random(n) < 0.05, 0, :] = np.nan
        a[100 + 40 * k: 180 + 40 * k] = np.nan  # NaN runs
        pts[nm] = a
    p = tmp_path / "bigxypts.csv"
    write_xypts(p, pts)
    cols, _ = read_header(p)
    fast = parse_plain_csv(np.frombuffer(p.read_bytes(), np.uint8), len(cols))
    ref, issues = read_numeric_careful(p, cols)
    assert fast is not None and not issues
    assert _bits_equal(fast, ref)
    back = read_xypts(p)
    for nm in pts:
        assert _bits_equal(back[nm], _as_written(pts[nm]))
    # the same file with CRLF line ends and a UTF-8 BOM: same values
    q = tmp_path / "crlfxypts.csv"
    q.write_bytes(b"\xef\xbb\xbf" + p.read_bytes().replace(b"\n", b"\r\n"))
    back2 = read_xypts(q)
    for nm in pts:
        assert _bits_equal(back2[nm], back[nm])


@pytest.mark.parametrize("body,needle", [
    ("1,2,3\n1,x,3\n", "row 3, column pt1_Y"),
    ("1,2,3\n1,2,3,4\n", "row 3"),
    ("1,2,3\n1, 2 ,oops\n", "row 3, column pt1_Z"),
    ('1,2,3\n"1",2,3\n1,2,3\r\n4,5,zz\n', "row 5, column pt1_Z"),
])
def test_errors_are_the_careful_readers_after_fast_path_refuses(tmp_path, body, needle):
    p = tmp_path / "exyzpts.csv"
    p.write_text("pt1_X,pt1_Y,pt1_Z\n" + body)
    with pytest.raises(DataError, match=needle):
        read_xyzpts(p)


def test_nan_spellings_and_blank_lines_fast_path(tmp_path):
    from threep_analysis.io._table import parse_plain_csv

    text = "a,b,c\n1,,NaN\n\nnan,NAN,-2.5e1\r\n\r\n,,\n"
    a = parse_plain_csv(np.frombuffer(text.encode(), np.uint8), 3)
    assert a is not None and a.shape == (3, 3)
    assert a[0, 0] == 1.0 and np.isnan(a[0, 1:]).all()
    assert np.isnan(a[1, :2]).all() and a[1, 2] == -25.0 and np.isnan(a[2]).all()
    for refused in ("a\nNaX\n", "a\nNa\n", "a\n1\r2\n", "a\n-0\n", "a\n1e\n", "a\n.\n"):
        assert parse_plain_csv(np.frombuffer(refused.encode(), np.uint8), 1) is None, refused
