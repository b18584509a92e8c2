"""Validation matrix: each test breaks one thing in the good dataset and checks the report."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml
from io_helpers import make_good_dataset

from threep_analysis.io.dlt import read_coefs, write_coefs
from threep_analysis.io.dltdv import read_xypts, write_xypts
from threep_analysis.io.validate import Problem, format_report, validate_dataset

# ---------------------------------------------------------------- editing helpers


def _trials(root) -> pd.DataFrame:
    return pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)


def _save_trials(root, df: pd.DataFrame) -> None:
    df.to_csv(root / "trials.csv", index=False)


def _set(root, trial: str, col: str, value: str) -> None:
    df = _trials(root)
    df.loc[df["trial"] == trial, col] = value
    _save_trials(root, df)


def _meta(root) -> dict:
    return yaml.safe_load((root / "dataset.yaml").read_text())


def _save_meta(root, meta: dict) -> None:
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def _edit_lines(path, fn) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")


LOC2D = "tracks/loc_tunnel_f030xypts.csv"
LOC3D = "tracks/loc_free_f050xyzpts.csv"
DRAG = "force/drag_1.csv"
PULL = "force/pull_f080.csv"
CAL = "calibration/rigDLTcoefs.csv"

# ---------------------------------------------------------------- the breakages
# each: (id, breaker(root), expected file substring, expected message substring)


def _yaml_syntax(r):
    (r / "dataset.yaml").write_text("format_version: 1\nname: [unclosed\nunits: {length: mm}\n")


def _del_key(*keys):
    def f(r):
        m = _meta(r)
        cur = m
        for k in keys[:-1]:
            cur = cur[k]
        del cur[keys[-1]]
        _save_meta(r, m)
    return f


def _set_key(value, *keys):
    def f(r):
        m = _meta(r)
        cur = m
        for k in keys[:-1]:
            cur = cur[k]
        cur[keys[-1]] = value
        _save_meta(r, m)
    return f


def _drop_col(col):
    def f(r):
        _save_trials(r, _trials(r).drop(columns=[col]))
    return f


def _rename_col(old, new):
    def f(r):
        _save_trials(r, _trials(r).rename(columns={old: new}))
    return f


def _dup_id(r):
    df = _trials(r)
    df.loc[1, "trial"] = df.loc[0, "trial"]
    _save_trials(r, df)


def _symlink_out(r):
    outside = r.parent / "outside_xyzpts"
    outside.mkdir()
    shutil.copy(r / LOC3D, outside / "elsewherexyzpts.csv")
    os.symlink(outside / "elsewherexyzpts.csv", r / "tracks" / "linkxyzpts.csv")
    _set(r, "loc_free_f050", "file", "tracks/linkxyzpts.csv")


def _header_replace(path, old, new):
    def f(r):
        _edit_lines(r / path, lambda ls: [ls[0].replace(old, new, 1)] + ls[1:])
    return f


def _uneven_cams(r):
    pts = read_xypts(r / LOC2D)
    # write two files' worth of columns by hand: pt1 with 2 cams, pt2/pt3 with 1 cam
    cols, data = [], []
    for k, (nm, a) in enumerate(pts.items()):
        n_c = 2 if k == 0 else 1
        for c in range(n_c):
            cols += [f"{nm}_cam{c + 1}_X", f"{nm}_cam{c + 1}_Y"]
            data += [a[:, c, 0], a[:, c, 1]]
    pd.DataFrame(np.column_stack(data), columns=cols).to_csv(r / LOC2D, index=False)


def _cell(path, row, col, value):
    """Set data row ``row`` (0-based) column ``col`` (0-based) of a CSV to ``value``."""
    def f(r):
        def g(ls):
            cells = ls[row + 1].split(",")
            cells[col] = value
            ls[row + 1] = ",".join(cells)
            return ls
        _edit_lines(r / path, g)
    return f


def _all_nan_point(r):
    pts = read_xypts(r / LOC2D)
    pts["pt3"][:] = np.nan
    write_xypts(r / LOC2D, pts)


def _truncate(path, n_rows):
    def f(r):
        _edit_lines(r / path, lambda ls: ls[: n_rows + 1])
    return f


def _cal_rows(r):
    _edit_lines(r / CAL, lambda ls: ls[:10])


def _cal_one_cam(r):
    write_coefs(r / CAL, read_coefs(r / CAL)[:, :1])


def _cal_swapped(r):
    write_coefs(r / CAL, read_coefs(r / CAL)[:, ::-1])


def _force_col(path, col, fn):
    def f(r):
        df = pd.read_csv(r / path)
        df[col] = fn(df[col].to_numpy(dtype=float).copy())
        df.to_csv(r / path, index=False, float_format="%.9g", na_rep="NaN")
    return f


def _swap_rows(a):
    a[[10, 11]] = a[[11, 10]]
    return a


def _dup_time(a):
    a[31] = a[30]
    return a


def _overload(a):
    a[100:103] = 650.0
    return a


def _nan_force(a):
    a[7] = np.nan
    return a


def _xyz_scale(factor):
    def f(r):
        from threep_analysis.io.dltdv import read_xyzpts, write_xyzpts

        pts = read_xyzpts(r / LOC3D)
        write_xyzpts(r / LOC3D, {k: v * factor for k, v in pts.items()})
    return f


STOP = "tracks/stop_tunnel_1xyzpts.csv"


def _stop_scale(factor):
    """The stopping track in another unit, written with enough digits for it."""
    def f(r):
        from threep_analysis.io.dltdv import read_xyzpts

        pts = read_xyzpts(r / STOP)
        pd.DataFrame(pts["pt1"] * factor, columns=["pt1_X", "pt1_Y", "pt1_Z"]).to_csv(
            r / STOP, index=False, float_format="%.10g")
    return f


def sweep_xyz_trial(r, factor=1.0):
    """Add a transmission_sweep trial with a 3-D output track (two markers moving by
    the stroke eq. 3 gives for the declared robot at full drive), lengths x ``factor``."""
    from threep_analysis.io.dltdv import write_xyzpts
    from threep_analysis.model.kinematics import output_displacement_mm

    m = _meta(r)
    m["points"]["transmission_sweep"] = {"output_front": "pt1", "output_rear": "pt2"}
    _save_meta(r, m)
    t = np.arange(200) / 400.0
    rob = m["robot"]
    li = rob["input_amplitude_um"] * 1e-3 * 0.5 * (1 - np.cos(2 * np.pi * 20.0 * t))
    lo = output_displacement_mm(li, rob["link_length_mm"], rob["alpha0_deg"])
    front = np.column_stack([8.0 + lo, np.zeros_like(t), np.full_like(t, 2.0)])
    rear = np.column_stack([-8.0 - lo, np.zeros_like(t), np.full_like(t, 2.0)])
    rel = "tracks/sweep_f020xyzpts.csv"
    write_xyzpts(r / rel, {"pt1": front * factor, "pt2": rear * factor})
    df = _trials(r)
    row = {c: "" for c in df.columns}
    row.update(trial="sweep_f020", experiment="transmission_sweep", setup="bench",
               frequency_hz="20", amplitude="1", rate_hz="400", file=rel)
    _save_trials(r, pd.concat([df, pd.DataFrame([row])], ignore_index=True))


def _sweep_xyz(factor):
    return lambda r: sweep_xyz_trial(r, factor)


def _cal_metres(r):
    """A calibration made with the wand in metres: lab point x_m = x_mm / 1000."""
    c = read_coefs(r / CAL).copy()
    for rows in ((0, 1, 2), (4, 5, 6), (8, 9, 10)):
        c[list(rows)] *= 1e3
    write_coefs(r / CAL, c)


def _yaml_dup_key(r):
    text = (r / "dataset.yaml").read_text()
    (r / "dataset.yaml").write_text(text + "name: again\n")


def _three_cams(r):
    pts = read_xypts(r / LOC2D)
    write_xypts(r / LOC2D, {k: np.concatenate([v, v[:, :1]], axis=1) for k, v in pts.items()})


def _bench_two_cams(r):
    p = r / "bench/bench_f010xypts.csv"
    pts = read_xypts(p)
    write_xypts(p, {k: np.concatenate([v, v], axis=1) for k, v in pts.items()})


def _not_a_folder(r):
    shutil.rmtree(r)
    r.write_text("not a folder")


# --- files and their contents (issue 20; more in tests/test_io_files.py) ---------------

RES3D = "tracks/loc_free_f050xyzres.csv"


def _link_out(rel, target=None):
    """Replace ``rel`` by a symlink to a copy outside the dataset (or to ``target``)."""
    def f(r):
        dst = r / rel
        if target is None:
            out = r.parent / ("outside_" + dst.name)
            shutil.move(dst, out)
        else:
            out = target
            dst.unlink()
        os.symlink(out, dst)
    return f


def _sibling_xypts_out(r):
    out = r.parent / "outside_camsxypts.csv"
    shutil.copy(r / LOC2D, out)
    os.symlink(out, r / "tracks" / "loc_free_f050xypts.csv")


def _folder_out(r):
    out = r.parent / "outside_force"
    shutil.move(r / "force", out)
    os.symlink(out, r / "force")


def _sparse(rel, size):
    def f(r):
        with open(r / rel, "r+b") as fh:
            fh.truncate(size)
    return f


def _nul(rel):
    def f(r):
        b = (r / rel).read_bytes()
        head, rest = b.split(b"\n", 1)
        (r / rel).write_bytes(head + b"\n" + b"\x00" * 64 + rest)
    return f


def _cal_edit(fn):
    def f(r):
        c = read_coefs(r / CAL).copy()
        fn(c)
        write_coefs(r / CAL, c)
    return f


def _zero_cam2(c):
    c[:, 1] = 0.0


def _same_cams(c):
    c[:, 1] = c[:, 0]


def _row_cells(path, row, keep):
    """Keep the first ``keep`` cells of data row ``row`` (0-based), or add cells (< 0)."""
    def f(r):
        def g(ls):
            cells = ls[row + 1].split(",")
            ls[row + 1] = ",".join(cells[:keep] if keep > 0 else cells + ["1.0"] * -keep)
            return ls
        _edit_lines(r / path, g)
    return f


def _drop_force(rows):
    def f(r):
        df = pd.read_csv(r / DRAG)
        df.drop(index=rows).to_csv(r / DRAG, index=False, float_format="%.9g")
    return f


def _hard_link(r):
    os.link(r / LOC3D, r / "tracks" / "samexyzpts.csv")
    _set(r, "stop_tunnel_1", "file", "tracks/samexyzpts.csv")


def _alias_link(r):
    os.symlink("loc_free_f050xyzpts.csv", r / "tracks" / "aliasxyzpts.csv")
    _set(r, "stop_tunnel_1", "file", "tracks/aliasxyzpts.csv")


FILE_CASES = [
    ("sibling_xyzres_to_etc_passwd", _link_out(RES3D, "/etc/passwd"), RES3D,
     "sibling xyzres file: path 'tracks/loc_free_f050xyzres.csv' resolves outside"),
    ("sibling_xypts_symlink_out", _sibling_xypts_out, "tracks/loc_free_f050xypts.csv",
     "resolves outside the dataset folder"),
    ("trials_csv_symlink_out", _link_out("trials.csv"), "trials.csv", "resolves outside"),
    ("dataset_yaml_symlink_out", _link_out("dataset.yaml"), "dataset.yaml", "resolves outside"),
    ("calibration_symlink_out", _link_out(CAL), "dataset.yaml", "resolves outside"),
    ("folder_symlink_out", _folder_out, "trials.csv", "resolves outside"),
    ("header_camera_1e9", _header_replace(LOC2D, "pt3_cam2_Y", "pt3_cam1000000000_Y"), LOC2D,
     "camera number 1000000000 but dataset.yaml instruments.cameras.count is 2"),
    ("header_only_cam0", lambda r: (r / LOC2D).write_text("pt1_cam0_X,pt1_cam0_Y\n1,2\n"),
     LOC2D, "camera numbers start at 1"),
    ("sparse_2gb_track", _sparse(LOC3D, 2 * 2**30), LOC3D, "more than a table of 9 column(s)"),
    ("nul_bytes_in_track", _nul(LOC2D), LOC2D, "binary content (NUL bytes)"),
    ("calibration_all_zero_camera", _cal_edit(_zero_cam2), CAL,
     "column 2: camera 2: all 11 DLT coefficients are zero"),
    ("calibration_identical_cameras", _cal_edit(_same_cams), CAL,
     "cannot reconstruct a point"),
    ("header_two_columns_one_coordinate", _header_replace(LOC3D, "pt2_Y", "pt1_y"), LOC3D,
     "ambiguous header: 'pt1_Y' and 'pt1_y'"),
    ("row_fewer_cells_mid", _row_cells(LOC3D, 5, 7), LOC3D,
     "row 7: 7 cells but the header has 9 columns"),
    ("row_fewer_cells_last", _row_cells(LOC2D, 59, 11), LOC2D,
     "row 61: 11 cells but the header has 12 columns"),
    ("row_more_cells", _row_cells(LOC3D, 2, -1), LOC3D, "row 4: 10 cells"),
    ("cell_inf", _cell(LOC3D, 4, 2, "Inf"), LOC3D, "row 6, column pt1_Z: infinite value"),
    ("cell_1e400", _cell(LOC3D, 4, 2, "1e400"), LOC3D, "row 6, column pt1_Z: number '1e400'"),
    ("cell_minus_5e6_px", _cell(LOC2D, 4, 0, "-5000000"), LOC2D,
     "row 6, column pt1_cam1_X: value -5e+06 px"),
    ("cell_digit_separator", _cell(LOC3D, 4, 2, "1_0"), LOC3D, "not a number: '1_0'"),
    ("cell_arabic_digits", _cell(LOC3D, 4, 2, "\u0661\u0662"), LOC3D, "not a number"),
    ("force_inf", _cell(DRAG, 9, 1, "-inf"), DRAG, "row 11, column force_mN: infinite"),
    ("force_many_gaps", _drop_force(list(range(20, 480, 20))), DRAG, "23 gap(s)"),
    ("trials_rate_infinity", lambda r: _set(r, "stop_tunnel_1", "rate_hz", "infinity"),
     "trials.csv", "row 4, column rate_hz: not a number: 'infinity'"),
    ("file_hard_linked_copy", _hard_link, "trials.csv",
     "is the same data as 'tracks/loc_free_f050xyzpts.csv'"),
    ("file_symlink_alias", _alias_link, "trials.csv", "also used by trial 'loc_free_f050'"),
]


def _yaml_text(old, new):
    """Replace text in dataset.yaml (for spellings yaml.safe_dump would not write)."""
    def f(r):
        p = r / "dataset.yaml"
        text = p.read_text()
        assert old in text, old
        p.write_text(text.replace(old, new, 1))
    return f


def _rename_key(new, *keys):
    def f(r):
        m = _meta(r)
        cur = m
        for k in keys[:-1]:
            cur = cur[k]
        cur[new] = cur.pop(keys[-1])
        _save_meta(r, m)
    return f


ALIAS_BOMB = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]\n" for k in range(1, 10))
"""The billion-laughs alias bomb: ``*a9`` expands to 9^10 scalars."""


def _alias_bomb(r):
    text = (r / "dataset.yaml").read_text().replace("name: io-test", "name: *a9")
    (r / "dataset.yaml").write_text(ALIAS_BOMB + text)


def _deep_nesting(r):
    with (r / "dataset.yaml").open("a") as fh:
        fh.write("deep: " + "[" * 3000 + "]" * 3000 + "\n")


def _too_large(r):
    with (r / "dataset.yaml").open("a") as fh:
        fh.write("# " + "x" * 1_100_000 + "\n")


def _rate_doubled(r):
    """A second trial of condition (locomotion, tunnel, 30 Hz, 1) with twice the rate."""
    src = r / LOC2D
    shutil.copy(src, src.with_name("loc_tunnel_f030bxypts.csv"))
    df = _trials(r)
    row = df[df["trial"] == "loc_tunnel_f030"].copy()
    row["trial"], row["file"] = "loc_tunnel_f030b", "tracks/loc_tunnel_f030bxypts.csv"
    row2 = row.copy()
    row2["trial"], row2["file"] = "loc_tunnel_f030c", "tracks/loc_tunnel_f030cxypts.csv"
    shutil.copy(src, src.with_name("loc_tunnel_f030cxypts.csv"))
    row2["rate_hz"] = "1200"
    _save_trials(r, pd.concat([df, row, row2], ignore_index=True))


# --- spreadsheet re-saves (issue 22; the readable variants: tests/test_io_dialects.py) ---


def _resave(rel, sep=";", decimal_comma=True, encode=lambda t: t.encode("utf-8"), dot=None):
    """Re-save ``rel`` as a spreadsheet would; ``dot=(row, col)`` writes that cell of the
    decimal-comma file as ``1.500`` (a thousands separator, or 1.5?)."""
    from io_helpers import spreadsheet_export

    def f(r):
        text = spreadsheet_export((r / rel).read_text(), sep, decimal_comma, "\r\n")
        if dot is not None:
            lines = text.split("\r\n")
            cells = lines[dot[0]].split(sep)
            cells[dot[1]] = "1.500"
            lines[dot[0]] = sep.join(cells)
            text = "\r\n".join(lines)
        (r / rel).write_bytes(encode(text))
    return f


def _cp1252(rel):
    """The file as a spreadsheet's plain 'CSV' writes it in Windows-1252 (a micro sign)."""
    def f(r):
        text = (r / rel).read_text().replace("force_mN", "force_\u00b5N", 1)
        (r / rel).write_bytes(text.encode("cp1252"))
    return f


