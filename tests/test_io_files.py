"""Files under a dataset and their contents (issue 20): the one resolver, bounded reading,
degenerate calibrations, ambiguous headers, ragged rows, absurd values, number spellings,
uneven force time steps and the same data counted twice.

Each test makes one bad input from the tiny valid dataset of io_helpers and asserts the
exact outcome in ``threep validate`` (file, location, message) and, where the case can
reach it, in ingest (exit code 2, the report, no output written).
"""

from __future__ import annotations

import ast
import logging
import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from io_helpers import make_good_dataset

from threep_analysis import pipeline
from threep_analysis.io.dataset import load_dataset, load_track
from threep_analysis.io.dlt import read_coefs, reconstruct, write_coefs
from threep_analysis.io.dltdv import read_xyzpts
from threep_analysis.io.errors import DataError
from threep_analysis.io.validate import errors_of, format_report, validate_dataset

LOC2D = "tracks/loc_tunnel_f030xypts.csv"
LOC3D = "tracks/loc_free_f050xyzpts.csv"
RES3D = "tracks/loc_free_f050xyzres.csv"
XY3D = "tracks/loc_free_f050xypts.csv"
DRAG = "force/drag_1.csv"
CAL = "calibration/rigDLTcoefs.csv"
SRC = Path(__file__).resolve().parents[1] / "src" / "threep_analysis"


@pytest.fixture
def good(tmp_path):
    return make_good_dataset(tmp_path / "ds")


def report(root) -> str:
    return format_report(validate_dataset(root), root)


def hits(root, file: str, needle: str, location: str | None = None) -> list:
    return [p for p in validate_dataset(root) if p.file == file and needle in p.message
            and (location is None or p.location == location)]


def ingest(root, tmp_path, capsys, experiment="locomotion") -> tuple[int, str, Path]:
    out = tmp_path / "out" / f"{experiment}.parquet"
    argv = (["ingest-forces", "--dataset", str(root), "--out", str(out)]
            if experiment == "forces" else
            ["ingest", "--dataset", str(root), "--experiment", experiment, "--out", str(out)])
    code = pipeline.main(argv)
    return code, capsys.readouterr().err, out


def assert_refused_by_ingest(root, tmp_path, capsys, *needles, experiment="locomotion"):
    code, err, out = ingest(root, tmp_path, capsys, experiment)
    assert code == 2, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    assert not out.exists()
    assert not out.parent.exists() or not any(out.parent.iterdir())  # no temporary left
    return err


# --- one resolver ----------------------------------------------------------------------


def test_sibling_xyzres_symlinked_to_etc_passwd_is_never_read(good, tmp_path, capsys):
    (good / RES3D).unlink()
    os.symlink("/etc/passwd", good / RES3D)
    text = report(good)
    assert "root:" not in text and "/bin/" not in text and "/etc/passwd" not in text
    p = hits(good, RES3D, "sibling xyzres file: path", None)
    assert p and "resolves outside the dataset folder" in p[0].message, text
    err = assert_refused_by_ingest(good, tmp_path, capsys, RES3D, "resolves outside")
    assert "root:" not in err and "/etc/passwd" not in err


def test_sibling_xypts_symlinked_outside_is_refused_not_ingested(good, tmp_path, capsys):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.copy(good / LOC2D, outside / "camsxypts.csv")
    os.symlink(outside / "camsxypts.csv", good / XY3D)
    assert hits(good, XY3D, "resolves outside the dataset folder")
    ds = load_dataset(good, validate=False)
    with pytest.raises(DataError, match="sibling xypts file of trial loc_free_f050"):
        load_track(ds, "loc_free_f050")
    assert_refused_by_ingest(good, tmp_path, capsys, XY3D, "resolves outside")


