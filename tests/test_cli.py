"""The `threep` command: help lists the subcommands; bad input gives a report and exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from threep_analysis.cli import build_parser, main

THREEP = [sys.executable, "-m", "threep_analysis.cli"]


def test_help_lists_subcommands() -> None:
    out = subprocess.run([*THREEP, "--help"], capture_output=True, text=True, check=True).stdout
    for cmd in ("validate", "lab", "model", "gap", "view"):
        assert cmd in out


@pytest.mark.parametrize(
    "argv",
    [["lab", "generate", "--help"], ["model", "sweep", "--help"], ["gap", "diagnose", "--help"],
     ["view", "--help"], ["validate", "--help"]],
)
def test_subcommand_help(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 0


def test_validate_missing_dataset_is_a_report_not_a_traceback(tmp_path: Path) -> None:
    res = subprocess.run([*THREEP, "validate", str(tmp_path / "nope")], capture_output=True,
                         text=True)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "nope" in res.stderr


def test_lab_generate_rejects_unknown_effect(tmp_path: Path, capsys) -> None:
    rc = main(["lab", "generate", "--out", str(tmp_path / "d"), "--truth",
               str(tmp_path / "t.json"), "--effect", "no_such_effect=1"])
    assert rc == 2
    assert "no_such_effect" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_model_sweep_bad_freqs_is_exit_2(tmp_path: Path, capsys) -> None:
    rc = main(["model", "sweep", "--model", "deterministic", "--freqs", "10:abc",
               "--out", str(tmp_path / "s.csv")])
    assert rc == 2
    assert "--freqs" in capsys.readouterr().err
    assert not (tmp_path / "s.csv").exists()


def test_model_sweep_writes_csv(tmp_path: Path) -> None:
    import pandas as pd

    out = tmp_path / "s.csv"
    rc = main(["model", "sweep", "--model", "deterministic", "--gamma", "1", "--freqs",
               "10:50:20", "--out", str(out)])
    assert rc == 0
    df = pd.read_csv(out)
    assert list(df["frequency_hz"]) == [10.0, 30.0, 50.0]
    # no slip at low frequency: mean speed = 4 A f with A = 0.89 mm
    assert abs(df["mean_speed_mm_s"].iloc[0] - 4 * 0.89 * 10) < 1e-6


def test_gap_diagnose_finds_a_named_dataset_under_raw_dir(tmp_path: Path, capsys) -> None:
    assert main(["gap", "diagnose", "mine", "--results", str(tmp_path / "res"),
                 "--raw-dir", str(tmp_path / "raw")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'raw' / 'mine'}: raw dataset folder not found" in err
    assert "Traceback" not in err