def _fraction_amplitude(then):
    def f(r):
        _set(r, "bench_f010", "amplitude", "0.75")
        then(r)
    return f


DIALECT_CASES = [
    ("track_decimal_comma_comma_separated", _resave(LOC3D, sep=","), LOC3D,
     "decimal commas in a ','-separated file cannot be told from the separators"),
    ("force_decimal_comma_comma_separated", _resave(DRAG, sep=","), DRAG,
     "save with '.' decimals or ';' separators"),
    ("trials_decimal_comma_comma_separated",
     _fraction_amplitude(_resave("trials.csv", sep=",")), "trials.csv",
     "a decimal comma in a ','-separated file?"),
    ("calibration_decimal_comma_comma_separated", _resave(CAL, sep=","), CAL,
     "no coefficient has a decimal point: decimal commas in a ','-separated file"),
    ("track_point_in_decimal_comma_file", _resave(LOC3D, dot=(5, 1)), LOC3D,
     "row 6, column pt1_Y: '1.500' has a '.' but this file writes decimals with ','"),
    ("trials_point_in_decimal_comma_file",
     _fraction_amplitude(_resave("trials.csv", dot=(3, 5))), "trials.csv",
     "row 4, column rate_hz: '1.500' has a '.' but this file writes decimals with ','"),
    ("calibration_point_in_decimal_comma_file", _resave(CAL, dot=(2, 0)), CAL,
     "row 3, column 1: '1.500' has a '.'"),
    ("track_utf16_without_bom", _resave(LOC2D, sep="\t", decimal_comma=False,
                                        encode=lambda t: t.encode("utf-16-le")), LOC2D,
     "row 1: UTF-16 text without a byte-order mark (every other byte is NUL); save as "
     "'CSV UTF-8'"),
    ("force_windows_code_page", _cp1252(DRAG), DRAG,
     "row 1: not UTF-8 text (byte 14 of the header; a spreadsheet's 'CSV' in a Windows "
     "code page? save as 'CSV UTF-8')"),
]