@pytest.mark.parametrize("name", ["trials.csv", "dataset.yaml"])
def test_dataset_files_symlinked_outside_are_refused(good, tmp_path, name):
    outside = tmp_path / f"outside_{name}"
    shutil.move(good / name, outside)
    os.symlink(outside, good / name)
    probs = validate_dataset(good)
    assert any(p.file == name and "resolves outside the dataset folder" in p.message
               and "not read" in p.message for p in probs), format_report(probs, good)
    with pytest.raises(DataError, match=f"{name}: path '{name}' resolves outside"):
        load_dataset(good, validate=False)


def test_calibration_symlinked_outside_is_refused(good, tmp_path, capsys):
    outside = tmp_path / "cal_outside.csv"
    shutil.move(good / CAL, outside)
    os.symlink(outside, good / CAL)
    assert [p for p in validate_dataset(good) if p.file == "dataset.yaml" and
            p.location == "key instruments.cameras.calibration" and
            "resolves outside the dataset folder" in p.message]
    assert_refused_by_ingest(good, tmp_path, capsys, "instruments.cameras.calibration",
                             "resolves outside")


def test_per_trial_calibration_symlinked_outside_is_refused(good, tmp_path):
    outside = tmp_path / "cal2.csv"
    shutil.copy(good / CAL, outside)
    os.symlink(outside, good / "calibration" / "otherDLTcoefs.csv")
    df = pd.read_csv(good / "trials.csv", dtype=str, keep_default_na=False)
    df["calibration"] = ""
    df.loc[df["trial"] == "loc_tunnel_f030", "calibration"] = "calibration/otherDLTcoefs.csv"
    df.to_csv(good / "trials.csv", index=False)
    assert [p for p in validate_dataset(good) if p.file == "trials.csv"
            and p.location == "row 2, column calibration"
            and "resolves outside the dataset folder" in p.message]
    ds = load_dataset(good, validate=False)
    with pytest.raises(DataError, match="resolves outside"):
        ds.calibration("loc_tunnel_f030")


def test_symlinked_folder_component_is_refused(good, tmp_path):
    """A symlink at a folder component (tracks/ -> outside) is caught like a file link."""
    outside = tmp_path / "outside_tracks"
    shutil.move(good / "tracks", outside)
    os.symlink(outside, good / "tracks")
    p = hits(good, "trials.csv", "resolves outside the dataset folder")
    assert {x.location for x in p} >= {"row 2, column file", "row 3, column file"}
    assert str(outside) not in report(good)  # the link's target is never echoed


def test_no_dataset_path_is_opened_around_the_resolver():
    """Static guard: in the io package, no path is built as ``<root> / <name>`` and opened
    outside io/paths.py; every reader gets a path the resolver returned."""
    bad = []
    for f in sorted((SRC / "io").glob("*.py")):
        if f.name == "paths.py":
            continue
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
                left = ast.unparse(node.left)
                if re.search(r"(^|\.)root$|dataset_dir|^raw$", left):
                    bad.append(f"{f.name}:{node.lineno}: {ast.unparse(node)}")
            if isinstance(node, ast.Call):
                fn = ast.unparse(node.func)
                if re.search(r"(^|\.)(loadtxt|genfromtxt|read_table)$", fn):
                    bad.append(f"{f.name}:{node.lineno}: {fn}")
    assert bad == []


# --- bounded reading ---------------------------------------------------------------------


@pytest.mark.parametrize("cam", ["1000000000", "1000000", "3", "99999999999999999999"])
def test_huge_camera_number_is_refused_before_allocation(good, cam):
    lines = (good / LOC2D).read_text().splitlines()
    lines[0] = lines[0].replace("pt3_cam2_Y", f"pt3_cam{cam}_Y")
    (good / LOC2D).write_text("\n".join(lines) + "\n")
    t0 = time.perf_counter()
    probs = validate_dataset(good)
    assert time.perf_counter() - t0 < 10
    text = format_report(probs, good)
    assert len(text) < 5000
    assert any(p.file == LOC2D and p.location == f"row 1, column pt3_cam{cam}_Y"[:60]
               or (p.file == LOC2D and "camera number" in p.message) for p in probs), text
    assert "instruments.cameras.count is 2" in text


