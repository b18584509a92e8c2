"""Bad inputs at the limits of the data contract, each with its exact outcome: trial
tables too big to be one, non-regular files named as data, trial ids that are not plain
names, masses no robot has, points never tracked, long values quoted in messages."""

from __future__ import annotations

import os
import time

import pytest
from io_helpers import make_good_dataset

from threep_analysis.io._table import Issue
from threep_analysis.io.validate import (
    MAX_TRIALS,
    MAX_TRIALS_BYTES,
    errors_of,
    format_report,
    read_trials_raw,
    validate_dataset,
)


@pytest.fixture
def good(tmp_path):
    return make_good_dataset(tmp_path / "ds")


def _errors(root) -> list[str]:
    return [str(p) for p in errors_of(validate_dataset(root))]


# --- trials.csv bounded like the data files ------------------------------------------------

def test_sparse_2gb_trials_csv_is_refused_at_once(good):
    with open(good / "trials.csv", "r+b") as fh:
        fh.truncate(2 * 2**30)
    t0 = time.perf_counter()
    df, issues = read_trials_raw(good / "trials.csv")
    errs = _errors(good)
    assert time.perf_counter() - t0 < 5.0
    assert df is None and len(issues) == 1
    assert errs == [f"trials.csv: file is {2 * 2**30} bytes, more than a trial table may "
                    f"need (limit {MAX_TRIALS_BYTES} bytes: {MAX_TRIALS} trials of 160 "
                    "bytes); not read"]


def test_trials_csv_with_nul_bytes_or_a_huge_header_is_refused(good):
    p = good / "trials.csv"
    text = p.read_bytes()
    head, rest = text.split(b"\n", 1)
    p.write_bytes(head + b"\n" + rest[:40] + b"\x00" * 8 + rest[40:])
    assert _errors(good) == ["trials.csv, row 2: binary content (NUL bytes); expected a "
                             "text CSV; not parsed"]
    p.write_bytes(b"trial" + b"x" * 70000 + b"\n" + rest)
    assert _errors(good) == ["trials.csv, row 1: header row longer than 65536 characters "
                             "(not a trial table); not read"]
    p.write_bytes(b",".join([b"c"] * 3000) + b"\n" + rest)
    assert _errors(good) == ["trials.csv, row 1: 3000 header cells, more than the limit "
                             "2048; not read"]
    p.write_bytes(head + b"\n" + b"\n" * (MAX_TRIALS + 1))
    assert _errors(good) == [f"trials.csv: {MAX_TRIALS + 2} lines, more than a header and "
                             f"{MAX_TRIALS} trials; not read"]


def test_read_trials_raw_of_a_fifo_is_not_a_regular_file(good):
    p = good / "trials.csv"
    p.unlink()
    os.mkfifo(p)
    assert read_trials_raw(p) == (None, [Issue("", "file is not a regular file (a FIFO)")])


def test_fifo_or_folder_named_as_a_data_file_is_not_a_regular_file(good):
    """Trial files, calibrations and trials.csv itself: a FIFO or a folder where a file is
    named is reported as such (never opened: a FIFO would block)."""
    import pandas as pd

    df = pd.read_csv(good / "trials.csv", dtype=str, keep_default_na=False)
    f0, f1 = df.loc[0, "file"], df.loc[1, "file"]
    (good / f0).unlink()
    os.mkfifo(good / f0)
    (good / f1).unlink()
    (good / f1).mkdir()
    errs = _errors(good)
    assert f"trials.csv, row 2, column file: file {f0!r} is not a regular file (a FIFO); " \
        "expected a text file" in errs
    assert f"trials.csv, row 3, column file: file {f1!r} is not a regular file (a folder); " \
        "expected a text file" in errs
    assert not any("not found" in e for e in errs), errs
    cal = good / "calibration" / "rigDLTcoefs.csv"
    cal.unlink()
    os.mkfifo(cal)
    assert "dataset.yaml, key instruments.cameras.calibration: calibration file " \
        "'calibration/rigDLTcoefs.csv' is not a regular file (a FIFO); expected a text " \
        "file" in _errors(good)
    (good / "trials.csv").unlink()
    os.mkfifo(good / "trials.csv")
    assert _errors(good)[-1] == "trials.csv: is not a regular file (a FIFO); expected a " \
        "text file"


# --- trial ids: file-name safe -------------------------------------------------------------

def _set_cell(root, row: int, col: str, value: str) -> None:
    import pandas as pd

    df = pd.read_csv(root / "trials.csv", dtype=str, keep_default_na=False)
    df.loc[row, col] = value
    df.to_csv(root / "trials.csv", index=False)