NAN, INF = float("nan"), float("inf")

CASES = [
    ("dataset_yaml_missing", lambda r: (r / "dataset.yaml").unlink(), "dataset.yaml", "missing"),
    ("trials_csv_missing", lambda r: (r / "trials.csv").unlink(), "trials.csv", "missing"),
    ("not_a_folder", _not_a_folder, "ds", "not a folder"),
    ("yaml_syntax_error", _yaml_syntax, "dataset.yaml", "YAML syntax error"),
    ("yaml_duplicate_key", _yaml_dup_key, "dataset.yaml", "duplicate key 'name'"),
    ("yaml_missing_robot", _del_key("robot"), "dataset.yaml", "missing required key"),
    ("yaml_missing_robot_mass", _del_key("robot", "mass_mg"), "dataset.yaml",
     "missing required key"),
    ("yaml_units_missing", _del_key("units"), "dataset.yaml", "missing required key"),
    ("yaml_units_inch", _set_key("in", "units", "length"), "dataset.yaml",
     "key units.length: must be one of 'm', 'cm', 'mm', got 'in'"),
    ("yaml_units_um", _set_key("um", "units", "length"), "dataset.yaml",
     "must be one of 'm', 'cm', 'mm'"),
    ("yaml_units_newton", _set_key("N", "units", "force"), "dataset.yaml", "must be 'mN'"),
    ("yaml_mass_not_number", _set_key("heavy", "robot", "mass_mg"), "dataset.yaml",
     "must be of type number"),
    ("yaml_top_left_no_height", lambda r: (_del_key("instruments", "cameras", "image_height_px")(r),
                                           _set_key("top_left", "instruments", "cameras",
                                                    "image_origin")(r)),
     "dataset.yaml", "required when image_origin is top_left"),
    ("yaml_point_map_role_missing", _del_key("points", "locomotion", "claw_rear"),
     "dataset.yaml", "missing role 'claw_rear'"),
    ("yaml_no_force_sensor", _del_key("instruments", "force_sensor"), "dataset.yaml",
     "force-sensor rating"),
    ("yaml_no_bench_scale", _del_key("instruments", "bench_camera"), "dataset.yaml",
     "bench-camera scale"),
    ("trials_missing_column", _drop_col("rate_hz"), "trials.csv", "missing column 'rate_hz'"),
    ("trials_unknown_column", _rename_col("frequency_hz", "frequency"), "trials.csv",
     "unknown column 'frequency'"),
    ("trial_id_empty", lambda r: _set(r, "drag_1", "trial", ""), "trials.csv", "empty trial id"),
    ("trial_id_bad_chars", lambda r: _set(r, "drag_1", "trial", "drag 1"), "trials.csv",
     "may only contain"),
    ("trial_id_duplicate", _dup_id, "trials.csv", "duplicate trial id 'loc_tunnel_f030'"),
    ("unknown_experiment", lambda r: _set(r, "loc_free_f050", "experiment", "locomtion"),
     "trials.csv", "unknown experiment 'locomtion'"),
    ("unknown_setup", lambda r: _set(r, "loc_free_f050", "setup", "tunel"), "trials.csv",
     "unknown setup 'tunel'"),
    ("setup_not_allowed", lambda r: _set(r, "drag_1", "setup", "tunnel"), "trials.csv",
     "not allowed for claw_drag"),
    ("frequency_missing_driven", lambda r: _set(r, "loc_free_f050", "frequency_hz", ""),
     "trials.csv", "missing drive frequency"),
    ("frequency_given_undriven", lambda r: _set(r, "stop_tunnel_1", "frequency_hz", "30"),
     "trials.csv", "must be empty for stopping"),
    ("frequency_negative", lambda r: _set(r, "bench_f010", "frequency_hz", "-10"),
     "trials.csv", "frequency_hz must be > 0"),
    ("amplitude_percent", lambda r: _set(r, "loc_free_f050", "amplitude", "100"), "trials.csv",
     "not a percentage"),
    ("amplitude_negative", lambda r: _set(r, "loc_free_f050", "amplitude", "-0.2"),
     "trials.csv", "outside [0, 1]"),
    ("rate_zero", lambda r: _set(r, "stop_tunnel_1", "rate_hz", "0"), "trials.csv",
     "rate_hz must be > 0"),
    ("rate_below_4x_frequency", lambda r: _set(r, "loc_tunnel_f030", "frequency_hz", "200"),
     "trials.csv", "below 4 x frequency_hz"),
    ("trials_non_numeric", lambda r: _set(r, "loc_free_f050", "frequency_hz", "fifty"),
     "trials.csv", "not a number: 'fifty'"),
    ("file_not_found", lambda r: _set(r, "loc_free_f050", "file", "tracks/nopexyzpts.csv"),
     "trials.csv", "not found"),
    ("file_absolute", lambda r: _set(r, "loc_free_f050", "file", str(r / LOC3D)), "trials.csv",
     "absolute path"),
    ("file_escapes", lambda r: _set(r, "loc_free_f050", "file", "../elsewherexyzpts.csv"),
     "trials.csv", "escapes the dataset folder"),
    ("file_symlink_out", _symlink_out, "trials.csv", "resolves outside the dataset folder"),
    ("file_used_twice", lambda r: _set(r, "stop_tunnel_1", "file", LOC3D), "trials.csv",
     "also used by trial 'loc_free_f050' (row 3)"),
    ("force_file_for_locomotion", lambda r: _set(r, "loc_free_f050", "file", DRAG),
     "trials.csv", "locomotion needs a DLTdv"),
    ("tracks_for_claw_drag", lambda r: _set(r, "drag_1", "file", LOC3D), "trials.csv",
     "claw_drag needs a force CSV"),
    ("dltdv_unknown_column", _header_replace(LOC2D, "pt2_cam1_X", "pt2_cam1_Q"), LOC2D,
     "unknown DLTdv column"),
    ("dltdv_missing_Z", _header_replace(LOC3D, "pt3_Z", "pt3_W"), LOC3D, "pt3_Z"),
    ("dltdv_uneven_cameras", _uneven_cams, LOC2D, "different numbers of cameras"),
    ("dltdv_3_cams_for_2_cam_rig", _three_cams, LOC2D, "instruments.cameras.count is 2"),
    ("bench_two_cameras", _bench_two_cams, "bench/bench_f010xypts.csv", "single-camera"),
    ("point_missing_from_file", _set_key("pt9", "points", "locomotion", "claw_rear"), LOC2D,
     "point 'pt9'"),
    ("dltdv_non_numeric_cell", _cell(LOC3D, 4, 2, "#REF!"), LOC3D, "row 6, column pt1_Z"),
    ("dltdv_all_nan_point", _all_nan_point, LOC2D, "never tracked"),
    ("dltdv_one_frame", _truncate(LOC3D, 1), LOC3D, "at least 2"),
    ("shorter_than_one_cycle", _truncate(LOC2D, 10), LOC2D, "less than one drive cycle"),
    ("calibration_missing", lambda r: (r / CAL).unlink(), "dataset.yaml", "not found"),
    ("calibration_10_rows", _cal_rows, CAL, "10 rows, expected 11"),
    ("calibration_one_camera", _cal_one_cam, CAL, "fewer than the 2 cameras"),
    ("calibration_does_not_match", _cal_swapped, LOC2D, "median DLT residual"),
    ("force_missing_stage", _drop_stage := (lambda r: pd.read_csv(r / DRAG)
                                            .drop(columns=["stage_mm"])
                                            .to_csv(r / DRAG, index=False)),
     DRAG, "missing column 'stage_mm'"),
    ("force_unknown_column", _header_replace(PULL, "force_mN", "force_N"), PULL,
     "unknown column 'force_N'"),
    ("force_time_decreasing", _force_col(DRAG, "time_s", _swap_rows), DRAG,
     "row 13, column time_s"),  # data index 11
    ("force_time_duplicated", _force_col(DRAG, "time_s", _dup_time), DRAG, "duplicated"),
    ("force_rate_mismatch", lambda r: _set(r, "drag_1", "rate_hz", "1100"), DRAG,
     "differs from rate_hz"),
    ("force_overload", _force_col(PULL, "force_mN", _overload), PULL,
     "row 102, column force_mN"),
    ("force_nan", _force_col(DRAG, "force_mN", _nan_force), DRAG, "row 9, column force_mN"),
    ("force_in_newton", _force_col(PULL, "force_mN", lambda a: a * 1e-3), PULL, "in N?"),
    ("force_sign_flipped", _force_col(DRAG, "force_mN", lambda a: -a), DRAG, "sign flipped"),
    ("stage_in_um", _force_col(DRAG, "stage_mm", lambda a: a * 1e3), DRAG,
     "instruments.stage.speed_mm_s"),
    ("tracks_in_metres", _xyz_scale(1e-3), LOC3D,
     "median body-to-claw distance 0.00633 mm in the declared unit mm is 0.00035 body "
     "lengths (plausible 0.16-1.6): the tracks look like metres; set units.length: m"),
    ("tracks_in_cm", _xyz_scale(0.1), LOC3D,
     "is 0.035 body lengths (plausible 0.16-1.6): the tracks look like centimetres; "
     "set units.length: cm"),
    ("calibration_in_metres", _cal_metres, LOC2D,
     "the tracks look like metres; set units.length: m"),
    ("tracks_in_mm_declared_m", _set_key("m", "units", "length"), LOC3D,
     "median body-to-claw distance 6.33 m in the declared unit m is 3.5e+02 body lengths "
     "(plausible 0.16-1.6): the tracks look like millimetres; set units.length: mm"),
    ("tracks_in_mm_declared_cm", _set_key("cm", "units", "length"), LOC2D,
     "the tracks look like millimetres; set units.length: mm"),
    ("stopping_in_metres", _stop_scale(1e-3), STOP,
     "deceleration of the slide to rest 3.2 mm/s^2 in the declared unit mm is 0.00033 g "
     "(a sliding friction coefficient) (plausible 0.1-1): the tracks look like metres; "
     "set units.length: m"),
    ("stopping_in_cm", _stop_scale(0.1), STOP, "the tracks look like centimetres"),
    ("bench_mm_per_px_10x_small", _set_key(0.0005, "instruments", "bench_camera",
                                           "mm_per_px"), "bench/bench_f010xypts.csv",
     "input stroke 0.0499 mm (pixels x instruments.bench_camera.mm_per_px) is 0.2 x amplitude "
     "x robot.input_amplitude_um (plausible 0.32-3.2): instruments.bench_camera.mm_per_px "
     "looks 10x too small (checked at the lowest transmission_bench drive frequency, 10 Hz)"),
    ("bench_mm_per_px_10x_large", _set_key(0.05, "instruments", "bench_camera", "mm_per_px"),
     "bench/bench_f010xypts.csv", "instruments.bench_camera.mm_per_px looks 10x too large"),
    ("sweep_xyz_in_metres", _sweep_xyz(1e-3), "tracks/sweep_f020xyzpts.csv",
     "output stroke 0.000908 mm in the declared unit mm is 0.001 x the stroke of the "
     "declared transmission (eq. 3) (plausible 0.32-3.2): the tracks look like metres"),
    *FILE_CASES,
    *DIALECT_CASES,

    # bounded YAML (size, depth, aliases): refused before any object is built
    ("yaml_alias_bomb", _alias_bomb, "dataset.yaml",
     "line 6: more than 100000 values once YAML aliases (*name) are expanded"),
    ("yaml_deep_nesting", _deep_nesting, "dataset.yaml",
     "line 42: nested more than 20 levels deep"),
    ("yaml_too_large", _too_large, "dataset.yaml", "file is larger than 1000000 bytes"),
    ("yaml_recursive_alias", _yaml_text("name: io-test", "name: &r [a, *r]"), "dataset.yaml",
     "line 2: alias *r refers to a collection that contains it"),
    # unknown keys, with a did-you-mean hint
    ("yaml_unknown_key_stag", _rename_key("stag", "instruments", "stage"), "dataset.yaml",
     "key instruments.stag: unknown key 'stag' (allowed in instruments: bench_camera, "
     "cameras, force_sensor, stage); did you mean 'stage'?"),
    ("yaml_unknown_top_key", _rename_key("nmae", "name"), "dataset.yaml",
     "key nmae: unknown key 'nmae' (allowed at the top level"),
    ("yaml_unknown_robot_key", _rename_key("mass_g", "robot", "mass_mg"), "dataset.yaml",
     "key robot.mass_g: unknown key 'mass_g'"),
    ("yaml_unknown_point_role", _set_key("pt2", "points", "locomotion", "claw_frnt"),
     "dataset.yaml", "key points.locomotion.claw_frnt: unknown key 'claw_frnt' (allowed in "
     "points.locomotion: body, claw_front, claw_rear); did you mean 'claw_front'?"),
    ("yaml_unknown_camera_key_wrong_level", _set_key(2.3, "instruments", "cameras",
                                                     "speed_mm_s"), "dataset.yaml",
     "did you mean 'instruments.stage.speed_mm_s'?"),
    # non-finite and absurd numbers (every number of the schema has a physical range)
    ("yaml_mass_nan", _set_key(NAN, "robot", "mass_mg"), "dataset.yaml",
     "key robot.mass_mg: must be a finite number, got nan"),
    ("yaml_mass_inf", _set_key(INF, "robot", "mass_mg"), "dataset.yaml",
     "key robot.mass_mg: must be a finite number, got inf"),
    ("yaml_mass_1e400", _yaml_text("mass_mg: 500.0", "mass_mg: 1e400"), "dataset.yaml",
     "key robot.mass_mg: must be a finite number, got inf"),
    ("yaml_mass_absurd", _set_key(5e7, "robot", "mass_mg"), "dataset.yaml",
     "key robot.mass_mg: 50000000.0 is outside the physical range [0.001, 1e+06]"),
    ("yaml_mass_negative", _set_key(-500.0, "robot", "mass_mg"), "dataset.yaml",
     "key robot.mass_mg: -500.0 is outside the physical range"),
    ("yaml_mm_per_px_nan", _set_key(NAN, "instruments", "bench_camera", "mm_per_px"),
     "dataset.yaml", "key instruments.bench_camera.mm_per_px: must be a finite number"),
    ("yaml_image_height_nan", _set_key([NAN, NAN], "instruments", "cameras",
                                       "image_height_px"), "dataset.yaml",
     "key instruments.cameras.image_height_px[1]: must be a finite number, got nan"),
    ("yaml_image_height_zero", _set_key([1024, 0], "instruments", "cameras",
                                        "image_height_px"), "dataset.yaml",
     "key instruments.cameras.image_height_px[1]: 0 is outside the physical range"),
    ("yaml_alpha0_nan", _set_key(NAN, "robot", "alpha0_deg"), "dataset.yaml",
     "key robot.alpha0_deg: must be a finite number"),
    ("yaml_alpha0_90", _set_key(90.0, "robot", "alpha0_deg"), "dataset.yaml",
     "key robot.alpha0_deg: 90.0 is outside the physical range (0, 90)"),
    ("yaml_rating_zero", _set_key(0, "instruments", "force_sensor", "rating_mN"),
     "dataset.yaml", "key instruments.force_sensor.rating_mN: 0 is outside"),
    ("yaml_stage_speed_nan", _set_key(NAN, "instruments", "stage", "speed_mm_s"),
     "dataset.yaml", "key instruments.stage.speed_mm_s: must be a finite number"),
    # integers written as floats: integral accepted as the integer, others refused
    ("yaml_count_non_integral", _set_key(2.5, "instruments", "cameras", "count"),
     "dataset.yaml", "key instruments.cameras.count: must be of type integer, got 2.5 "
     "(a whole number)"),
    ("yaml_count_float_is_checked", _set_key(3.0, "instruments", "cameras", "count"), CAL,
     "2 camera column(s) but dataset.yaml instruments.cameras.count is 3"),
    ("yaml_count_zero", _set_key(0, "instruments", "cameras", "count"), "dataset.yaml",
     "key instruments.cameras.count: 0 is outside the physical range [1, 16]"),
    # frame rate against the other trials of the condition (a warning: data are used)
    ("rate_doubled_in_condition", _rate_doubled, "trials.csv",
     "row 9, column rate_hz: rate_hz 1200 is 2 x the 600 Hz of 2 other trial(s) "
     "of the same condition (locomotion, tunnel, 30 Hz, amplitude 1)"),
]