def test_camera_numbers_start_at_one(good):
    (good / LOC2D).write_text("pt1_cam0_X,pt1_cam0_Y\n1,2\n3,4\n")
    p = hits(good, LOC2D, "camera numbers start at 1", "row 1, column pt1_cam0_X")
    assert p, report(good)


def test_sparse_2gb_file_is_refused_before_parsing(good):
    with open(good / LOC3D, "r+b") as fh:
        fh.truncate(2 * 2**30)  # sparse: no disk space used
    t0 = time.perf_counter()
    p = hits(good, LOC3D, "bytes, more than a table of 9 column(s) may need")
    assert p and time.perf_counter() - t0 < 10


def test_nul_bytes_are_refused(good):
    b = (good / LOC3D).read_bytes()
    head, rest = b.split(b"\n", 1)
    (good / LOC3D).write_bytes(head + b"\n" + rest[:40] + b"\x00" * 100 + rest[40:])
    assert hits(good, LOC3D, "binary content (NUL bytes)", "row 2")


def test_overlong_header_is_refused(good):
    (good / LOC3D).write_text("pt1_X," * 20000 + "\n1\n")
    assert hits(good, LOC3D, "header row longer than 65536 bytes", "row 1")


def test_repeated_problems_are_capped(good):
    lines = (good / LOC3D).read_text().splitlines()
    lines = [lines[0]] + ["oops,1,2,3,4,5,6,7,8"] * 2000
    (good / LOC3D).write_text("\n".join(lines) + "\n")
    probs = [p for p in validate_dataset(good) if p.file == LOC3D]
    assert len(probs) <= 4, probs
    assert any("and 1997 more like this" in p.message for p in probs)


# --- degenerate calibration --------------------------------------------------------------


def _cal(root, fn):
    c = read_coefs(root / CAL).copy()
    fn(c)
    write_coefs(root / CAL, c)


@pytest.mark.parametrize("edit,location,needle", [
    (lambda c: c.__setitem__((slice(None), 1), 0.0), "column 2",
     "camera 2: all 11 DLT coefficients are zero"),
    (lambda c: c.__setitem__((slice(4, 7), 0), c[0:3, 0] * 2.0), "column 1",
     "camera 1: degenerate DLT coefficients"),
    (lambda c: c.__setitem__((slice(None), 1), c[:, 0]), "",
     "cannot reconstruct a point"),
    (lambda c: c.__setitem__((slice(0, 8),), 0.0), "column 1", "degenerate DLT"),
])
def test_degenerate_calibration_is_refused(good, tmp_path, capsys, edit, location, needle):
    _cal(good, edit)
    assert hits(good, CAL, needle, location), report(good)
    assert_refused_by_ingest(good, tmp_path, capsys, CAL, needle)


def test_reconstruction_kernel_never_divides_by_zero():
    """Only L9-L11 non-zero: the least-squares point lies on the focal plane (den = 0)."""
    c = np.zeros((11, 2))
    c[8:11, 0] = [1e-3, 2e-3, 3e-3]
    c[8:11, 1] = [-2e-3, 1e-3, 5e-4]
    uv = np.array([[[10.0, 20.0], [30.0, 40.0]], [[0.0, 0.0], [0.0, 0.0]]])
    xyz, res = reconstruct(c, uv)  # no ZeroDivisionError
    assert xyz.shape == (2, 3) and res.shape == (2,)
    xyz0, res0 = reconstruct(np.zeros((11, 2)), uv)
    assert np.isnan(xyz0).all() and np.isnan(res0).all()


def test_calibration_reader_accepts_header_row_and_trailing_comma(good):
    ref = read_coefs(good / CAL)
    lines = (good / CAL).read_text().splitlines()
    (good / CAL).write_text("cam1,cam2,\n" + "\n".join(ln + "," for ln in lines) + "\n")
    np.testing.assert_array_equal(read_coefs(good / CAL), ref)
    assert errors_of(validate_dataset(good)) == []


