"""The `threep` command: help, numeric ranges, one error style, --force, progress, paths.

Error style (src/threep_analysis/cli.py): ``threep <command>: error: ...`` on stderr;
exit 2 for a wrong command line (one line), exit 1 for wrong data; never a traceback.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from pathlib import Path

import pytest

from threep_analysis import cli
from threep_analysis.cli import build_parser, main
from threep_analysis.progress import Progress

THREEP = [sys.executable, "-m", "threep_analysis.cli"]
REPO = Path(__file__).resolve().parents[1]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_help_lists_subcommands() -> None:
    out = subprocess.run([*THREEP, "--help"], capture_output=True, text=True, check=True).stdout
    for cmd in ("init", "validate", "lab", "model", "gap", "view"):
        assert cmd in out


@pytest.mark.parametrize(
    "argv",
    [["lab", "generate", "--help"], ["model", "sweep", "--help"], ["gap", "diagnose", "--help"],
     ["gap", "benchmark", "--help"], ["view", "--help"], ["validate", "--help"],
     ["init", "--help"]],
)
def test_subcommand_help(argv: list[str], capsys) -> None:
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith(f"usage: threep {' '.join(argv[:-1])}")


# --- numeric options: range, help, one-line usage errors --------------------------------

SWEEP = ["model", "sweep", "--model", "stochastic"]
GEN = ["lab", "generate", "--out", "D", "--truth", "T.json"]

# (argv, option, the accepted range as the message states it, what is wrong)
BAD_NUMBERS = [
    ([*SWEEP, "--gamma", "-1"], "--gamma", "accepted: 0 <= G <= 1", "-1 is out of range"),
    ([*SWEEP, "--gamma", "3"], "--gamma", "accepted: 0 <= G <= 1", "3 is out of range"),
    ([*SWEEP, "--gamma", "nan"], "--gamma", "accepted: 0 <= G <= 1", "'nan' is not a finite number"),
    ([*SWEEP, "--gamma", "one"], "--gamma", "accepted: 0 <= G <= 1", "'one' is not a number"),
    ([*SWEEP, "--beta", "7"], "--beta", "accepted: 0 <= B <= 1", "7 is out of range"),
    ([*SWEEP, "--beta=-inf"], "--beta", "accepted: 0 <= B <= 1", "'-inf' is not a finite number"),
    ([*SWEEP, "--seeds", "0"], "--seeds", "accepted: integer 1 <= N <= 1000", "0 is out of range"),
    ([*SWEEP, "--seeds", "2.5"], "--seeds", "accepted: integer 1 <= N <= 1000",
     "'2.5' is not an integer"),
    ([*SWEEP, "--freqs", "10:2000:10"], "--freqs", "each 1 <= f <= 1000 Hz",
     "'10:2000:10': 1010 Hz is out of range"),
    ([*SWEEP, "--freqs", "10:1000:0.5"], "--freqs", "at most 1000 frequencies",
     "'10:1000:0.5' gives 1981 frequencies, more than 1000"),
    # every frequency in 1 <= f <= 1000 Hz (the models' period 1/f stays finite); empty
    # items, nan, inf and ranges of astronomically many frequencies are usage errors
    ([*SWEEP, "--freqs", "1e-300"], "--freqs", "each 1 <= f <= 1000 Hz",
     "'1e-300': 1e-300 Hz is out of range"),
    ([*SWEEP, "--freqs", "0.999"], "--freqs", "each 1 <= f <= 1000 Hz",
     "'0.999': 0.999 Hz is out of range"),
    ([*SWEEP, "--freqs", "1e308"], "--freqs", "each 1 <= f <= 1000 Hz",
     "'1e308': 1e+308 Hz is out of range"),
    ([*SWEEP, "--freqs", "nan"], "--freqs", "each 1 <= f <= 1000 Hz",
     "'nan': frequencies must be finite and > 0 Hz"),
    ([*SWEEP, "--freqs", "10,inf"], "--freqs", "each 1 <= f <= 1000 Hz",
     "'10,inf': frequencies must be finite and > 0 Hz"),
    ([*SWEEP, "--freqs", "10,,20"], "--freqs", "or a,b,c",
     "'10,,20': item 2 of 3 is empty (two commas in a row, or a comma at an end)"),
    ([*SWEEP, "--freqs", "10,20,"], "--freqs", "or a,b,c", "'10,20,': item 3 of 3 is empty"),
    ([*SWEEP, "--freqs", "1:1e308:1e-308"], "--freqs", "at most 1000 frequencies",
     "'1:1e308:1e-308' gives more than 1000 frequencies"),
    ([*SWEEP, "--freqs", "10:nan:1"], "--freqs", "at most 1000 frequencies",
     "'10:nan:1': expected 'start:stop:step'"),
    ([*GEN, "--seed", "-3"], "--seed", "accepted: integer 0 <= N <= 4294967295",
     "-3 is out of range"),
    ([*GEN, "--seed", "1e3"], "--seed", "accepted: integer 0 <= N <= 4294967295",
     "'1e3' is not an integer"),
    ([*GEN, "--effect", "claw_slip=-1"], "--effect", "accepted: 0 <= STRENGTH <= 10",
     "claw_slip: strength -1 is out of range"),
    ([*GEN, "--effect", "transmission_compliance=2.5"], "--effect",
     "accepted: 0 <= STRENGTH <= 2", "transmission_compliance: strength 2.5 is out of range"),
    ([*GEN, "--effect", "wall_contact=nan"], "--effect", "accepted: 0 <= STRENGTH <= 10",
     "wall_contact: strength 'nan' is not a finite number"),
    (["gap", "benchmark", "--n", "0"], "--n", "accepted: integer 1 <= N <= 999", "0 is out of range"),
    (["gap", "benchmark", "--n", "1000"], "--n", "accepted: integer 1 <= N <= 999",
     "1000 is out of range"),
    (["gap", "benchmark", "--seed", "x"], "--seed", "accepted: integer 0 <= N <= 4294967295",
     "'x' is not an integer"),
    (["gap", "benchmark", "--n-boot-test", "0"], "--n-boot-test",
     "accepted: integer 1 <= B <= 9999", "0 is out of range"),
    (["view", "T", "--port", "80"], "--port", "accepted: integer 1024 <= PORT <= 65535",
     "80 is out of range"),
    (["view", "T", "--port", "70000"], "--port", "accepted: integer 1024 <= PORT <= 65535",
     "70000 is out of range"),
    (["view", "T", "--threshold", "0"], "--threshold", "accepted: 0 < MM_S <= 10000 mm/s",
     "0 is out of range"),
    (["view", "T", "--threshold", "inf"], "--threshold", "accepted: 0 < MM_S <= 10000 mm/s",
     "'inf' is not a finite number"),
]


@pytest.mark.parametrize("argv,option,accepted,problem", BAD_NUMBERS,
                         ids=[f"{a[1]}{o}={a[-1]}" for a, o, _, _ in BAD_NUMBERS])
def test_bad_number_is_one_line_usage_error(argv, option, accepted, problem, tmp_path,
                                            monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    sub = " ".join(w for w in argv[:2] if not w.startswith("-") and w != "T")
    rc, out, err = _run([*argv, *(["--out", "s.csv"] if argv[:2] == SWEEP[:2] else [])], capsys)
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"threep {sub}: error: argument {option}: {problem}")
    assert accepted in err
    assert err.rstrip().endswith(f"(see `threep {sub} --help`)")
    assert out == "" and list(tmp_path.iterdir()) == []


def test_bad_number_through_the_installed_command(tmp_path) -> None:
    """The issue's case, as a user runs it: no traceback, exit 2, one line."""
    res = subprocess.run([*THREEP, "model", "sweep", "--model", "deterministic", "--gamma", "-1",
                          "--out", str(tmp_path / "s.csv")], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr == ("threep model sweep: error: argument --gamma: -1 is out of range; "
                          "accepted: 0 <= G <= 1 (see `threep model sweep --help`)\n")
    assert not (tmp_path / "s.csv").exists()


def test_freqs_flag_named_once(capsys) -> None:
    rc, _, err = _run(["model", "sweep", "--model", "deterministic", "--freqs", "250:10:10",
                       "--out", "x.csv"], capsys)
    assert rc == 2
    assert err.count("--freqs") == 1
    assert err.startswith("threep model sweep: error: argument --freqs: '250:10:10': expected "
                          "'start:stop:step' (inclusive stop, step > 0)")


def _leaves(parser: argparse.ArgumentParser):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield parser
    for a in subs:
        for p in a.choices.values():
            yield from _leaves(p)


def test_every_numeric_option_has_a_range_and_a_default_in_its_help() -> None:
    leaves = list(_leaves(build_parser()))
    assert {p.prog for p in leaves} == {
        "threep init", "threep validate", "threep lab generate", "threep model sweep", "threep gap diagnose",
        "threep gap benchmark", "threep view"}
    numeric = 0
    for p in leaves:
        for a in p._actions:
            if not a.option_strings or a.help == argparse.SUPPRESS or "-h" in a.option_strings:
                continue
            assert a.help, f"{p.prog} {a.option_strings[0]} has no help"
            if isinstance(a.default, int | float) and not isinstance(a.default, bool):
                assert isinstance(a.type, cli.Number), f"{p.prog} {a.option_strings[0]}"
            if isinstance(a.type, cli.Number | cli.Frequencies):
                numeric += 1
                assert a.type.describe() in a.help, f"{p.prog} {a.option_strings[0]}"
            if not a.required and a.default not in (None, False):
                assert f"default: {a.default}" in a.help, f"{p.prog} {a.option_strings[0]}"
            if isinstance(a.type, cli.Number) or a.dest in ("results", "out", "raw_dir"):
                assert "default: " in a.help or a.required, f"{p.prog} {a.option_strings[0]}"
    assert numeric == 10  # seed x2, gamma, beta, freqs, seeds, n, n-boot-test, port, threshold


def test_ranges_match_their_sources() -> None:
    import yaml

    from threep_analysis.gap.benchmark import BENCH_PRESET
    from threep_analysis.gap.stats import DEFAULT_N_BOOT_TEST
    from threep_analysis.model.overlay import DEFAULT_BOUNDS

    schema = yaml.safe_load((REPO / "workflow/schemas/config.schema.yaml").read_text())
    thr = schema["properties"]["claw_threshold_mm_s"]
    assert cli.CLAW_THRESHOLD_RANGE_MM_S == (thr["exclusiveMinimum"], thr["maximum"])
    # the overlay fit searches inside the physical ranges the CLI accepts
    assert DEFAULT_BOUNDS["gamma"] == cli.GAMMA_RANGE
    assert cli.BETA_RANGE[0] <= DEFAULT_BOUNDS["beta"][0] and DEFAULT_BOUNDS["beta"][1] == cli.BETA_RANGE[1]
    bench = next(p for p in _leaves(build_parser()) if p.prog == "threep gap benchmark")
    helps = {a.dest: a.help for a in bench._actions}
    assert f"default: {DEFAULT_N_BOOT_TEST} " in helps["n_boot_test"]
    assert f"default: {BENCH_PRESET}," in helps["preset"]


def test_model_sweep_range_edges_accepted(tmp_path: Path, capsys) -> None:
    out = tmp_path / "s.csv"
    rc, stdout, err = _run(["model", "sweep", "--model", "deterministic", "--gamma", "0",
                            "--freqs", "10,1000", "--out", str(out)], capsys)
    assert rc == 0 and err == "" and stdout == f"wrote {out} (2 frequencies)\n"


def test_model_sweep_says_beta_is_ignored_by_the_deterministic_model(tmp_path, capsys) -> None:
    rc, _, err = _run(["model", "sweep", "--model", "deterministic", "--beta", "0.5",
                       "--freqs", "10", "--out", str(tmp_path / "s.csv")], capsys)
    assert rc == 0
    assert err == ("threep model sweep: note: --beta is ignored by the deterministic model "
                   "(only the stochastic model has a slipping thrust)\n")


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


# --- one error style: usage 2, data 1 -----------------------------------------------------


def test_unknown_option_is_one_line_usage_error(capsys) -> None:
    rc, _, err = _run(["view", "T", "--colour", "red"], capsys)
    assert rc == 2
    assert err == ("threep view: error: unrecognized arguments: --colour red "
                   "(see `threep view --help`)\n")


def test_validate_missing_dataset_is_bad_data_exit_1(tmp_path: Path) -> None:
    res = subprocess.run([*THREEP, "validate", str(tmp_path / "nope")], capture_output=True,
                         text=True)
    assert res.returncode == 1
    assert "Traceback" not in res.stderr
    assert res.stderr.splitlines() == [
        f"threep validate: error: {tmp_path / 'nope'}: 1 problem found",
        f"  {tmp_path / 'nope'}: dataset folder not found"]


def test_lab_generate_rejects_unknown_effect(tmp_path: Path, capsys) -> None:
    rc, _, err = _run(["lab", "generate", "--out", str(tmp_path / "d"), "--truth",
                       str(tmp_path / "t.json"), "--effect", "no_such_effect=1"], capsys)
    assert rc == 2
    assert err.startswith("threep lab generate: error: argument --effect: 'no_such_effect' is "
                          "not an effect of the virtual lab; known: amplitude_rolloff, ")
    assert not (tmp_path / "d").exists()


def test_lab_generate_truth_inside_dataset_is_usage_error(tmp_path: Path, capsys) -> None:
    d = tmp_path / "d"
    rc, _, err = _run(["lab", "generate", "--out", str(d), "--truth", str(d / "t.json")], capsys)
    assert rc == 2
    assert err == (f"threep lab generate: error: --truth {d / 't.json'} is inside the dataset "
                   f"folder {d}; write the truth file outside it (the analysis must never see "
                   "it) (see `threep lab generate --help`)\n")
    assert not d.exists()


def test_gap_diagnose_finds_a_named_dataset_under_raw_dir(tmp_path: Path, capsys) -> None:
    rc, _, err = _run(["gap", "diagnose", "mine", "--results", str(tmp_path / "res"),
                       "--raw-dir", str(tmp_path / "raw")], capsys)
    assert rc == 1
    assert err == (f"threep gap diagnose: error: {tmp_path / 'raw' / 'mine'}: raw dataset folder "
                   "not found (give the folder itself, or its parent with --raw-dir)\n")


def test_view_without_results_names_the_folder_and_the_option(tmp_path: Path, capsys,
                                                              monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    rc, _, err = _run(["view", "loc_free_a100_f050_r1"], capsys)
    assert rc == 1
    assert err.startswith(f"threep view: error: no results of dataset 'demo' in "
                          f"{tmp_path / 'results' / 'demo'} (missing tracks/locomotion.parquet, "
                          "locomotion/kinematics.parquet, locomotion/trials.csv). Point to the "
                          "results folder that holds demo/ with --results DIR (now 'results') "
                          "and pick the dataset with --dataset NAME")
    assert err.count("\n") == 1 and not (tmp_path / "results").exists()


@pytest.mark.parametrize("argv,what", [
    (["view", "../../../tmp/x"], "argument trial: '../../../tmp/x'"),
    (["view", "..", "--save", "o.rrd"], "argument trial: '..'"),
    (["view", "T", "--dataset", "../etc"], "argument --dataset: '../etc'"),
    (["view", "T", "--dataset", ""], "argument --dataset: ''"),
])
def test_view_names_cannot_leave_the_results_folder(argv, what, tmp_path, monkeypatch,
                                                    capsys) -> None:
    monkeypatch.chdir(tmp_path)
    rc, _, err = _run(argv, capsys)
    assert rc == 2
    assert err.startswith(f"threep view: error: {what} is not a plain name")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv,what", [
    (["gap", "diagnose", "../..", "--results", "R", "--raw-dir", "R"], "argument dataset: "
     "'../..': its last part '..' is not a plain name"),
    (["gap", "diagnose", ".", "--results", "R"], "argument dataset: '.': its last part '.' "
     "is not a plain name"),
    (["gap", "diagnose", "a/..", "--results", "R"], "argument dataset: 'a/..': its last "
     "part '..' is not a plain name"),
    (["gap", "diagnose", ""], "argument dataset: '': its last part '' is not a plain name"),
    (["lab", "generate", "--out", "..", "--truth", "t.json"], "argument --out: '..': its "
     "last part '..' is not a plain name"),
    (["init", ".", "--name", "../x"], "argument --name: '../x' is not a plain name"),
])
def test_every_dataset_name_argument_is_a_plain_name(argv, what, tmp_path, monkeypatch,
                                                     capsys) -> None:
    """Every argument that names a dataset or trial goes through the plain-name check of
    `threep view` (`gap diagnose ../..` read ../../dataset.yaml and wrote R/..)."""
    monkeypatch.chdir(tmp_path / ".." if argv[:2] != ["init", "."] else tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, _, err = _run(argv, capsys)
    sub = " ".join(argv[:2]) if argv[0] in ("gap", "lab") else argv[0]
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith(f"threep {sub}: error: {what}"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_dataset_and_trial_arguments_all_use_the_plain_name_check() -> None:
    """The class: every argument of every subcommand whose value names a dataset or trial
    (dest dataset / trial / name, or lab generate's --out) is typed plain_name or
    dataset_folder. `threep validate DATASET` is a folder that is only read, never joined
    under another folder (`threep validate .` checks the current folder)."""
    found = []
    for p in _leaves(build_parser()):
        for a in p._actions:
            names = (a.dest in ("dataset", "trial", "name") or (
                p.prog == "threep lab generate" and a.dest == "out")) and \
                p.prog != "threep validate"
            if names:
                found.append((p.prog, a.dest))
                assert a.type in (cli.plain_name, cli.dataset_folder), (p.prog, a.dest)
    assert {("threep view", "trial"), ("threep view", "dataset"), ("threep init", "name"),
            ("threep gap diagnose", "dataset"), ("threep lab generate", "out")} <= set(found)


def test_a_gap_diagnose_folder_path_without_dataset_yaml_is_not_a_name(tmp_path,
                                                                       capsys) -> None:
    rc, _, err = _run(["gap", "diagnose", str(tmp_path / "nosuch"), "--results",
                       str(tmp_path / "R")], capsys)
    assert rc == 1
    assert err == (f"threep gap diagnose: error: {tmp_path / 'nosuch'}: raw dataset folder "
                   "not found (no dataset.yaml there; give the folder itself, or a plain name "
                   "and its parent with --raw-dir)\n")


def test_numpy_floating_point_problems_never_leak_as_warnings(tmp_path, monkeypatch,
                                                              capsys) -> None:
    """A model that divides by zero or overflows is a bad-data error naming the model, not
    a RuntimeWarning with a source line (the class behind `--freqs 1e-300`)."""
    import numpy as np

    import threep_analysis.model.sweep as sw

    def broken(*a, **kw):
        return np.array([1.0]) / np.array([0.0])

    monkeypatch.setattr(sw, "sweep", broken)
    rc, out, err = _run(["model", "sweep", "--model", "deterministic", "--freqs", "10",
                         "--out", str(tmp_path / "s.csv")], capsys)
    assert rc == 1 and out == ""
    assert err == ("threep model sweep: error: the deterministic model is not finite for "
                   "these parameters (divide by zero encountered in divide); nothing "
                   "written\n")
    assert not (tmp_path / "s.csv").exists()


def test_view_missing_rrd_is_bad_data(tmp_path: Path, capsys) -> None:
    rc, _, err = _run(["view", "T", "--rrd", str(tmp_path / "x.rrd")], capsys)
    assert rc == 1
    assert err == f"threep view: error: {tmp_path / 'x.rrd'}: no such recording (check --rrd)\n"


# --- lab generate: --force, progress, paths -----------------------------------------------


@pytest.mark.parametrize("existing", ["folder", "truth"])
def test_lab_generate_refuses_to_overwrite_without_force(existing, tmp_path, capsys,
                                                         monkeypatch) -> None:
    import threep_analysis.lab.generate as gen

    calls = []
    monkeypatch.setattr(gen, "generate_dataset", lambda *a, **k: calls.append((a, k)))
    out, truth = tmp_path / "raw" / "d", tmp_path / "t.json"
    if existing == "folder":
        out.mkdir(parents=True)
        (out / "trials.csv").write_text("mine\n")
        what = f"{out} exists and is not empty"
    else:
        truth.write_text("{}")
        what = f"{truth} exists"
    rc, _, err = _run(["lab", "generate", "--out", str(out), "--truth", str(truth)], capsys)
    assert rc == 2 and calls == []
    assert err == (f"threep lab generate: error: {what}: refusing to overwrite; pass --force to "
                   "replace it, or choose another --out / --truth (see `threep lab generate "
                   "--help`)\n")
    assert (out / "trials.csv").read_text() == "mine\n" if existing == "folder" else \
        truth.read_text() == "{}"
    rc, stdout, _ = _run(["lab", "generate", "--out", str(out), "--truth", str(truth),
                          "--force", "--seed", "7"], capsys)
    assert rc == 0 and len(calls) == 1 and calls[0][1]["seed"] == 7
    assert stdout == (f"wrote dataset {out} (dataset.yaml, trials.csv and its data files) and "
                      f"truth {truth}\n")


@pytest.mark.parametrize("which", ["out", "truth"])
def test_lab_generate_out_file_or_truth_folder_is_usage_error(which, tmp_path, capsys) -> None:
    out, truth = tmp_path / "d", tmp_path / "t.json"
    if which == "out":
        out.write_text("x")
        msg = f"--out {out} is a file, not a folder; choose another --out"
    else:
        truth.mkdir()
        msg = f"--truth {truth} is a folder; give a file name, e.g. {truth / 'truth.json'}"
    rc, _, err = _run(["lab", "generate", "--out", str(out), "--truth", str(truth), "--force"],
                      capsys)
    assert rc == 2
    assert err == f"threep lab generate: error: {msg} (see `threep lab generate --help`)\n"


def test_model_sweep_says_seeds_are_ignored_by_the_deterministic_model(tmp_path, capsys) -> None:
    rc, _, err = _run(["model", "sweep", "--model", "deterministic", "--seeds", "3",
                       "--freqs", "10", "--out", str(tmp_path / "s.csv")], capsys)
    assert rc == 0
    assert err == ("threep model sweep: note: --seeds is ignored by the deterministic model "
                   "(it has no randomness)\n")


def test_unwritable_output_is_bad_data_not_a_traceback(tmp_path, capsys) -> None:
    (tmp_path / "f").write_text("x")  # a file where a folder is needed
    rc, out, err = _run(["model", "sweep", "--model", "deterministic", "--freqs", "10",
                         "--out", str(tmp_path / "f" / "s.csv")], capsys)
    assert rc == 1 and out == ""
    assert err == (f"threep model sweep: error: cannot write {tmp_path / 'f' / 's.csv'}: "
                   "Not a directory\n")
    assert err.count("\n") == 1


def test_lab_generate_empty_folder_needs_no_force(tmp_path, capsys, monkeypatch) -> None:
    import threep_analysis.lab.generate as gen

    monkeypatch.setattr(gen, "generate_dataset", lambda *a, **k: None)
    (tmp_path / "d").mkdir()
    assert main(["lab", "generate", "--out", str(tmp_path / "d"), "--truth",
                 str(tmp_path / "t.json")]) == 0


def test_lab_generate_reports_progress_and_paths(tmp_path: Path, capsys) -> None:
    """Real quick-preset generation, stderr not a terminal: plain progress lines, one step
    per trial and per full-amplitude condition of the expected-speed ensemble, then the
    paths written on stdout."""
    import pandas as pd

    from threep_analysis.lab.params import PRESETS

    out, truth = tmp_path / "raw" / "q", tmp_path / "q.json"
    rc, stdout, err = _run(["lab", "generate", "--preset", "quick", "--out", str(out),
                            "--truth", str(truth), "--seed", "3"], capsys)
    assert rc == 0
    plan = PRESETS["quick"]
    n_ensemble = sum(a == 1.0 for _, a in plan["loc_conditions"]) * len(plan["loc_frequencies_hz"])
    n = len(pd.read_csv(out / "trials.csv")) + n_ensemble
    assert n == 67
    lines = err.splitlines()
    assert lines[0] == f"threep lab generate: 0/{n} steps (0 %), 0 s elapsed"
    assert lines[-1].startswith(f"threep lab generate: {n}/{n} steps (100 %), ")
    assert lines[-1].endswith(" s elapsed (sweep_f250)")
    assert stdout == (f"wrote dataset {out} (dataset.yaml, trials.csv and its data files) and "
                      f"truth {truth}\n")
    rc, _, err = _run(["lab", "generate", "--preset", "quick", "--out", str(out),
                       "--truth", str(truth)], capsys)
    assert rc == 2 and "refusing to overwrite" in err


# --- progress -----------------------------------------------------------------------------


def test_progress_plain_lines_are_periodic() -> None:
    t = [0.0]
    buf = io.StringIO()
    p = Progress("threep x", "steps", stream=buf, interval_s=10.0, clock=lambda: t[0],
                 heartbeat=False)
    assert p.tty is False
    p.start(4)
    for i, dt in enumerate([3.0, 8.0, 1.0, 30.0], start=1):  # at 3, 11, 12, 42 s
        t[0] += dt
        p(i, 4, f"u{i}")
    p.close()
    assert buf.getvalue().splitlines() == [
        "threep x: 0/4 steps (0 %), 0 s elapsed",
        "threep x: 2/4 steps (50 %), 11 s elapsed, about 11 s left (u2)",
        "threep x: 4/4 steps (100 %), 42 s elapsed (u4)",
    ]


def test_progress_heartbeat_repeats_the_state_while_a_unit_runs() -> None:
    import time

    buf = io.StringIO()
    with Progress("threep x", "stages", stream=buf, interval_s=0.2) as p:
        p.start(2)
        p(1, 2, "b000 generated")
        time.sleep(0.9)  # one long unit: heartbeat lines, no update
        p(2, 2, "b000 diagnosed")
    lines = buf.getvalue().splitlines()
    beats = [ln for ln in lines if ln.startswith("threep x: 1/2 stages (50 %)")]
    assert len(beats) >= 2 and all(ln.endswith("(b000 generated)") for ln in beats)
    assert lines[-1].startswith("threep x: 2/2 stages (100 %)")
    assert lines[-1].endswith("(b000 diagnosed)")


def test_progress_on_a_terminal_draws_a_tqdm_bar() -> None:
    buf = io.StringIO()
    with Progress("threep x", "steps", stream=buf, tty=True) as p:
        p.start(5)
        for i in range(1, 6):
            p(i, 5, f"u{i}")
    text = buf.getvalue()
    assert "\r" in text and "threep x: 100%" in text and "5/5" in text and "u5" in text


def test_gap_benchmark_reports_progress_and_paths(tmp_path, capsys, monkeypatch) -> None:
    import threep_analysis.gap.benchmark as bm

    def fake_run_one(index, seed, work_dir, n_boot_test, preset, cause, on_stage):
        for s in bm.RUN_STAGES:
            on_stage(s)
        return {"index": index, "dataset": f"b{index:03d}", "cause": {}, "true_effects": [],
                "status": "no_gap", "predicted_effects": [], "selected": None, "correct": True,
                "resonance_f0_error_hz": None, "bands": [], "no_effect_speed_bands": None,
                "closed_fraction": None}

    monkeypatch.setattr(bm, "run_one", fake_run_one)
    monkeypatch.setattr(bm, "_figure", lambda agg, path: path.write_bytes(b"png"))
    out = tmp_path / "b"
    rc, stdout, err = _run(["gap", "benchmark", "--n", "2", "--seed", "5", "--out", str(out)],
                           capsys)
    assert rc == 0
    lines = err.splitlines()
    assert lines[0] == "threep gap benchmark: 0/6 stages (0 %), 0 s elapsed"
    assert lines[-1].startswith("threep gap benchmark: 6/6 stages (100 %), ")
    assert lines[-1].endswith("(b001 diagnosed)")
    assert stdout.splitlines()[0].startswith("benchmark n=2: accuracy 1.00")
    assert stdout.splitlines()[1] == (f"wrote {out / 'benchmark.json'}, {out / 'benchmark.png'} "
                                      f"and the datasets, results and hidden causes under "
                                      f"{out / 'work'}")
    assert (out / "benchmark.json").is_file()


def test_effect_strength_limits_hold_in_the_lab_api_too() -> None:
    """The CLI's --effect range is the lab's own (lab.params.EFFECT_STRENGTH_MAX)."""
    from threep_analysis.lab.params import EFFECT_STRENGTH_MAX, resolve_effects

    assert resolve_effects({"transmission_compliance": 2.0})["transmission_compliance"] == 2.0
    with pytest.raises(ValueError, match=r"effect 'transmission_compliance': strength must be "
                                         r"a number in \[0, 2\], got 2\.5"):
        resolve_effects({"transmission_compliance": 2.5})
    with pytest.raises(ValueError, match=r"strength must be a number in \[0, 10\], got 11"):
        resolve_effects({"claw_slip": 11})
    assert set(EFFECT_STRENGTH_MAX) == set(resolve_effects(None))