@pytest.fixture
def good(tmp_path):
    return make_good_dataset(tmp_path / "ds")


@pytest.mark.parametrize("style", ["numbered", "named"])
@pytest.mark.parametrize("two_d", [True, False])
def test_good_dataset_has_no_problems(tmp_path, style, two_d):
    root = make_good_dataset(tmp_path / "ds", two_d=two_d, style=style)
    problems = validate_dataset(root)
    assert problems == [], format_report(problems, root)
    assert "valid" in format_report(problems, root)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_broken_dataset_is_reported(good, case):
    _, breaker, file_sub, msg_sub = case
    breaker(good)
    problems = validate_dataset(good)
    assert problems, "expected at least one problem"
    assert all(isinstance(p, Problem) for p in problems)
    hits = [p for p in problems if file_sub in p.file and msg_sub in str(p)]
    assert hits, f"no problem with file~{file_sub!r} and message~{msg_sub!r} in:\n" + \
        format_report(problems, good)


def test_missing_folder():
    problems = validate_dataset("/nonexistent/dataset/folder")
    assert len(problems) == 1 and "not found" in problems[0].message


def test_problem_str_format():
    p = Problem("trials.csv", "row 4, column experiment", "unknown experiment 'locomtion'")
    assert str(p) == "trials.csv, row 4, column experiment: unknown experiment 'locomtion'"