# --- ambiguous headers, ragged rows ------------------------------------------------------


def test_two_columns_for_one_coordinate_are_refused(good):
    lines = (good / LOC3D).read_text().splitlines()
    lines[0] = lines[0].replace("pt2_Y", "pt1_y")
    (good / LOC3D).write_text("\n".join(lines) + "\n")
    p = hits(good, LOC3D, "ambiguous header: 'pt1_Y' and 'pt1_y' both give coordinate Y of "
             "point 'pt1'", "row 1, columns 2 and 5")
    assert p, report(good)


def test_x_and_u_for_one_image_coordinate_are_refused(good):
    lines = (good / LOC2D).read_text().splitlines()
    lines[0] = lines[0].replace("pt2_cam1_X", "pt1_cam1_U")
    (good / LOC2D).write_text("\n".join(lines) + "\n")
    assert hits(good, LOC2D, "'pt1_cam1_X' and 'pt1_cam1_U' both give image x in camera 1")


@pytest.mark.parametrize("where", ["mid", "last"])
def test_row_with_fewer_cells_is_refused(good, tmp_path, capsys, where):
    lines = (good / LOC2D).read_text().splitlines()
    k = 5 if where == "mid" else len(lines) - 1
    lines[k] = ",".join(lines[k].split(",")[:-2])
    (good / LOC2D).write_text("\n".join(lines) + "\n")
    p = hits(good, LOC2D, "10 cells but the header has 12 columns", f"row {k + 1}")
    assert p, report(good)
    assert_refused_by_ingest(good, tmp_path, capsys, LOC2D, f"row {k + 1}")


def test_row_with_more_cells_is_refused(good):
    lines = (good / LOC3D).read_text().splitlines()
    lines[3] += ",1.0"
    (good / LOC3D).write_text("\n".join(lines) + "\n")
    assert hits(good, LOC3D, "10 cells but the header has 9 columns", "row 4")


def test_trailing_comma_variants(tmp_path):
    p = tmp_path / "axyzpts.csv"
    p.write_text("pt1_X,pt1_Y,pt1_Z,\n1,2,3\n4,5,6,\n")  # header has it, one row lacks it
    np.testing.assert_array_equal(read_xyzpts(p)["pt1"], [[1, 2, 3], [4, 5, 6]])
    p.write_text("pt1_X,pt1_Y,pt1_Z,\n1,2,3,9\n")
    with pytest.raises(DataError, match="row 2, column 4: value '9' in a column without a "
                       "header name"):
        read_xyzpts(p)
    p.write_text("pt1_X,pt1_Y,pt1_Z\n1,2,3,\n")  # the header lacks it: more cells
    with pytest.raises(DataError, match="row 2: 4 cells but the header has 3 columns"):
        read_xyzpts(p)


# --- non-finite, absurd, odd number spellings --------------------------------------------


@pytest.mark.parametrize("value,needle", [
    ("Inf", "infinite value 'Inf'"),
    ("-inf", "infinite value '-inf'"),
    ("1e400", "number '1e400' is out of range"),
    ("1_0", "not a number: '1_0'"),
    ("infinity", "infinite value 'infinity'"),
    ("nAn", "not a number: 'nAn'"),
    ("\u0661\u0660", "not a number: '\u0661\u0660'"),
    ("0x10", "not a number: '0x10'"),
    ("1e5e3", "not a number"),
    ("+-1", "not a number"),
])
def test_odd_cells_in_a_track_are_refused(good, tmp_path, capsys, value, needle):
    lines = (good / LOC3D).read_text().splitlines()
    cells = lines[4].split(",")
    cells[1] = value
    lines[4] = ",".join(cells)
    (good / LOC3D).write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert hits(good, LOC3D, needle, "row 5, column pt1_Y"), report(good)
    assert_refused_by_ingest(good, tmp_path, capsys, LOC3D, "row 5, column pt1_Y")