@pytest.mark.parametrize("trial, expected", [
    ("t" * 5000, "trials.csv, row 2, column trial: trial id of 5000 characters, more than 64 "
                 "(ids become file names); shorten it"),
    ("--help", "trials.csv, row 2, column trial: trial id '--help' starts with '-' (it would "
               "read as an option on a command line); start it with a letter or digit"),
    ("a/b", "trials.csv, row 2, column trial: trial id 'a/b' may only contain letters, "
            "digits, '_' and '-'"),
])
def test_trial_ids_must_be_short_plain_file_names(good, trial, expected):
    _set_cell(good, 0, "trial", trial)
    assert _errors(good) == [expected]


def test_trial_id_of_64_characters_is_valid(good):
    _set_cell(good, 0, "trial", "t" * 64)
    assert _errors(good) == []


# --- quoted values are bounded in every message --------------------------------------------

def test_long_values_are_cut_in_every_message(good):
    """A 100 000-character name and a 400 000-character file cell: the report quotes 120
    characters of each and says how long it was (one place: Problem/Issue)."""
    import yaml

    meta = yaml.safe_load((good / "dataset.yaml").read_text())
    meta["name"] = "x" * 100_000
    (good / "dataset.yaml").write_text(yaml.safe_dump(meta))
    path = "tracks/" + "a/" * 200_000 + "xxyzpts.csv"
    _set_cell(good, 0, "file", path)
    errs = _errors(good)
    assert errs == [
        "dataset.yaml, key name: '" + "x" * 120 + "...' (100000 characters) is too long",
        f"trials.csv, row 2, column file: file {path[:120]!r}"[:-1] + "...' "
        f"({len(path)} characters) not found",
    ]
    assert len(format_report(validate_dataset(good), good)) < 800


def test_cap_message_keeps_prose_and_short_quotes():
    from threep_analysis.io._table import cap_message

    prose = "the robot's mass " + "y" * 300 + " and the file's 'a.csv'"
    assert cap_message(prose) == prose
    assert cap_message("x" * 3000) == "x" * 2000 + "... (3000 characters)"
    assert Issue("row 2", "bad " + repr("v" * 500)).message == \
        "bad '" + "v" * 120 + "...' (500 characters)"
    from threep_analysis.io.errors import DataError

    e = DataError(f"x.csv: cell {'w' * 10_000!r} bad", [f"x.csv, row 2: {'w' * 10_000!r}"])
    assert str(e) == "x.csv: cell '" + "w" * 120 + "...' (10000 characters) bad"
    assert e.problems == ["x.csv, row 2: '" + "w" * 120 + "...' (10000 characters)"]


# --- points and cameras ------------------------------------------------------------------

def _meta_edit(root, fn) -> None:
    import yaml

    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    fn(meta)
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def _blank_column(path, col: str) -> None:
    import pandas as pd

    df = pd.read_csv(path)
    df[col] = float("nan")
    df.to_csv(path, index=False, na_rep="NaN", float_format="%.6f")


def test_a_coordinate_never_tracked_is_an_error(good):
    """Body Z all NaN in a 3-D track, camera-2 Y of a claw all NaN in a 2-D track: each is
    named by file, column and point (the 2-D one also cannot be reconstructed)."""
    _blank_column(good / "tracks" / "loc_free_f050xyzpts.csv", "pt1_Z")
    _blank_column(good / "tracks" / "loc_tunnel_f030xypts.csv", "pt2_cam2_Y")
    assert _errors(good) == [
        "tracks/loc_tunnel_f030xypts.csv, column pt2_cam2_Y: coordinate Y in camera 2 of "
        "point 'pt2' (role claw_front) is never tracked (all frames NaN) while its other "
        "coordinates are; the column was lost or blanked",
        "tracks/loc_tunnel_f030xypts.csv: point 'pt2' (role claw_front) is never seen by two "
        "cameras in the same frame; it cannot be reconstructed",
        "tracks/loc_free_f050xyzpts.csv, column pt1_Z: coordinate Z of point 'pt1' (role "
        "body) is never tracked (all frames NaN) while its other coordinates are; the "
        "column was lost or blanked",
    ]


@pytest.mark.parametrize("heights, expected", [
    ([1024, 1024, 1024], "3 heights for 2 cameras"),
    ([1024], "1 height for 2 cameras"),
])
def test_image_heights_must_match_the_camera_count(good, heights, expected):
    _meta_edit(good, lambda m: m["instruments"]["cameras"].update(image_height_px=heights))
    assert _errors(good) == [f"dataset.yaml, key instruments.cameras.image_height_px: "
                             f"{expected} (one per camera, in the calibration's order)"]


def test_two_roles_naming_one_point_is_an_error(good):
    _meta_edit(good, lambda m: m["points"]["locomotion"].update(claw_rear="pt2"))
    assert _errors(good) == ["dataset.yaml, key points.locomotion.claw_rear: point 'pt2' is "
                             "named for two roles (claw_front, claw_rear); one point tracked "
                             "for locomotion? name it for one role only"]