def test_all_problems_are_collected(good):
    _set(good, "loc_free_f050", "experiment", "locomtion")
    _set(good, "drag_1", "rate_hz", "-1")
    _set_key("in", "units", "length")(good)
    _cell(LOC2D, 3, 1, "bad")(good)
    problems = validate_dataset(good)
    text = format_report(problems, good)
    for needle in ("locomtion", "rate_hz must be > 0", "must be one of 'm', 'cm', 'mm'",
                   "not a number: 'bad'"):
        assert needle in text, text


def test_trials_row_numbers_are_spreadsheet_rows(good):
    _set(good, "stop_tunnel_1", "experiment", "stoping")  # third trial -> row 4
    problems = validate_dataset(good)
    p = next(p for p in problems if "stoping" in p.message)
    assert p.location == "row 4, column experiment"
    assert "did you mean 'stopping'" in p.message


def test_spreadsheet_habits_in_trials_csv(good):
    """Empty ',,,,,,' rows after the last trial and spaces around cells are accepted; a
    digit separator (which Python's float takes) is not a number."""
    p = good / "trials.csv"
    lines = p.read_text().splitlines()
    spaced = [", ".join(c.strip() for c in line.split(",")) + "  " for line in lines]
    p.write_text("\n".join(spaced + [",,,,,,", ",,,,,,"]) + "\n")
    assert validate_dataset(good) == []
    p.write_text("\n".join(lines) + "\n")
    _set(good, "stop_tunnel_1", "rate_hz", "5_00")
    p = next(p for p in validate_dataset(good) if "5_00" in p.message)
    assert p.location == "row 4, column rate_hz" and "not a number" in p.message