@pytest.mark.parametrize("value", ["1_000", "infinity", "\u0661\u0660\u0660\u0660", "0x3e8",
                                   "1e400", "NaN"])
def test_odd_number_in_trials_csv_is_refused_and_never_nan_at_ingest(good, value):
    df = pd.read_csv(good / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[df["trial"] == "stop_tunnel_1", "rate_hz"] = value
    df.to_csv(good / "trials.csv", index=False, encoding="utf-8")
    probs = [p for p in validate_dataset(good) if p.file == "trials.csv"
             and p.location == "row 4, column rate_hz"]
    assert probs, report(good)
    assert "not a number" in probs[0].message or "rate_hz" in probs[0].message


def test_force_inf_is_refused(good, tmp_path, capsys):
    lines = (good / DRAG).read_text().splitlines()
    cells = lines[10].split(",")
    cells[1] = "inf"
    lines[10] = ",".join(cells)
    (good / DRAG).write_text("\n".join(lines) + "\n")
    assert hits(good, DRAG, "infinite value 'inf'", "row 11, column force_mN")
    assert_refused_by_ingest(good, tmp_path, capsys, DRAG, "row 11, column force_mN",
                             experiment="forces")


def _set_cell(path, row, col, value):
    lines = path.read_text().splitlines()
    cells = lines[row - 1].split(",")
    cells[col] = value
    lines[row - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def test_absurd_pixel_coordinate_is_refused(good, tmp_path, capsys):
    _set_cell(good / LOC2D, 7, 0, "-5000000.0")
    assert hits(good, LOC2D, "value -5e+06 px is outside [-100000, 100000]",
                "row 7, column pt1_cam1_X"), report(good)
    assert_refused_by_ingest(good, tmp_path, capsys, LOC2D, "row 7, column pt1_cam1_X")


def test_image_y_far_outside_the_declared_image_is_refused(good):
    _set_cell(good / LOC2D, 7, 1, "5000.0")  # image height 1024 px
    assert hits(good, LOC2D, "outside [-1024, 2048] (far outside camera 1's image of height "
                "1024 px", "row 7, column pt1_cam1_Y"), report(good)


def test_absurd_mm_coordinate_is_refused(good):
    _set_cell(good / LOC3D, 3, 2, "1e12")
    assert hits(good, LOC3D, "outside [-100000, 100000]", "row 3, column pt1_Z")


# --- force traces: uneven time steps -----------------------------------------------------


def _drop_force_rows(root, rows):
    df = pd.read_csv(root / DRAG)
    df.drop(index=rows).to_csv(root / DRAG, index=False, float_format="%.9g")
    return len(df)


def test_few_dropped_samples_are_accepted_with_a_warning(good, tmp_path, capsys, caplog):
    _drop_force_rows(good, [50, 300, 301])
    probs = validate_dataset(good)
    assert errors_of(probs) == [], format_report(probs, good)
    w = [p for p in probs if p.file == DRAG and p.level == "warning"]
    assert len(w) == 1 and w[0].location == "row 52, column time_s"
    assert "2 gap(s) in the time column, about 3 dropped sample(s)" in w[0].message
    text = format_report(probs, good)
    assert "dataset is valid (no problems found, 1 warning)" in text
    assert "warning: force/drag_1.csv, row 52, column time_s" in text
    with caplog.at_level(logging.WARNING):
        code, err, out = ingest(good, tmp_path, capsys, "forces")
    assert code == 0 and out.exists()
    assert any("drag_1.csv" in r.getMessage() and "dropped sample" in r.getMessage()
               for r in caplog.records)


def _repeat_force_rows(root, rows, change_force=False):
    """Write the rows ``rows`` of the drag trace twice (a DAQ repeating a buffered sample);
    ``change_force``: the repeat has the same time but another force."""
    df = pd.read_csv(root / DRAG)
    rep = df.loc[rows].copy()
    if change_force:
        rep["force_mN"] += 1.0
    pd.concat([df, rep]).sort_index(kind="stable").to_csv(root / DRAG, index=False,
                                                           float_format="%.9g")
    return df


def test_exactly_repeated_force_rows_are_dropped_with_a_warning(good, tmp_path, capsys, caplog):
    """Two rows written twice (same time, same values): valid with one warning naming the
    first repeat; ingest reads the original trace (the repeats dropped)."""
    orig = _repeat_force_rows(good, [40, 200])
    probs = validate_dataset(good)
    assert errors_of(probs) == [], format_report(probs, good)
    w = [p for p in probs if p.file == DRAG and p.level == "warning"]
    assert len(w) == 1 and w[0].location == "row 43, column time_s", w
    assert w[0].message.startswith("2 row(s) repeat the previous row exactly")
    with caplog.at_level(logging.WARNING):
        code, err, out = ingest(good, tmp_path, capsys, "forces")
    assert code == 0, err
    got = pd.read_parquet(out)
    drag = got[got["trial"] == "drag_1"].reset_index(drop=True)
    assert len(drag) == len(orig)
    assert np.allclose(drag["force_mN"], orig["force_mN"], rtol=1e-8, atol=1e-9)


def test_repeated_time_with_another_value_is_refused(good):
    """Same time, another force: which sample is right cannot be told: refused."""
    _repeat_force_rows(good, [40], change_force=True)
    p = [x for x in validate_dataset(good) if x.file == DRAG and x.level == "error"]
    assert len(p) == 1 and p[0].location == "row 43, column time_s", p
    assert "time not strictly increasing (duplicated" in p[0].message


def test_many_repeated_force_rows_are_refused(good):
    """More repeats than 1 % of the samples: refused by the time check."""
    n = len(pd.read_csv(good / DRAG))
    _repeat_force_rows(good, list(range(10, 10 + n // 50)))
    p = [x for x in validate_dataset(good) if x.file == DRAG and x.level == "error"]
    assert len(p) == 1 and "duplicated" in p[0].message, p


def test_threep_validate_exits_0_with_a_warning_and_1_with_an_error(good, capsys):
    from threep_analysis.cli import main

    _drop_force_rows(good, [50])
    assert main(["validate", str(good)]) == 0
    out = capsys.readouterr().out
    assert "dataset is valid (no problems found, 1 warning)" in out
    assert "warning: force/drag_1.csv, row 52, column time_s: 1 gap(s)" in out
    _drop_force_rows(good, list(range(100, 104)))
    assert main(["validate", str(good)]) == 1  # bad data: exit 1 (cli.EXIT_BAD_DATA)
    assert "1 problem found" in capsys.readouterr().err


@pytest.mark.parametrize("rows,needle", [
    (list(range(100, 104)), "longest 5 sampling intervals"),  # one long gap
    (list(range(20, 480, 20)), "23 gap(s)"),  # too many dropped samples (> 1 %)
])
def test_many_or_long_gaps_are_refused(good, tmp_path, capsys, rows, needle):
    _drop_force_rows(good, rows)
    p = [x for x in validate_dataset(good) if x.file == DRAG and x.level == "error"
         and needle in x.message and "re-export the trace" in x.message]
    assert p, report(good)
    assert_refused_by_ingest(good, tmp_path, capsys, DRAG, needle, experiment="forces")


def test_uneven_time_steps_are_refused(good):
    df = pd.read_csv(good / DRAG)
    t = df["time_s"].to_numpy().copy()
    dt = t[1] - t[0]
    t[1::4] += 0.3 * dt  # steps of 1.3 and 0.7 intervals around every 4th sample
    df["time_s"] = t
    df.to_csv(good / DRAG, index=False, float_format="%.9g")
    assert [p for p in validate_dataset(good) if p.file == DRAG and p.level == "error"
            and p.location == "row 3, column time_s"
            and "250 uneven step(s) beyond +-25%" in p.message], report(good)


# --- the same data counted twice ---------------------------------------------------------


def test_hard_linked_copy_is_refused(good):
    os.link(good / LOC3D, good / "tracks" / "copy_of_freexyzpts.csv")
    df = pd.read_csv(good / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[df["trial"] == "stop_tunnel_1", "file"] = "tracks/copy_of_freexyzpts.csv"
    df.to_csv(good / "trials.csv", index=False)
    p = hits(good, "trials.csv", "of trial 'stop_tunnel_1' is the same data as "
             f"'{LOC3D}' (a link or copy by link), also used by trial 'loc_free_f050' (row 3)",
             "row 4, column file")
    assert p, report(good)


def test_symlink_to_another_trials_file_is_refused(good):
    os.symlink("loc_free_f050xyzpts.csv", good / "tracks" / "aliasxyzpts.csv")
    df = pd.read_csv(good / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[df["trial"] == "stop_tunnel_1", "file"] = "tracks/aliasxyzpts.csv"
    df.to_csv(good / "trials.csv", index=False)
    assert hits(good, "trials.csv", "also used by trial 'loc_free_f050' (row 3)",
                "row 4, column file"), report(good)


def test_an_accepted_dropped_sample_does_not_shift_the_friction_analysis(good):
    """The friction estimators use time_s itself: dropping one sample (accepted with a
    warning) leaves the per-cycle peak times where they were."""
    from threep_analysis.io.forces import read_force
    from threep_analysis.measure.friction import cycle_peak_set

    pull = good / "force" / "pull_f080.csv"
    full = read_force(pull, rate_hz=2000.0)
    ref = cycle_peak_set(full["time_s"].to_numpy(), full["force_mN"].to_numpy(), 80.0)
    df = pd.read_csv(pull)
    k = int(np.argmin(df["force_mN"].to_numpy()[100:200])) + 100  # a quiet sample
    df.drop(index=[k]).to_csv(pull, index=False, float_format="%.9g")
    cut = read_force(pull, rate_hz=2000.0)  # accepted (warning)
    got = cycle_peak_set(cut["time_s"].to_numpy(), cut["force_mN"].to_numpy(), 80.0)
    assert ref.time_s.size > 3
    np.testing.assert_array_equal(got.time_s, ref.time_s)
    np.testing.assert_array_equal(got.force_mN, ref.force_mN)


def test_line_end_and_trailing_comma_variants_read_the_same(tmp_path):
    """\\n, \\r\\n, lone \\r (classic Mac) and a trailing comma give the same values, in
    tracks and in force traces."""
    from threep_analysis.io.forces import read_force

    ref = [[1.5, 2.0, -3.25], [4.0, np.nan, 6.0]]
    for i, text in enumerate(["pt1_X,pt1_Y,pt1_Z\n1.5,2,-3.25\n4,NaN,6\n",
                              "pt1_X,pt1_Y,pt1_Z\r\n1.5,2,-3.25\r\n4,,6\r\n",
                              "pt1_X,pt1_Y,pt1_Z\r1.5,2,-3.25\r4,nan,6\r",
                              "pt1_X,pt1_Y,pt1_Z,\n1.5,2,-3.25,\n4,NaN,6,\n"]):
        p = tmp_path / f"v{i}xyzpts.csv"
        p.write_bytes(text.encode())
        np.testing.assert_array_equal(read_xyzpts(p)["pt1"], ref)
    f = tmp_path / "f.csv"
    f.write_text("time_s,force_mN,\n0,1.5,\n0.001,2.5,\n0.002,3,\n")
    df = read_force(f, rate_hz=1000.0)
    assert list(df.columns) == ["time_s", "force_mN"]
    np.testing.assert_array_equal(df["force_mN"].to_numpy(), [1.5, 2.5, 3.0])
