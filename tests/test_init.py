"""`threep init`: a draft dataset.yaml and trials.csv from a folder of exports.

The folders are written by the project's own writers (tests/io_helpers.make_good_dataset)
or, for Argus, from Argus' documented column layout; the test fills the draft's TODOs with
what a lab would know (the values make_good_dataset used) and checks that every value the
draft did not leave as TODO is the right one and that the filled dataset validates.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from io_helpers import good_meta, make_good_dataset, rig_coefs

from threep_analysis.cli import main
from threep_analysis.io.dataset import load_dataset, write_dataset_yaml
from threep_analysis.io.draft import TODO_RE, _name_guesses, draft_dataset
from threep_analysis.io.errors import DataError
from threep_analysis.io.validate import errors_of, format_report, validate_dataset


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _write_rows(path: Path, rows: list[dict[str, str]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


@pytest.fixture
def exports(tmp_path) -> tuple[Path, dict[str, dict[str, str]]]:
    """make_good_dataset's folder without dataset.yaml and trials.csv, and its original
    trial rows by file (the answers a lab would give)."""
    root = make_good_dataset(tmp_path / "lab")
    truth = {r["file"]: r for r in _rows(root / "trials.csv")}
    (root / "dataset.yaml").unlink()
    (root / "trials.csv").unlink()
    return root, truth


def _init(root: Path, capsys, *extra: str) -> tuple[int, str, str]:
    rc = main(["init", str(root), *extra])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _todo_keys(node, key=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _todo_keys(v, (*key, k))
    elif isinstance(node, str) and TODO_RE.match(node):
        yield key


def _at(node, key):
    for k in key:
        node = node[k]
    return node


def _same(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        return float(a or "nan") == float(b or "nan") or (a in ("", "0") and b in ("", "0"))
    except ValueError:
        return False


def _fill(root: Path, truth: dict[str, dict[str, str]], answers: dict | None = None) -> None:
    """Fill every TODO of the draft with the value the dataset was written with
    (``answers``: its dataset.yaml, default make_good_dataset's; ``truth``: its trial rows
    by file); check every value that is not a TODO against them."""
    meta = yaml.safe_load((root / "dataset.yaml").read_text(encoding="utf-8"))
    answers = answers or good_meta()
    for key in list(_todo_keys(meta)):
        _at(meta, key[:-1])[key[-1]] = _at(answers, key)
    for sec in ("units", "robot", "points"):
        assert meta[sec] == {k: v for k, v in answers[sec].items() if k in meta[sec]}
    if "cameras" in meta["instruments"]:
        cams = meta["instruments"]["cameras"]
        assert cams == {k: answers["instruments"]["cameras"][k]
                        for k in ("count", "calibration", "image_origin")}
    write_dataset_yaml(root / "dataset.yaml", meta)
    rows = _rows(root / "trials.csv")
    assert sorted(r["file"] for r in rows) == sorted(truth)
    for r in rows:
        want = truth[r["file"]]
        assert r["trial"] == want["trial"]
        for c in ("experiment", "setup", "frequency_hz", "amplitude", "rate_hz"):
            if TODO_RE.match(r[c]):
                r[c] = want[c]
            else:
                assert _same(r[c], want[c]), (r["trial"], c, r[c], want[c])
        r["notes"] = ""
    _write_rows(root / "trials.csv", rows)


def test_draft_of_the_demo_files_validates_once_its_todos_are_filled(exports, capsys):
    root, truth = exports
    rc, out, err = _init(root, capsys)
    assert rc == 0, err
    last = out.strip().splitlines()[-1]
    assert last == f"wrote {root / 'dataset.yaml'} and {root / 'trials.csv'}"
    text = (root / "dataset.yaml").read_text(encoding="utf-8")
    assert "mass_mg: TODO" in text and "pt1, pt2, pt3" in text  # point names listed
    cams = yaml.safe_load(text)["instruments"]["cameras"]
    assert cams["count"] == 2 and cams["calibration"] == "calibration/rigDLTcoefs.csv"
    rows = _rows(root / "trials.csv")
    by_trial = {r["trial"]: r for r in rows}
    # guessed from the names, and said so in the notes
    assert by_trial["loc_free_f050"]["frequency_hz"] == "50"
    assert "frequency_hz 50 from 'f050'" in by_trial["loc_free_f050"]["notes"]
    assert by_trial["pull_f080"]["rate_hz"] == "2000"  # measured from time_s
    assert "measured from time_s" in by_trial["pull_f080"]["notes"]
    _fill(root, truth)
    probs = validate_dataset(root)
    assert errors_of(probs) == [], format_report(probs, root)


@pytest.mark.slow
def test_draft_of_a_virtual_lab_dataset_validates_once_filled(tmp_path, capsys):
    """The demo's own layout (the virtual lab's quick preset: tracking/, stopping/,
    transmission/, force/, names such as loc_free_a100_f050_r1)."""
    from workflow_helpers import generate_quick

    root = generate_quick(tmp_path)
    truth = {r["file"]: r for r in _rows(root / "trials.csv")}
    answers = yaml.safe_load((root / "dataset.yaml").read_text(encoding="utf-8"))
    (root / "dataset.yaml").unlink()
    (root / "trials.csv").unlink()
    rc, out, err = _init(root, capsys)
    assert rc == 0, err
    rows = _rows(root / "trials.csv")
    loc = [r for r in rows if r["trial"].startswith("loc_")]
    assert loc and all(r["experiment"] == "locomotion" and r["amplitude"] != "TODO"
                       for r in loc)
    _fill(root, truth, answers)
    probs = validate_dataset(root)
    assert errors_of(probs) == [], format_report(probs, root)


def test_named_points_are_matched_by_name(tmp_path, capsys):
    root = make_good_dataset(tmp_path / "named", style="named")
    (root / "dataset.yaml").unlink()
    (root / "trials.csv").unlink()
    assert _init(root, capsys)[0] == 0
    meta = yaml.safe_load((root / "dataset.yaml").read_text(encoding="utf-8"))
    assert meta["points"]["locomotion"] == {"body": "body", "claw_front": "claw_front",
                                            "claw_rear": "claw_rear"}
    assert "matched by name (guessed; check)" in (root / "dataset.yaml").read_text()


def test_unfilled_todos_are_reported_as_such(exports, capsys):
    root, truth = exports
    assert _init(root, capsys)[0] == 0
    probs = validate_dataset(root)
    text = format_report(probs, root)
    assert any(str(p).startswith("dataset.yaml, key robot.mass_mg: TODO not filled: write "
                                 "the robot's total mass in mg, in [0.001, 1e+06]") for p in probs), text
    assert "trials.csv, row 2, column amplitude: TODO not filled" in text
    assert "TODOs not filled: this dataset is a draft (threep init)" in text
    assert "must be of type" not in text and "unknown" not in text  # no schema dump
    assert all("TODO" in p.message for p in probs)
    rc = main(["validate", str(root)])
    assert rc == 1
    with pytest.raises(DataError, match="TODO not filled"):  # ingest refuses the draft too
        load_dataset(root)
    # filled except one cell of trials.csv: that one is reported, alone
    _fill(root, truth)
    rows = _rows(root / "trials.csv")
    rows[3]["rate_hz"] = "TODO: camera frame rate"
    _write_rows(root / "trials.csv", rows)
    probs = validate_dataset(root)
    assert [str(p) for p in probs[:1]] == [
        "trials.csv, row 5, column rate_hz: TODO not filled: write the camera frame rate "
        "(tracks) or sampling rate (force) in Hz (docs/data-format.md, \"trials.csv\")"]
    assert len(probs) == 2  # and the summary line


def test_todo_in_notes_is_free_text(exports, capsys):
    root, truth = exports
    assert _init(root, capsys)[0] == 0
    _fill(root, truth)
    rows = _rows(root / "trials.csv")
    rows[0]["notes"] = "TODO re-film this trial"
    _write_rows(root / "trials.csv", rows)
    assert errors_of(validate_dataset(root)) == []


def test_existing_files_are_not_overwritten_without_force(exports, capsys):
    root, _ = exports
    (root / "trials.csv").write_text("mine\n")
    rc, out, err = _init(root, capsys)
    assert rc == 2 and out == ""
    assert err.startswith(f"threep init: error: {root / 'trials.csv'} exists: refusing to "
                          "overwrite; pass --force")
    assert (root / "trials.csv").read_text() == "mine\n"
    assert not (root / "dataset.yaml").exists()
    rc, out, err = _init(root, capsys, "--force")
    assert rc == 0, err
    assert _rows(root / "trials.csv")[0]["trial"] == "bench_f010"
    assert (root / "dataset.yaml").is_file()


@pytest.mark.parametrize("content", [None, {"notes.csv": "foo,bar\n1,2\n",
                                            "readme.txt": "hello\n"}])
def test_folder_without_recognisable_files_is_a_clear_error(tmp_path, capsys, content):
    root = tmp_path / "empty"
    root.mkdir()
    for name, text in (content or {}).items():
        (root / name).write_text(text)
    rc, out, err = _init(root, capsys)
    assert rc == 1
    assert err.startswith(f"threep init: error: {root}: no DLTdv or Argus track file")
    assert ("1 CSV file(s) looked at" if content else "no CSV file in it") in err
    assert "Traceback" not in err
    assert sorted(p.name for p in root.iterdir()) == sorted(content or {})


def test_missing_folder_is_a_usage_error(tmp_path, capsys):
    rc, _, err = _init(tmp_path / "nope", capsys)
    assert rc == 2 and err.startswith(f"threep init: error: {tmp_path / 'nope'}: no such folder")


def test_a_file_symlinked_outside_is_skipped_unread(exports, capsys, tmp_path):
    root, _ = exports
    outside = tmp_path / "secret.csv"
    outside.write_text("time_s,force_mN\n0,1\n0.001,2\n")
    os.symlink(outside, root / "force" / "link.csv")
    rc, out, err = _init(root, capsys)
    assert rc == 0
    assert "force/link.csv: skipped: path 'force/link.csv' resolves outside the dataset" in err
    assert "link.csv" not in (root / "trials.csv").read_text()


def test_argus_folder_gives_a_draft(tmp_path, capsys):
    """Argus' layout (argus_gui's clicker and wand): -xypts.csv with Track 1_cam_1_x
    columns, -xyzpts.csv with Track 1_x, -xyzres.csv, -offsets.csv, and
    -dlt-coefficients.csv (11 rows, one column per camera, no header)."""
    root = tmp_path / "argus"
    root.mkdir()
    coefs = rig_coefs(2)
    np.savetxt(root / "wand-dlt-coefficients.csv", coefs, delimiter=",", fmt="%.10g")
    tracks = ["Track 1", "Track 2"]
    xy = [f"{t}_cam_{c}_{a}" for t in tracks for c in (1, 2) for a in "xy"]
    xyz = [f"{t}_{a}" for t in tracks for a in "xyz"]
    rows = 5
    (root / "run_f040-xypts.csv").write_text(
        ",".join(xy) + "\n" + "".join(",".join(["100.5"] * len(xy)) + "\n" for _ in range(rows)))
    (root / "run_f040-xyzpts.csv").write_text(
        ",".join(xyz) + "\n" + "".join(",".join(["0.01"] * len(xyz)) + "\n" for _ in range(rows)))
    (root / "run_f040-xyzres.csv").write_text("Track 1,Track 2\n" + "0.5,0.5\n" * rows)
    (root / "run_f040-offsets.csv").write_text("camera_1,camera_2\n" + "0,0\n" * rows)
    rc, out, err = _init(root, capsys)
    assert rc == 0, err
    assert "run_f040-offsets.csv: a camera offsets file" in err
    text = (root / "dataset.yaml").read_text(encoding="utf-8")
    meta = yaml.safe_load(text)
    assert meta["instruments"]["cameras"]["count"] == 2
    assert meta["instruments"]["cameras"]["calibration"] == "wand-dlt-coefficients.csv"
    assert 'one of "Track 1", "Track 2"' in text
    assert "Argus and easyWand calibrations are often in metres" in text
    assert "Recognised: Argus calibration, Argus offsets, Argus xypts, Argus xyzpts" in text
    (row,) = _rows(root / "trials.csv")
    assert row["trial"] == "run_f040" and row["file"] == "run_f040-xyzpts.csv"
    assert row["experiment"].startswith("TODO: locomotion or stopping or transmission_sweep")
    assert row["frequency_hz"] == "40"


@pytest.mark.parametrize("rel, want", [
    ("tracking/loc_free_a100_f050_r1xypts.csv",
     {"experiment": "locomotion", "setup": "free", "amplitude": 1.0, "frequency_hz": 50.0}),
    ("stopping/stop_v030_r1xypts.csv", {"experiment": "stopping"}),
    ("runs/Robot 50Hz 2000fps-xyzpts.csv", {"frequency_hz": 50.0, "rate_hz": 2000.0}),
    ("force/selfpull_f080_r2.csv", {"experiment": "claw_self_pull", "frequency_hz": 80.0}),
    ("sweep/sweep_f12p5xypts.csv", {"experiment": "transmission_sweep", "frequency_hz": 12.5}),
    ("data/trial7xyzpts.csv", {}),
])
def test_guesses_from_file_names(rel, want):
    assert {k: v for k, (v, _token) in _name_guesses(rel).items()} == want


def test_draft_is_deterministic(exports):
    root, _ = exports
    a, b = draft_dataset(root), draft_dataset(root)
    assert (a.yaml_text, a.trials_text) == (b.yaml_text, b.trials_text)


def test_odd_file_names_still_give_a_readable_draft(tmp_path, capsys):
    """A calibration folder with '#' and ':' in its name, a file name with a newline, one
    that is not UTF-8, an unnamed single-camera track: the draft reads back as drafted
    (checked inside draft_dataset) and says what it skipped."""
    from threep_analysis.io.dlt import write_coefs
    from threep_analysis.io.dltdv import write_xypts

    root = tmp_path / "odd"
    write_coefs(root / "cal #1: µ" / "rigDLTcoefs.csv", rig_coefs(2))
    uv = np.full((10, 1, 2), 100.0)
    write_xypts(root / "trial\nAxypts.csv", {"pt1": uv, "pt2": uv + 5})
    (root / os.fsdecode(b"bad\xffname.csv")).write_text("time_s,force_mN\n0,1\n0.001,2\n")
    rc, out, err = _init(root, capsys)
    assert rc == 0, err
    assert "bad\\xffname.csv: skipped: the name is not UTF-8" in err
    meta = yaml.safe_load((root / "dataset.yaml").read_text(encoding="utf-8"))
    assert meta["instruments"]["cameras"]["calibration"] == "cal #1: µ/rigDLTcoefs.csv"
    (row,) = _rows(root / "trials.csv")
    assert row["file"] == "trial\nAxypts.csv" and row["trial"] == "trial_A"
    # one camera: a bench track; both bench experiments use the bench setup
    assert row["experiment"] == "TODO: transmission_bench or transmission_sweep"
    assert row["setup"] == "bench"
    assert set(meta["points"]) == {"transmission_bench", "transmission_sweep"}


def test_unreadable_calibration_is_a_note_and_a_todo(exports, capsys):
    root, _ = exports
    (root / "calibration" / "rigDLTcoefs.csv").write_text("1,2\n3,4\n")
    rc, out, err = _init(root, capsys)
    assert rc == 0, err
    assert "calibration/rigDLTcoefs.csv: skipped: a DLT coefficient file that cannot be read" in err
    text = (root / "dataset.yaml").read_text(encoding="utf-8")
    assert "calibration: TODO" in text and "no readable DLT coefficient file" in text
    probs = [str(p) for p in validate_dataset(root)]
    assert "dataset.yaml, key instruments.cameras.calibration: TODO not filled: write the " \
           "DLT coefficient file (11 rows, one column per camera), relative to this folder " \
           "(docs/data-format.md, \"dataset.yaml\")" in probs


def test_force_traces_only_give_an_empty_point_map(exports, capsys, tmp_path):
    root, truth = exports
    only = tmp_path / "forces"
    (only / "force").mkdir(parents=True)
    for name in ("drag_1.csv", "pull_f080.csv"):
        (only / "force" / name).write_bytes((root / "force" / name).read_bytes())
    assert _init(only, capsys)[0] == 0
    meta = yaml.safe_load((only / "dataset.yaml").read_text(encoding="utf-8"))
    assert meta["points"] == {} and "cameras" not in meta["instruments"]
    assert sorted(meta["instruments"]) == ["force_sensor", "stage"]
    _fill(only, {k: v for k, v in truth.items() if k.startswith("force/")})
    probs = validate_dataset(only)
    assert errors_of(probs) == [], format_report(probs, only)