def test_yaml_syntax_error_names_line(good):
    _yaml_syntax(good)
    p = next(p for p in validate_dataset(good) if "YAML" in p.message)
    assert p.location.startswith("line 3")  # the error is detected at the next line


def test_yaml_float_without_dot_is_accepted(good):
    text = (good / "dataset.yaml").read_text().replace("mm_per_px: 0.005", "mm_per_px: 5e-3")
    assert "5e-3" in text
    (good / "dataset.yaml").write_text(text)
    assert validate_dataset(good) == []


def test_validation_is_fast_on_many_files(tmp_path):
    """300 data files validate in a few seconds (rough guard, generous bound)."""
    import time

    root = make_good_dataset(tmp_path / "ds")
    df = _trials(root)
    rows = []
    for k in range(50):
        for _, row in df.iterrows():
            src = root / row["file"]
            dst = src.with_name(f"c{k}_{src.name}")
            shutil.copy(src, dst)
            if src.name.endswith("xyzpts.csv"):
                res = src.with_name(src.name.replace("xyzpts", "xyzres"))
                if res.exists():
                    shutil.copy(res, dst.with_name(dst.name.replace("xyzpts", "xyzres")))
            r = row.copy()
            r["trial"] = f"c{k}_{row['trial']}"
            r["file"] = str(dst.relative_to(root))
            rows.append(r)
    _save_trials(root, pd.concat([df, pd.DataFrame(rows)], ignore_index=True))
    t0 = time.perf_counter()
    problems = validate_dataset(root)
    elapsed = time.perf_counter() - t0
    assert problems == []
    assert elapsed < 30.0