# --- robot mass against its size -----------------------------------------------------------

K = "dataset.yaml, key robot.mass_mg: "


@pytest.mark.parametrize("mass, expected", [
    (0.5, [K + "0.5 mg for a body 18 mm long is 8.6e-05 mg per mm^3 of its 18 mm cube, less "
           "than any solid body that long (0.0001): not a mass in mg for that length; the "
           "mass looks like grams (write 500 mg)"]),
    (1e-300, [K + "1e-300 is outside the physical range [0.001, 1e+06] (docs/data-format.md); "
              "check the value and its unit"]),
    (500_000, [K + "500000 mg for a body 18 mm long is 86 mg per mm^3 of its 18 mm cube, "
               "denser than osmium (22.6): not a mass in mg for that length; the mass looks "
               "like micrograms (write 500 mg) or robot.body_length_mm looks like centimetres "
               "(write 180 mm)"]),
    (500, []),
])
def test_mass_outside_what_matter_allows_is_an_error(good, mass, expected):
    _meta_edit(good, lambda m: m["robot"].update(mass_mg=mass))
    assert _errors(good) == expected


@pytest.mark.parametrize("mass", [50.0, 5000.0])
def test_mass_a_factor_10_off_is_a_warning(good, mass):
    """A factor 10 from the tiny dataset's 500 mg (18 mm body) leaves the typical window:
    reported as a warning (other robot builds exist), the data still valid."""
    _meta_edit(good, lambda m: m["robot"].update(mass_mg=mass))
    probs = validate_dataset(good)
    rho = mass / 18.0 ** 3
    assert errors_of(probs) == []
    assert [str(p) for p in probs] == [
        f"warning: {K}{mass:g} mg for a body 18 mm long is {rho:.2g} mg per mm^3 of its 18 mm "
        "cube, outside the typical 0.016-0.16 of a small robot; check robot.mass_mg and "
        "robot.body_length_mm and their units"]


def test_body_length_in_metres_is_named_by_the_mass_check(good):
    _meta_edit(good, lambda m: m["robot"].update(body_length_mm=0.018))
    assert _errors(good)[0] == (
        K + "500 mg for a body 0.018 mm long is 8.6e+07 mg per mm^3 of its 0.018 mm cube, "
        "denser than osmium (22.6): not a mass in mg for that length; robot.body_length_mm "
        "looks like metres (write 18 mm)")


@pytest.mark.parametrize("key, value, expected", [
    (("robot", "input_amplitude_um"), 1e-300, "[0.001, 100000]"),
    (("instruments", "force_sensor", "rating_mN"), 1e-300, "[0.001, 1e+06]"),
    (("robot", "body_length_mm"), 1e-300, "[0.01, 1000]"),
    (("instruments", "stage", "speed_mm_s"), 1e-300, "[1e-06, 10000]"),
])
def test_every_positive_quantity_has_a_physical_lower_bound(good, key, value, expected):
    def edit(m):
        cur = m
        for k in key[:-1]:
            cur = cur[k]
        cur[key[-1]] = value

    _meta_edit(good, edit)
    assert f"dataset.yaml, key {'.'.join(key)}: 1e-300 is outside the physical range " \
        f"{expected} (docs/data-format.md); check the value and its unit" in _errors(good)


@pytest.mark.parametrize("scale, expected", [
    (1e-3, "tracks/stop_tunnel_1xyzpts.csv: deceleration of the slide to rest 3.2 mm/s^2 in "
           "the declared unit mm is 0.00033 g (a sliding friction coefficient) (plausible "
           "0.1-1): the tracks look like metres; set units.length: m"),
    (1e3, "tracks/stop_tunnel_1xyzpts.csv: deceleration of the slide to rest 3.2e+06 mm/s^2 "
          "in the declared unit mm is 3.3e+02 g (a sliding friction coefficient) (plausible "
          "0.1-1), and no accepted unit (m, cm, mm) makes it plausible: check the tracks, the "
          "calibration and the robot section of dataset.yaml"),
])
def test_stopping_track_in_the_wrong_unit_is_refused(good, scale, expected):
    import pandas as pd

    p = good / "tracks" / "stop_tunnel_1xyzpts.csv"
    (pd.read_csv(p) * scale).to_csv(p, index=False, na_rep="NaN", float_format="%.9g")
    assert _errors(good) == [expected]


def test_load_yaml_never_opens_a_fifo(tmp_path):
    from threep_analysis.io.validate import load_yaml

    os.mkfifo(tmp_path / "dataset.yaml")
    assert load_yaml(tmp_path / "dataset.yaml") == (None, [Issue(
        "", "dataset.yaml is not a regular file (a FIFO); expected a text file")])