GARBAGE = {
    "empty": b"",
    "binary": bytes(range(256)) * 4,
    "header_only": None,  # filled per file: its own header row
    "text": b"hello world\nthis is not a table\n",
    "ragged": b"a,b\n1,2,3,4\n5\n",
}


@pytest.mark.parametrize("kind", list(GARBAGE))
def test_garbage_files_never_raise(tmp_path, kind):
    root = make_good_dataset(tmp_path / "ds")
    for p in sorted(root.rglob("*")):
        if not p.is_file():
            continue
        original = p.read_bytes()
        data = GARBAGE[kind]
        if data is None:
            data = original.split(b"\n", 1)[0] + b"\n"
        p.write_bytes(data)
        problems = validate_dataset(root)  # must not raise
        assert problems, f"{kind} {p.name}: no problem reported"
        p.write_bytes(original)


@pytest.mark.parametrize("text", [
    "- just\n- a list\n",
    "format_version: 1\npoints: null\ninstruments: null\n",
    "format_version: 1\ninstruments: {cameras: {count: two, calibration: 3, "
    "image_origin: top_left, image_height_px: [a, b]}}\n",
    "points: {locomotion: [pt1, pt2]}\n",
    "units: {length: mm}\nrobot: 5\n",
])
def test_odd_yaml_never_raises(good, text):
    (good / "dataset.yaml").write_text(text)
    problems = validate_dataset(good)
    assert problems and all(p.file for p in problems)


# ---------------------------------------------------------------- metadata as a class


def test_integral_float_is_read_as_the_integer(good):
    """``count: 2.0`` is the integer 2 for every later check (and for load_dataset)."""
    from threep_analysis.io.dataset import load_dataset

    _set_key(2.0, "instruments", "cameras", "count")(good)
    assert "count: 2.0" in (good / "dataset.yaml").read_text()
    assert validate_dataset(good) == []
    count = load_dataset(good).meta["instruments"]["cameras"]["count"]
    assert count == 2 and isinstance(count, int)


def _bounded(sub: dict) -> bool:
    return ({"minimum", "exclusiveMinimum"} & set(sub)
            and {"maximum", "exclusiveMaximum"} & set(sub)) or "const" in sub


def test_every_number_in_the_schemas_has_a_physical_range():
    """Each number/integer key of dataset.yaml's and the config's schema has a lower and an
    upper bound (NaN/inf are refused separately, for every key, by schema_walk.non_finite)."""
    from workflow_helpers import REPO

    from threep_analysis.io.schema_walk import numeric_leaves
    from threep_analysis.io.validate import dataset_schema

    config_schema = yaml.safe_load((REPO / "workflow/schemas/config.schema.yaml").read_text())
    for schema in (dataset_schema(), config_schema):
        leaves = list(numeric_leaves(schema))
        assert len(leaves) >= 5
        unbounded = [path for path, sub in leaves if not _bounded(sub)]
        assert unbounded == []


def test_every_mapping_of_the_dataset_schema_is_closed():
    from threep_analysis.io.validate import dataset_schema

    def walk(s, path):
        if isinstance(s, dict):
            if s.get("type") == "object":
                yield path, s.get("additionalProperties")
            for k, v in (s.get("properties") or {}).items():
                yield from walk(v, f"{path}.{k}")
    open_maps = [p for p, extra in walk(dataset_schema(), "") if extra is not False]
    assert open_maps == []


def test_shipped_metadata_passes_the_strict_schemas():
    """The virtual lab's dataset.yaml, config/config.yaml and the demo use only keys the
    schemas list (the schemas were closed; nothing legitimate may be refused)."""
    import jsonschema
    from workflow_helpers import REPO

    from threep_analysis.io.schema_walk import non_finite, unknown_keys
    from threep_analysis.io.validate import dataset_schema, load_yaml
    from threep_analysis.lab.generate import _dataset_meta
    from threep_analysis.lab.params import draw_parameters

    drawn = [draw_parameters(None)] + [draw_parameters(np.random.default_rng(s))
                                       for s in range(20)]  # the lab's whole ranges
    for params in drawn:
        meta = _dataset_meta("lab", params)
        assert list(unknown_keys(meta, dataset_schema())) == [] and not list(non_finite(meta))
        jsonschema.validate(meta, dataset_schema())
    config_schema = yaml.safe_load((REPO / "workflow/schemas/config.schema.yaml").read_text())
    config = yaml.safe_load((REPO / "config/config.yaml").read_text())
    assert list(unknown_keys(config, config_schema)) == []
    demo = REPO / "data/raw/demo/dataset.yaml"
    if demo.is_file():
        data, issues = load_yaml(demo)
        assert issues == [] and list(unknown_keys(data, dataset_schema())) == []


def test_report_summarises_problems_alike():
    """Thousands of identical problems: the first REPORT_MAX_ALIKE, then one count line;
    problems of other kinds are all shown."""
    from threep_analysis.io.validate import REPORT_MAX_ALIKE

    probs = [Problem("trials.csv", f"row {i + 2}, column file",
                     f"file 'tracks/t{i}xyzpts.csv' not found") for i in range(3000)]
    probs.insert(10, Problem("dataset.yaml", "key robot.mass_mg", "must be a finite number"))
    text = format_report(probs, "ds")
    lines = text.splitlines()
    assert lines[0] == "ds: 3001 problems found"
    assert sum("not found" in ln for ln in lines) == REPORT_MAX_ALIKE
    assert f"  ... and {3000 - REPORT_MAX_ALIKE} more like this in trials.csv" in lines
    assert "  dataset.yaml, key robot.mass_mg: must be a finite number" in lines
    assert len(lines) == 1 + REPORT_MAX_ALIKE + 1 + 1


def test_big_trial_table_gives_a_short_report(tmp_path):
    """2000 rows naming missing files: one problem per row, a report of a few lines."""
    import sys

    from workflow_helpers import REPO

    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_validate import build

    ds = build(tmp_path, 2000, "missing")
    problems = validate_dataset(ds)
    assert len(problems) == 2000
    assert all(p.file == "trials.csv" and "not found" in p.message for p in problems)
    assert problems[0].location == "row 2, column file"
    text = format_report(problems, ds)
    assert len(text.splitlines()) == 7 and "... and 1995 more like this" in text


def test_rate_warning_does_not_invalidate(good, capsys, caplog):
    """A frame rate out of line with its condition is a warning: `threep validate` exits 0
    and prints it; load_dataset uses the data and logs it (the run log)."""
    from threep_analysis.cli import main
    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.io.validate import WARNING, errors_of

    _rate_doubled(good)
    problems = validate_dataset(good)
    assert [p.level for p in problems] == [WARNING] and errors_of(problems) == []
    assert main(["validate", str(good)]) == 0
    out = capsys.readouterr().out
    assert "dataset is valid (no problems found, 1 warning)" in out
    assert "warning: trials.csv, row 9, column rate_hz: rate_hz 1200" in out
    with caplog.at_level("WARNING"):
        ds = load_dataset(good)
    assert len(ds.trials) == 8
    assert "column rate_hz: rate_hz 1200" in caplog.text


def test_rate_consistent_conditions_have_no_warning(good):
    """Different rates in different conditions (the demo: 20 x frequency) are fine."""
    _rate_doubled(good)
    _set(good, "loc_tunnel_f030c", "frequency_hz", "60")  # its own condition now
    assert validate_dataset(good) == []


def test_gap_geometry_refuses_non_finite(good):
    from threep_analysis.gap.observables import read_geometry
    from threep_analysis.io.errors import DataError

    _set_key(NAN, "robot", "alpha0_deg")(good)
    with pytest.raises(DataError, match="not a finite number"):
        read_geometry(good)
    _alias_bomb(good)
    with pytest.raises(DataError, match="line 6: more than 100000 values"):
        read_geometry(good)


@pytest.mark.parametrize("col, value", [
    (None, None), ("experiment", "locomtion"), ("setup", "tunel"), ("trial", "a b"),
    ("rate_hz", ""), ("rate_hz", "fast"), ("frequency_hz", "1e"), ("file", ""),
    ("extra", "x"),
])
def test_quick_table_check_agrees_with_the_row_schema(good, col, value):
    """schema_walk.table_matches (the workflow's per-column check of trials.csv) says yes
    exactly when every row passes the row schema."""
    import jsonschema
    from workflow_helpers import REPO

    from threep_analysis.io.schema_walk import table_matches
    from threep_analysis.io.validate import read_trials_raw

    schema = yaml.safe_load((REPO / "workflow/schemas/trials.schema.yaml").read_text())
    if col is not None:
        df = _trials(good)
        df.loc[2, col] = value
        _save_trials(good, df.fillna(""))
    df, _ = read_trials_raw(good / "trials.csv")
    rows_ok = all(jsonschema.Draft202012Validator(schema).is_valid(
        {k: v for k, v in row.items()}) for row in df.to_dict("records"))
    assert table_matches(df, schema) == rows_ok
    assert rows_ok == (col in (None, "extra"))  # an extra column is text (item 9, issue 22)


@pytest.mark.parametrize("breaker, needle", [
    (_alias_bomb, "dataset.yaml, line 6: more than 100000 values once YAML aliases"),
    (_deep_nesting, "dataset.yaml, line 42: nested more than 20 levels deep"),
])
def test_ingest_refuses_unbounded_yaml(good, breaker, needle):
    """The ingest jobs' loader (load_dataset) stops with the same one-line problem."""
    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.io.errors import DataError

    breaker(good)
    with pytest.raises(DataError) as exc:
        load_dataset(good)
    assert needle in str(exc.value) and "1 problem found" in str(exc.value)
