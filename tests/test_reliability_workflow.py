"""Reliability of the Snakemake workflow as a whole: bad input that must stop the run with
a named problem (no traceback, nothing under the failing job's output names), safety
(paths stay in the dataset folder, safe YAML, no pickle/eval of dataset content, viewer on
127.0.0.1), determinism of two cold runs, and a SIGKILLed run restarted with
``--rerun-incomplete``.

Default suite: the bad-input and safety tests (a few small workflow runs on the tiny
io_helpers dataset, up to ``summary.json`` only). ``-m slow``: determinism and interruption
(two more full workflow runs of the quick dataset, ~70 s each on 2 cores; they share the
session's ``quick_run`` as the uninterrupted reference).

Faults of the workflow as a program (default suite; docs/reliability.md, "Workflow,
concurrency and faults"): shell metacharacters in folder names and the static `:q` check
of every shell command, the results-folder run lock (a second run, a killed holder), the
cleanup of a killed run's temporaries, and a full disk in the stage verbs.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import reliability_helpers as H
from io_helpers import make_good_dataset
from workflow_helpers import REPO, SNAKEMAKE, run_snakemake

from threep_analysis.atomic import TEMP_NAME
from threep_analysis.runlock import LOCK_NAME

LOC3D = "tracks/loc_free_f050xyzpts.csv"


def _workflow_fails(tmp_path: Path, raw: Path, *needles: str) -> str:
    """Run the workflow up to summary.json; assert it stops with every needle in its output,
    no Python traceback, no summary.json and only complete files under final names."""
    res_root = tmp_path / "results"
    target = str(res_root / raw.name / "summary.json")
    res = run_snakemake(tmp_path / "work", raw.name, raw.parent, res_root, target, check=False)
    text = res.stdout + res.stderr
    assert res.returncode != 0, text[-2000:]
    assert "Traceback" not in text, text[-3000:]
    for n in needles:
        assert n in text, (n, text[-3000:])
    assert not Path(target).exists()
    for p in res_root.rglob("*"):
        if p.is_file() and "logs" not in p.parts:
            H.parses(p)
    return text


@pytest.fixture
def tiny(tmp_path) -> Path:
    """The io_helpers dataset without its bench trial: the transmission job (2000-resample
    bootstrap, ~10 s) would otherwise often start beside the failing ingest job."""
    raw = make_good_dataset(tmp_path / "raw" / "tiny")
    H.keep_trials(raw, lambda df: df["experiment"] != "transmission_bench")
    return raw


# --- bad input through the workflow --------------------------------------------------------


def test_workflow_zero_byte_data_file(tmp_path, tiny):
    (tiny / LOC3D).write_bytes(b"")
    _workflow_fails(tmp_path, tiny, "[ingest] bad input",
                    f"{LOC3D}, row 1: empty file or empty header row")
    assert not (tmp_path / "results" / "tiny" / "tracks" / "locomotion.parquet").exists()


@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink"])
def test_workflow_paths_cannot_leave_the_dataset(tmp_path, tiny, how):
    """A trial file outside the dataset folder (that exists, so Snakemake happily schedules
    it) is refused by the ingest job, which never reads it."""
    outside = tmp_path / "raw" / "stolenxyzpts.csv"
    shutil.copy(tiny / LOC3D, outside)
    if how == "dotdot":
        rel, msg = "../stolenxyzpts.csv", "path '../stolenxyzpts.csv' escapes the dataset folder"
    elif how == "absolute":
        rel, msg = str(outside), "absolute path"
    else:
        os.symlink(outside, tiny / "tracks" / "linkxyzpts.csv")
        rel, msg = "tracks/linkxyzpts.csv", "resolves outside the dataset folder"
    H.set_cell(tiny, "loc_free_f050", "file", rel)
    _workflow_fails(tmp_path, tiny, "[ingest] bad input", "trials.csv, row 3, column file", msg)


def test_workflow_rejects_python_yaml_tags(tmp_path, tiny):
    """``!!python/...`` tags are refused by the safe loader (with file, line and tag); the
    payload never runs."""
    marker = tmp_path / "PWNED"
    with (tiny / "dataset.yaml").open("a") as f:
        f.write(f"extra: !!python/object/apply:os.system ['touch {marker}']\n")
    _workflow_fails(tmp_path, tiny, "[ingest] bad input", "dataset.yaml, line",
                    "could not determine a constructor for the tag",
                    "python/object/apply:os.system")
    assert not marker.exists()


def test_workflow_non_utf8_trials_csv(tmp_path, tiny):
    b = (tiny / "trials.csv").read_bytes()
    (tiny / "trials.csv").write_bytes(b.replace(b"loc_free_f050,", b"loc_free_f050\xe9,", 1))
    _workflow_fails(tmp_path, tiny, "trials.csv", "decode")


def test_workflow_sibling_xyzres_linked_to_etc_passwd(tmp_path, tiny):
    """A sibling xyzres symlinked to /etc/passwd: the run stops naming the sibling, and no
    byte of the refused file (``root:``) appears in Snakemake's output."""
    import os

    res = tiny / "tracks" / "loc_free_f050xyzres.csv"
    res.unlink()
    os.symlink("/etc/passwd", res)
    text = _workflow_fails(tmp_path, tiny, "tracks/loc_free_f050xyzres.csv",
                           "resolves outside the dataset folder")
    assert "root:x:" not in text and "x:0:0:" not in text, text[-3000:]


def test_workflow_trials_csv_linked_outside(tmp_path, tiny):
    """trials.csv itself symlinked outside: Snakemake refuses it while parsing the
    workflow, before any job, without reading it."""
    import os
    import shutil

    outside = tmp_path / "elsewhere_trials.csv"
    shutil.move(tiny / "trials.csv", outside)
    outside.write_text(outside.read_text() + "SECRET_MARKER,x,x,1,1,1,x\n")
    os.symlink(outside, tiny / "trials.csv")
    text = _workflow_fails(tmp_path, tiny, "trials.csv: path 'trials.csv' resolves outside")
    assert "SECRET_MARKER" not in text


# --- metadata and config, refused while the workflow is parsed (before any job) ----------


def _planning_fails(tmp_path: Path, raw: Path, *needles: str, config=(),
                    results: Path | None = None, target: str | None = None) -> str:
    """``snakemake -n`` on ``raw`` stops while parsing: exit != 0, every needle in its
    output, a WorkflowError and no Python traceback, and no job planned or run.
    ``target``: a rule name (default: the path of summary.json)."""
    res_root = results or tmp_path / "results"
    target = target or str(res_root / raw.name / "summary.json")
    res = run_snakemake(tmp_path / "work", raw.name, raw.parent, res_root, "-n", target,
                        check=False, config=config)
    text = res.stdout + res.stderr
    assert res.returncode != 0, text[-2000:]
    assert "Traceback" not in text and "WorkflowError" in text, text[-3000:]
    assert "Job stats" not in text, text[-3000:]
    for n in needles:
        assert n in text, (n, text[-3000:])
    return text


@pytest.mark.parametrize("bad", ["alias_bomb", "deep_nesting"])
def test_workflow_refuses_unbounded_yaml_while_parsing(tmp_path, tiny, bad):
    """An alias bomb or 3000 nested '[' in dataset.yaml: one WorkflowError naming the
    file, the line and the limit while Snakemake parses the workflow (common.smk reads
    dataset.yaml for the calibration paths); no MemoryError, no RecursionError."""
    import test_validate as V

    (V._alias_bomb if bad == "alias_bomb" else V._deep_nesting)(tiny)
    needle = ("dataset.yaml, line 6: more than 100000 values once YAML aliases"
              if bad == "alias_bomb" else "dataset.yaml, line 42: nested more than 20 levels")
    text = _planning_fails(tmp_path, tiny, needle)
    assert "MemoryError" not in text and "RecursionError" not in text


@pytest.mark.parametrize("item, needle", [
    ("dip_min_rel_dept=0.1", "config: dip_min_rel_dept: unknown key 'dip_min_rel_dept' "
     "(allowed at the top level: bootstrap, claw_threshold_mm_s, dataset, gap_benchmark, "
     "locomotion, raw_dir, results_dir, truth_dir, viewer); did you mean "
     "'locomotion.dip_min_rel_depth'?"),
    ("locomotion={dip_min_rel_depth: 0.1, dip_min_rel_dept: 0.2}",
     "config: locomotion.dip_min_rel_dept: unknown key 'dip_min_rel_dept' (allowed in "
     "locomotion: dip_min_rel_depth); did you mean 'dip_min_rel_depth'?"),
    ("bootstrap={n_resamples: 2000.5, seed: 0}",
     "config: bootstrap.n_resamples: must be an integer (a whole number), got 2000.5"),
    ("claw_threshold_mm_s=nan", "config: claw_threshold_mm_s: must be a finite number, got nan"),
    ("claw_threshold_mm_s=1e400",
     "config: claw_threshold_mm_s: must be a finite number, got inf"),
    ("viewer={trials: [loc_fre_f050]}", "config viewer.trials: 'loc_fre_f050' is not a "
     "locomotion trial of"),
    ("viewer={trials: [drag_1]}", "config viewer.trials: 'drag_1' is not a locomotion trial"),
    ("viewer={trials: loc_free_f050}", "config: viewer.trials: must be 'default', 'all' or "
     "a list of trial ids, got the string 'loc_free_f050'\n"),
    ("viewer={trials: {a: 1}}", "config: viewer.trials: must be 'default', 'all' or a list "
     "of trial ids, got the mapping {'a': '1'}\n"),
    ("viewer={trials: []}", "config: viewer.trials: [] should be non-empty (a list of trial "
     "ids)\n"),
    ("dataset=..", "config: dataset: the string '..' is not allowed (folder name under "
     "raw_dir (letters, digits, '_', '-', '.'; not starting with '-' or '.'))\n"),
    ("dataset=[a, b]", "config: dataset: must be a text, got ['a', 'b']\n(see"),
])
def test_workflow_refuses_bad_config_while_parsing(tmp_path, tiny, item, needle):
    text = _planning_fails(tmp_path, tiny, needle, config=(item,))
    if "loc_fre_" in item:
        assert "did you mean 'loc_free_f050'?" in text


def test_every_config_alternative_says_what_is_allowed():
    """The class behind `viewer.trials: ... is not valid under any of the given schemas`:
    common.smk names every branch of a oneOf/anyOf by its enum, const or description, so
    every branch of every oneOf/anyOf in the config schema has one of them."""
    import yaml

    schema = yaml.safe_load((REPO / "workflow" / "schemas" / "config.schema.yaml").read_text())
    found = []

    def walk(node, where):
        if isinstance(node, dict):
            for k in ("oneOf", "anyOf"):
                for i, b in enumerate(node.get(k, [])):
                    found.append(where)
                    assert {"enum", "const", "description"} & set(b), (where, k, i)
            for k, v in node.items():
                walk(v, f"{where}.{k}")
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{where}[{i}]")

    walk(schema, "")
    assert found  # viewer.trials at least


def test_workflow_integral_float_config_is_the_integer(tmp_path, tiny):
    """``n_resamples: 2000.0`` is 2000: the dry run plans (and the command says 2000)."""
    res = run_snakemake(tmp_path / "work", tiny.name, tiny.parent, tmp_path / "results",
                        "-n", "-p", str(tmp_path / "results" / "tiny" / "summary.json"),
                        config=("bootstrap={n_resamples: 2000.0, seed: 0}",))
    out = res.stdout + res.stderr
    assert "--n-boot 2000 --seed 0" in out and "--n-boot 2000." not in out


def test_workflow_viewer_trial_checked_before_any_job(tmp_path, tiny):
    """An unknown viewer trial stops the run before any job: the previous viewer index is
    still there, nothing else was built."""
    index = tmp_path / "results" / "tiny" / "viewer" / "index.json"
    index.parent.mkdir(parents=True)
    index.write_text("{}")
    res = run_snakemake(tmp_path / "work", tiny.name, tiny.parent, tmp_path / "results",
                        "all", check=False, config=("viewer={trials: [nope]}",))
    assert res.returncode != 0 and "'nope' is not a locomotion trial" in res.stderr
    assert index.read_text() == "{}"
    assert sorted(p.name for p in (tmp_path / "results").rglob("*") if p.is_file()) == \
        ["index.json"]


@pytest.mark.parametrize("where", ["raw_dir", "dataset", "other_dataset"])
def test_workflow_refuses_results_inside_raw_data(tmp_path, tiny, where):
    """results_dir = raw_dir (outputs planned under raw/<dataset>/), inside the dataset
    folder, or inside another dataset folder under raw_dir: refused while parsing."""
    other = make_good_dataset(tiny.parent / "other")
    results = {"raw_dir": tiny.parent, "dataset": tiny / "out",
               "other_dataset": other / "results"}[where]
    _planning_fails(tmp_path, tiny, f"config results_dir='{results}'", "into raw data under",
                    "choose a results_dir outside the dataset folders", results=results)
    assert not (results / "tiny" / "logs").exists()


@pytest.mark.parametrize("where", ["raw_dir", "dataset", "other_dataset", "empty"])
def test_workflow_refuses_gap_benchmark_dir_in_raw_data(tmp_path, tiny, where):
    """gap_benchmark.dir is checked by the same rule as results_dir (every output folder):
    raw_dir, the dataset folder, another dataset folder, or empty (the working directory's
    root) is refused while parsing the gap_benchmark target."""
    other = make_good_dataset(tiny.parent / "other")
    bench = {"raw_dir": tiny.parent, "dataset": tiny, "other_dataset": other / "gap",
             "empty": ""}[where]
    why = {"raw_dir": f"(it is raw_dir='{tiny.parent}')",
           "dataset": f"(it overlaps the dataset folder {tiny})",
           "other_dataset": f"(it is inside the dataset folder {other})"}
    needles = (["config gap_benchmark.dir='': empty; outputs would be written to the "
                "working directory's root: name a folder"] if where == "empty" else
               [f"config gap_benchmark.dir='{bench}': outputs would be written to {bench}, "
                f"into raw data under raw_dir='{tiny.parent}' {why[where]}; raw data are "
                "read only: choose a gap_benchmark.dir outside the dataset folders"])
    _planning_fails(tmp_path, tiny, *needles, target="gap_benchmark",
                    config=(f'gap_benchmark={{n: 1, seed: 0, dir: "{bench}"}}',))
    assert not (other / "gap").exists()


def _header_only(raw: Path) -> None:
    head = (raw / "trials.csv").read_text().splitlines()[0]
    (raw / "trials.csv").write_text(head + "\n")


@pytest.mark.parametrize("target", ["summary", "all", "summary.json"])
@pytest.mark.parametrize("case", ["missing", "trailing_dot", "dataset_is_file",
                                  "raw_dir_is_file", "no_trials_csv", "header_only"])
def test_workflow_refuses_a_missing_dataset_while_parsing(tmp_path, tiny, case, target):
    """For any target that reads the dataset (a rule name like `summary`, `all`, a file):
    the raw_dir must be a folder, the dataset a folder in it with a trials.csv that has
    rows. Otherwise the planning stops with the validator's report naming the folder or
    file (was: the summary job ran and failed with `arguments are required: parts`, or a
    file as raw_dir planned summary.json with exit 0)."""
    raw = tiny
    if case == "missing":
        raw = tiny.parent / "nosuch"
        needles = [f"{raw}: 1 problem found\n  {raw}: dataset folder not found\n"
                   f"(dataset folders under {tiny.parent}: tiny)\n"
                   f"(config dataset='nosuch', raw_dir='{tiny.parent}'; `make demo` "
                   "generates the demo dataset)"]
    elif case == "trailing_dot":
        raw = tiny.parent / "tiny."
        needles = [f"  {raw}: dataset folder not found\n(dataset folders under "
                   f"{tiny.parent}: tiny); did you mean 'tiny'?\n"]
    elif case == "dataset_is_file":
        raw = tiny.parent / "afile"
        raw.write_text("x")
        needles = [f"  {raw}: not a folder (expected a dataset folder with dataset.yaml "
                   "and trials.csv)"]
    elif case == "raw_dir_is_file":
        shutil.rmtree(tiny.parent)
        tiny.parent.write_text("x")
        needles = [f"{tiny.parent}: 1 problem found\n  {tiny.parent}: raw_dir is not a "
                   "folder (expected the folder that holds one folder per dataset)\n"
                   f"(config raw_dir='{tiny.parent}')"]
    elif case == "no_trials_csv":
        (tiny / "trials.csv").unlink()
        needles = [f"{tiny}: 1 problem found\n  trials.csv: missing (every dataset folder "
                   "needs trials.csv)\n"]
    else:
        _header_only(tiny)
        needles = [f"{tiny}: 1 problem found\n  trials.csv: no trials (the table has a "
                   "header but no rows)\n"]
    res_root = tmp_path / "results"
    tgt = str(res_root / raw.name / "summary.json") if target == "summary.json" else target
    _planning_fails(tmp_path, raw, *needles, target=tgt)
    assert not res_root.exists()


def test_workflow_without_dataset_lints_lists_and_plans_the_gap_benchmark(tmp_path):
    """Modes that plan no job (--lint, --list-rules) and the gap benchmark (which reads no
    dataset) work without the dataset folder."""
    raw = tmp_path / "raw"
    raw.mkdir()
    for args in (["--lint"], ["--list-rules"]):
        res = run_snakemake(tmp_path / "work", "nosuch", raw, tmp_path / "results", *args)
        assert "dataset folder not found" not in res.stdout + res.stderr
    res = run_snakemake(tmp_path / "work", "nosuch", raw, tmp_path / "results", "-n",
                        "gap_benchmark",
                        config=(f"gap_benchmark={{n: 2, seed: 0, dir: {tmp_path / 'b'}}}",))
    assert re.search(r"gap_benchmark_one\s+2\b", res.stdout), res.stdout[-2000:]


def test_workflow_refuses_non_finite_metadata(tmp_path, tiny):
    """``robot.mass_mg: .nan`` (which passed the schema and broke the friction stage with a
    TypeError after tracks were written) stops the ingest jobs with the key named."""
    H.edit_meta(tiny, lambda m: m["robot"].__setitem__("mass_mg", float("nan")))
    _workflow_fails(tmp_path, tiny, "[ingest] bad input",
                    "dataset.yaml, key robot.mass_mg: must be a finite number, got nan")
    assert not (tmp_path / "results" / "tiny" / "tracks").exists() or not any(
        (tmp_path / "results" / "tiny" / "tracks").iterdir())


def test_workflow_rate_warning_is_in_the_run_log(tmp_path, tiny):
    """A frame rate out of line with its condition is used, with the warning in the
    ingest job's log."""
    import test_validate as V

    V._rate_doubled(tiny)
    res_root = tmp_path / "results"
    target = res_root / "tiny" / "tracks" / "locomotion.parquet"
    run_snakemake(tmp_path / "work", "tiny", tiny.parent, res_root, str(target))
    assert target.is_file()
    log = (res_root / "tiny" / "logs" / "tracks_locomotion.log").read_text()
    assert "warning: trials.csv, row 8, column rate_hz: rate_hz 1200 is 2 x the 600 Hz" in log


# --- safety -------------------------------------------------------------------------------


def test_yaml_python_tag_rejected_by_loader(tiny, tmp_path):
    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.io.errors import DataError
    from threep_analysis.io.validate import load_yaml

    marker = tmp_path / "PWNED"
    p = tiny / "dataset.yaml"
    p.write_text(p.read_text() + f"x: !!python/object/apply:os.system ['touch {marker}']\n")
    data, issues = load_yaml(p)
    assert data is None and len(issues) == 1
    assert "python/object/apply:os.system" in issues[0].message
    with pytest.raises(DataError, match=r"dataset\.yaml, line \d+"):
        load_dataset(tiny)
    assert not marker.exists()


def test_calibration_path_cannot_leave_the_dataset(tiny):
    from threep_analysis.io.validate import validate_dataset

    H.edit_meta(tiny, lambda m: m["instruments"]["cameras"].__setitem__(
        "calibration", "../../etc/passwd"))
    problems = [str(p) for p in validate_dataset(tiny)]
    assert any(p.startswith("dataset.yaml") and "escapes the dataset folder" in p
               for p in problems), problems


UNSAFE = [
    (re.compile(r"\bpickle\b|\bcPickle\b|\bdill\b|\bmarshal\.loads?\b|\bshelve\b"),
     "pickle-like deserialisation"),
    (re.compile(r"read_pickle|allow_pickle\s*=\s*True"), "pickle through numpy/pandas"),
    (re.compile(r"(?<![\w.])eval\(|\.eval\(|(?<![\w.])exec\("), "eval/exec"),
    (re.compile(r"yaml\.(unsafe_load|full_load|load_all)\(|yaml\.load\((?![^)]*SafeLoader)"
                r"|Loader\s*=\s*yaml\.(Loader|FullLoader|UnsafeLoader)"), "unsafe YAML load"),
    (re.compile(r"__import__\(|importlib\.import_module\("), "dynamic import"),
]


def test_no_pickle_eval_or_unsafe_yaml_in_sources():
    """Nothing in the package or the workflow deserialises or executes dataset content.
    (numba's own cache files under __pycache__ are pickles numba writes and reads itself;
    they are not dataset content and are not scanned.)"""
    files = sorted((REPO / "src").rglob("*.py")) + sorted((REPO / "workflow").rglob("*.smk"))
    files.append(REPO / "Snakefile")
    assert len(files) > 20
    hits = []
    for f in files:
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0]
            for pat, what in UNSAFE:
                if pat.search(code):
                    hits.append(f"{f.relative_to(REPO)}:{i}: {what}: {line.strip()}")
    assert hits == []


def test_unsafe_patterns_are_detected():
    """The scanner above would catch each forbidden call (guards the regexes)."""
    samples = ["pickle.load(f)", "x = eval(s)", "exec(code)", "yaml.load(f)",
               "yaml.load(f, Loader=yaml.Loader)", "np.load(p, allow_pickle=True)",
               "pd.read_pickle(p)", "df.eval('a+b')", "yaml.unsafe_load(s)"]
    for s in samples:
        assert any(p.search(s) for p, _ in UNSAFE), s
    for s in ["ast.literal_eval(s)", "yaml.load(f, Loader=yaml.SafeLoader)", "yaml.safe_load(f)",
              "model.evaluate(x)"]:
        assert not any(p.search(s) for p, _ in UNSAFE), s


def test_web_viewer_loopback_only_is_tested():
    """The live check (server up, listening sockets inspected) is
    tests/test_viewer.py::test_web_viewer_binds_loopback_only; here: the host is fixed and
    no source binds to all interfaces."""
    import test_viewer

    from threep_analysis.viewer import open as viewer_open

    assert callable(test_viewer.test_web_viewer_binds_loopback_only)
    assert viewer_open.HOST == "127.0.0.1"
    for f in (REPO / "src").rglob("*.py"):
        text = f.read_text(encoding="utf-8")
        assert "0.0.0.0" not in text and "'::'" not in text and '"::"' not in text, f


# --- determinism and interrupted runs (slow) ----------------------------------------------


def compare_results(a: Path, b: Path) -> list[str]:
    """Differences between two results folders: SHA-256 of every file except logs/ and
    the atomic writers' hidden temporaries; ``.rrd`` recordings by ``rerun rrd compare``
    (their chunk/row ids are fresh random TUIDs, so bytes always differ)."""
    def hashes(root):
        return {k: v for k, v in H.file_hashes(root, exclude_suffixes=(".rrd",)).items()
                if not Path(k).name.startswith(".")}

    ha, hb = hashes(a), hashes(b)
    diffs = [f"only in one run: {k}" for k in sorted(set(ha) ^ set(hb))]
    diffs += [f"bytes differ: {k}" for k in sorted(set(ha) & set(hb)) if ha[k] != hb[k]]
    rerun = Path(sys.executable).with_name("rerun")
    ra = sorted(p.relative_to(a) for p in a.rglob("*.rrd") if not p.name.startswith("."))
    rb = sorted(p.relative_to(b) for p in b.rglob("*.rrd") if not p.name.startswith("."))
    if ra != rb:
        diffs.append(f"recordings differ: {ra} vs {rb}")
    for rel in ra:
        if rel in rb:
            r = subprocess.run([str(rerun), "rrd", "compare", "--unordered", str(a / rel),
                                str(b / rel)], capture_output=True, text=True,
                               env={**os.environ, "CI": "1"})
            if r.returncode != 0:
                diffs.append(f"rrd differs: {rel}: {(r.stdout + r.stderr)[-300:]}")
    return diffs


@pytest.mark.slow
def test_two_cold_runs_are_byte_identical(quick_run, tmp_path):
    """A second cold run (fresh working and results folders, same raw bytes) gives
    byte-identical tables, summary.json, figures (PNG, PDF, CSV) and model outputs."""
    root = tmp_path / "cold"
    shutil.copytree(quick_run["raw"], root / "raw")
    shutil.copytree(quick_run["truth"].parent, root / "truth")  # the fixture's run had it
    run_snakemake(root / "work", "quick", root / "raw", root / "results", "all",
                  truth_dir=root / "truth")
    diffs = compare_results(quick_run["results"], root / "results" / "quick")
    assert diffs == []
    assert any(k.endswith(".png") for k in H.file_hashes(quick_run["results"]))


def _final_files(res: Path) -> list[Path]:
    return [p for p in res.rglob("*") if p.is_file() and "logs" not in p.parts
            and not p.name.startswith(".")]


@pytest.mark.slow
@pytest.mark.parametrize("trigger", ["tracks/locomotion.parquet", "figures/fig4.png"])
def test_sigkill_midway_then_rerun_incomplete(quick_run, tmp_path, trigger):
    """SIGKILL the snakemake process group while jobs run -- once ``trigger`` exists: the
    locomotion tracks (measurement jobs starting) or the first figure (the figures job is
    writing PNG/PDF/CSV files) -- check no final name holds a truncated file, restart with
    ``--rerun-incomplete`` and compare with the uninterrupted run."""
    root = tmp_path / "killed"
    shutil.copytree(quick_run["raw"], root / "raw")
    shutil.copytree(quick_run["truth"].parent, root / "truth")  # as in the fixture's run
    res = root / "results" / "quick"
    base = [str(SNAKEMAKE), "--snakefile", str(REPO / "Snakefile"), "--directory",
            str(root / "work"), "--cores", "2"]
    cfg = ["--config", "dataset=quick", f"raw_dir={root / 'raw'}",
           f"results_dir={root / 'results'}", f"truth_dir={root / 'truth'}"]
    (root / "work").mkdir(parents=True)
    with open(root / "first.log", "w") as log:
        proc = subprocess.Popen([*base, "all", *cfg], stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + 170
            while not (res / trigger).exists():
                assert proc.poll() is None, "workflow ended before it could be killed"
                assert time.monotonic() < deadline, f"{trigger} never appeared"
                time.sleep(0.02)
            time.sleep(0.3)  # let the running jobs write
            assert proc.poll() is None, "killed too late: the run had finished"
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert "Finished jobid: 0 (Rule: all)" not in (root / "first.log").read_text()
    for p in _final_files(res):  # whatever holds a final name is complete
        H.parses(p)
    # besides complete files: only the atomic writer's temporaries and the (dead) run lock
    leftovers = [p.name for p in res.rglob(".*") if p.is_file()]
    assert all(TEMP_NAME.fullmatch(n) or n == LOCK_NAME for n in leftovers), leftovers
    subprocess.run([*base, "--unlock", *cfg], check=True, capture_output=True)
    r = subprocess.run([*base, "all", "--rerun-incomplete", *cfg], capture_output=True,
                       text=True)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert compare_results(quick_run["results"], res) == []
    # the restart removed the killed run's temporaries and released its own lock
    assert [p for p in res.rglob(".*") if p.is_file()] == []

def test_quick_run_has_no_silent_nan(quick_run):
    """On the shared quick workflow run: every summary value/CI is finite (or explained),
    every excluded trial has a reason, and no figure CSV has a NaN in a plotted y column
    (except documented tracking gaps in Fig. 6, <= 10 % of its rows)."""
    import json

    s = json.loads((quick_run["results"] / "summary.json").read_text())
    assert {"quantities", "excluded_trials"} <= set(s)
    assert H.silent_nans(s) == []
    assert all(e["trial"] and e["stage"] and e["reason"] for e in s["excluded_trials"])
    csvs = sorted((quick_run["results"] / "figures").glob("*.csv"))
    assert {c.stem for c in csvs} == set(H.FIGURE_Y)
    assert [m for c in csvs for m in H.figure_nans(c)] == []


_WRITE_TO = re.compile(r"\.(to_parquet|to_csv|to_json|savefig|save)\(\s*([\w.]+)")
_WRITE_ON = re.compile(r"([\w.\]\)]+)\.(write_text|write_bytes)\(")


_TEMP_VAR = re.compile(r"tmp(_[a-z]+)?")
"""Names of ``atomic_path`` temporaries: ``tmp``, or ``tmp_<what>`` where one block holds
two (``threep init`` writes dataset.yaml and trials.csv, both before either is renamed)."""


def test_result_files_are_written_through_atomic():
    """Every file write in the package goes to the temporary of
    ``threep_analysis.atomic.atomic_path`` (see :data:`_TEMP_VAR`) or through its ``write_*``
    helpers, so a crash never leaves a truncated file under a final name; no bare
    ``open(..., "w")``."""
    hits = []
    for f in sorted((REPO / "src" / "threep_analysis").rglob("*.py")):
        if f.name == "atomic.py":
            continue
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0]
            bad = [m.group(2) for m in _WRITE_TO.finditer(code) if not _TEMP_VAR.fullmatch(m.group(2))]
            bad += [m.group(1) for m in _WRITE_ON.finditer(code) if not _TEMP_VAR.fullmatch(m.group(1))]
            if re.search(r"\bopen\([^)]*['\"][wax]b?\+?['\"]", code):
                bad.append("open(..., 'w')")
            if bad:
                hits.append(f"{f.relative_to(REPO)}:{i}: {line.strip()}")
    assert hits == []


# --- write failures: a full disk in a stage verb ------------------------------------------


def _full_disk(monkeypatch) -> list[Path]:
    """Make every writer the package uses (pandas to_parquet/to_csv, Path.write_text/
    write_bytes, matplotlib savefig) write a few bytes to its target and then fail with
    ENOSPC, as a full disk does. Returns the list of paths a write was attempted on."""
    import errno

    import matplotlib.figure
    import pandas as pd

    tried: list[Path] = []

    def fill_up(target) -> None:
        tried.append(Path(target))
        fd = os.open(target, os.O_WRONLY | os.O_CREAT, 0o644)
        os.write(fd, b"PAR1 partial")  # what reached the disk before it filled up
        os.close(fd)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def failing(original):  # df.to_parquet(target, ...), fig.savefig(target, ...)
        def write(self, target=None, *args, **kwargs):
            if not isinstance(target, str | os.PathLike):  # to a buffer or a string
                return original(self, target, *args, **kwargs)
            fill_up(target)
        return write

    def failing_path(self, *args, **kwargs):  # Path.write_text / write_bytes
        fill_up(self)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", failing(pd.DataFrame.to_parquet))
    monkeypatch.setattr(pd.DataFrame, "to_csv", failing(pd.DataFrame.to_csv))
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        failing(matplotlib.figure.Figure.savefig))
    monkeypatch.setattr(Path, "write_text", failing_path)
    monkeypatch.setattr(Path, "write_bytes", failing_path)
    return tried


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("stage", ["ingest", "ingest-forces", "stopping", "summary"])
def test_full_disk_in_a_stage_is_a_clear_error(tmp_path, tiny, monkeypatch, capsys, stage):
    """ENOSPC while a stage writes its first output: exit 3, the message names that output
    and says nothing partial was left; no file under a final name, no temporary left."""
    from threep_analysis import pipeline
    res = tmp_path / "results" / "tiny"
    tracks = res / "tracks" / "stopping.parquet"
    stop_dir = res / "friction"
    argv = {
        "ingest": ["ingest", "--dataset", str(tiny), "--experiment", "stopping",
                   "--out", str(tracks)],
        "ingest-forces": ["ingest-forces", "--dataset", str(tiny),
                          "--out", str(res / "tracks" / "forces.parquet")],
        "stopping": ["stopping", "--dataset", str(tiny), "--tracks", str(tracks),
                     "--out", str(res / "out"), "--n-boot", "100"],
        "summary": ["summary", str(stop_dir / "stopping.json"),
                    "--out", str(res / "out" / "summary.json")],
    }[stage]
    first = {"ingest": tracks, "ingest-forces": res / "tracks" / "forces.parquet",
             "stopping": res / "out" / "stopping.csv",
             "summary": res / "out" / "summary.json"}[stage]
    if stage in ("stopping", "summary"):  # their inputs, written normally
        assert pipeline.main(["ingest", "--dataset", str(tiny), "--experiment", "stopping",
                              "--out", str(tracks)]) == 0
        assert pipeline.main(["stopping", "--dataset", str(tiny), "--tracks", str(tracks),
                              "--out", str(stop_dir), "--n-boot", "100"]) == 0
    before = _files(tmp_path)
    capsys.readouterr()
    tried = _full_disk(monkeypatch)
    rc = pipeline.main(argv)
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert rc == pipeline.EXIT_CANNOT_WRITE == 3, err
    assert len(tried) == 1 and TEMP_NAME.fullmatch(tried[0].name), tried  # via atomic_path
    assert err == (f"[{stage}] cannot write an output:\n{first}: could not be written: No "
                   "space left on device (ENOSPC). Nothing partial was left under that name "
                   "(the temporary file was removed); free space or fix the folder's "
                   "permissions, then run again\n")
    assert _files(tmp_path) == before  # nothing new: no output, no temporary


def test_atomic_write_failure_keeps_the_old_file_and_removes_the_temporary(tmp_path):
    """A failing write leaves an older complete file untouched; a folder that cannot be
    created is reported for the output too."""
    import errno

    from threep_analysis.atomic import WriteError, atomic_path, write_text

    out = tmp_path / "a.json"
    write_text(out, "old\n")
    with pytest.raises(WriteError) as ei, atomic_path(out) as tmp:
        tmp.write_text("new, half writ")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert ei.value.errno == errno.ENOSPC and ei.value.path == out
    assert str(ei.value).startswith(f"{out}: could not be written: No space left on device "
                                    "(ENOSPC). Nothing partial was left")
    assert out.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(WriteError, match=r"file/sub/b\.csv: could not be written: Not a "
                       r"directory \(ENOTDIR\)"):
        write_text(tmp_path / "file" / "sub" / "b.csv", "x")


# --- shell quoting ------------------------------------------------------------------------

# placeholders allowed without `:q`, each with its reason (none today: every value, even a
# wildcard constrained to [a-z_] or an integer thread count, is quoted, so no rule can
# start to depend on a value being harmless)
UNQUOTED_OK: dict[str, str] = {}


def _shell_commands(path: Path) -> list[tuple[int, str]]:
    """(line, command template) of every `shell:` directive in a Snakefile/.smk file: the
    string literals of the block (comments between them allowed), concatenated."""
    import ast

    lines = path.read_text(encoding="utf-8").splitlines()
    out = []
    for i, line in enumerate(lines):
        m = re.match(r"^(\s*)shell:\s*(.*)$", line)
        if not m:
            continue
        indent, body = len(m.group(1)), [m.group(2)] if m.group(2) else []
        for nxt in lines[i + 1:]:
            if nxt.strip() and len(nxt) - len(nxt.lstrip()) <= indent:
                break
            if not nxt.strip().startswith("#"):
                body.append(nxt)
        out.append((i + 1, ast.literal_eval("(" + "\n".join(body) + "\n)")))
    return out


def shell_quoting_problems(path: Path) -> list[str]:
    """Placeholders of shell commands that a value could break out of: one without `:q`,
    or one inside hand-written quotes ('{input.x}', "{params.y:q}"). Quote state is
    followed through the literal text between placeholders."""
    import string

    problems = []
    for lineno, cmd in _shell_commands(path):
        quote = None
        for literal, field, spec, _conv in string.Formatter().parse(cmd):
            for ch in literal:
                if quote is None and ch in "'\"":
                    quote = ch
                elif ch == quote:
                    quote = None
            if field is None:
                continue
            where = f"{path.name}:{lineno}: {{{field}{':' + spec if spec else ''}}}"
            if quote is not None:
                problems.append(f"{where} inside hand-written {quote}-quotes")
            if not (spec or "").endswith("q") and field not in UNQUOTED_OK:
                problems.append(f"{where} without :q")
    return problems


def _workflow_files() -> list[Path]:
    return [REPO / "Snakefile", *sorted((REPO / "workflow" / "rules").glob("*.smk"))]


def test_every_shell_placeholder_is_quoted_with_q():
    """Every value in every shell command of the workflow goes through Snakemake's `:q`
    (shlex.quote per item; a list becomes one quoted word per item) and none sits inside
    hand-written quotes, so no path, config value or wildcard can end a word or start a
    command."""
    n_commands = sum(len(_shell_commands(f)) for f in _workflow_files())
    assert n_commands >= 16, n_commands  # every rule with a shell command was found
    assert [p for f in _workflow_files() for p in shell_quoting_problems(f)] == []
    for f in _workflow_files():  # shell() calls in Python code would escape this check
        assert not re.search(r"(?<![\w.])shell\(", f.read_text(encoding="utf-8")), f


def test_shell_quoting_check_catches_bad_placeholders(tmp_path):
    f = tmp_path / "bad.smk"
    f.write_text('rule a:\n    shell:\n        "x --bench \'{input.bench}\' {params.boot} "\n'
                 '        # a comment\n        "{output:q} \\"{log:q}\\" {threads}"\n'
                 'rule b:\n    shell: "y {wildcards.e:q} > {log:q}"\n')
    assert shell_quoting_problems(f) == [
        "bad.smk:2: {input.bench} inside hand-written '-quotes",
        "bad.smk:2: {input.bench} without :q",
        "bad.smk:2: {params.boot} without :q",
        'bad.smk:2: {log:q} inside hand-written "-quotes',
        "bad.smk:2: {threads} without :q",
    ]


NASTY = "r'es \"dq\" $HOME $(touch PWNED) `touch PWNED`; touch PWNED || echo 'x & y"


def test_workflow_with_shell_metacharacters_in_paths(tmp_path):
    """Raw and results folders whose names hold ', ", $, $(...), backticks, ;, ||, & and
    spaces: every job (ingest, forces, transmission, stopping, friction, locomotion, claws,
    summary, headline) succeeds, the outputs land in that folder and nothing else runs
    (no PWNED canary anywhere)."""
    import json

    raw = make_good_dataset(tmp_path / f"raw {NASTY}" / "tiny")
    res_root = tmp_path / NASTY
    work = tmp_path / "work"
    targets = [str(res_root / "tiny" / "summary.json"),
               str(res_root / "tiny" / "report" / "headline.html")]
    r = run_snakemake(work, "tiny", raw.parent, res_root, *targets, check=False,
                      config=("bootstrap={n_resamples: 100, seed: 0}",))
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    for rule in ("tracks", "forces", "transmission", "stopping", "friction", "locomotion",
                 "claws", "summary", "headline"):
        assert f"(Rule: {rule})" in text, rule  # "Finished jobid: N (Rule: r)"
    q = json.loads((res_root / "tiny" / "summary.json").read_text())["quantities"]
    assert {"friction.mu_plus", "friction.mu_minus", "transmission.effective_length_ratio"} <= set(q)
    assert (res_root / "tiny" / "report" / "headline.html").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"raw {NASTY}", NASTY, "work"])
    assert [p for p in tmp_path.rglob("*") if p.name == "PWNED"] == []
    assert not Path("PWNED").exists() and not (REPO / "PWNED").exists()


# --- one run per results folder; temporaries of a killed run -----------------------------


def test_run_lock_is_exclusive_released_and_dies_with_its_process(tmp_path):
    from threep_analysis.runlock import ResultsBusy, acquire

    res = tmp_path / "results" / "d"
    lock = acquire(res, workdir="/some/workdir", command="snakemake all")
    with pytest.raises(ResultsBusy) as ei:
        acquire(res)
    assert str(ei.value).startswith(
        f"results folder {res} is in use by another run: pid {os.getpid()} on ")
    assert "working directory /some/workdir, started " in str(ei.value)
    assert "command snakemake all. Two runs writing one results folder" in str(ei.value)
    lock.release()
    assert not (res / LOCK_NAME).exists()
    acquire(res).release()
    # a holder killed with SIGKILL leaves its lock file, but not its lock
    code = (f"from threep_analysis.runlock import acquire; import time; "
            f"acquire({str(res)!r}); print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(ResultsBusy, match=f"pid {holder.pid} on "):
            acquire(res)
    finally:
        holder.kill()
        holder.wait()
    assert (res / LOCK_NAME).exists()
    acquire(res).release()


def _start_run(work: Path, raw: Path, res_root: Path, *targets: str) -> subprocess.Popen:
    """Start a workflow run in its own process group; output to work/run.log."""
    work.mkdir(parents=True)
    cmd = [str(SNAKEMAKE), "--snakefile", str(REPO / "Snakefile"), "--directory", str(work),
           "--cores", "2", *targets, "--config", f"dataset={raw.name}",
           f"raw_dir={raw.parent}", f"results_dir={res_root}"]
    with open(work / "run.log", "w") as log:
        return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)


def _wait_for_lock(proc: subprocess.Popen, res: Path) -> None:
    deadline = time.monotonic() + 120
    while f"pid={proc.pid}\n" not in ((res / LOCK_NAME).read_text()
                                      if (res / LOCK_NAME).exists() else ""):
        assert proc.poll() is None, "the run ended before it took the lock"
        assert time.monotonic() < deadline, "the run never took the results lock"
        time.sleep(0.02)


def test_second_run_on_the_same_results_folder_stops_at_once(tmp_path, tiny):
    """Two runs, two --directory, one results folder: while the first runs (held stopped
    with SIGSTOP so the timing is certain), the second stops before any job with a message
    naming the folder and the first run, deletes nothing and cleans nothing; the first
    then completes normally (no MissingOutputException)."""
    res_root = tmp_path / "results"
    res = res_root / "tiny"
    targets = [str(res / "tracks" / f"{e}.parquet") for e in ("locomotion", "stopping")]
    first = _start_run(tmp_path / "work1", tiny, res_root, *targets)
    try:
        _wait_for_lock(first, res)
        os.killpg(first.pid, signal.SIGSTOP)
        stray = res / "figures" / ".fig4.abcd1234.tmp.pdf"
        stray.parent.mkdir(parents=True, exist_ok=True)
        stray.write_bytes(b"")  # looks like a killed run's temporary: must stay
        before = H.file_hashes(res, exclude_dirs=())
        t0 = time.monotonic()
        second = run_snakemake(tmp_path / "work2", "tiny", tiny.parent, res_root, *targets,
                               check=False)
        took_s = time.monotonic() - t0
        text = second.stdout + second.stderr
        assert second.returncode == 1, text[-3000:]
        assert (f"results folder {res} is in use by another run: pid {first.pid} on "
                in text), text[-3000:]
        assert f"working directory {tmp_path / 'work1'}, started " in text
        assert "wait until that run ends, or give this one another folder" in text
        assert "Traceback" not in text and "localrule tracks" not in text
        assert H.file_hashes(res, exclude_dirs=()) == before and stray.exists()
        assert took_s < 60, took_s
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(first.pid, signal.SIGCONT)
    assert first.wait(timeout=300) == 0, (tmp_path / "work1" / "run.log").read_text()[-3000:]
    log = (tmp_path / "work1" / "run.log").read_text()
    assert "MissingOutputException" not in log and "2 of 2 steps (100%) done" in log
    for t in targets:
        H.parses(Path(t))
    assert sorted(p.name for p in res.glob(".*")) == []  # lock file removed at the end
    again = run_snakemake(tmp_path / "work2", "tiny", tiny.parent, res_root, *targets)
    assert "Nothing to be done" in again.stdout + again.stderr  # no stale Snakemake lock


def test_killed_run_leaves_no_lock_and_its_temporaries_are_cleaned(tmp_path, tiny):
    """kill -9 of a run holding the results lock: the next run (another --directory) is
    not blocked and removes exactly the atomic writer's temporaries under
    results/<dataset>/ -- not look-alike names, not symlinks, nothing outside."""
    res_root = tmp_path / "results"
    res = res_root / "tiny"
    target = str(res / "tracks" / "stopping.parquet")
    first = _start_run(tmp_path / "work1", tiny, res_root, target)
    try:
        _wait_for_lock(first, res)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    assert (res / LOCK_NAME).exists()  # stale file, dead lock
    temporaries = [res / "figures" / ".fig4.ab_cd123.tmp.pdf",
                   res / "tracks" / ".stopping.0a1b2c3d.tmp.parquet",
                   res / "viewer" / ".loc_free_a100_f080_r1.zz99yy88.tmp.rrd"]
    outside = tmp_path / "keep.csv"
    outside.write_text("x\n")
    keep = [res / "figures" / ".fig4.tmp.pdf", res / "figures" / "fig4.abcdefgh.tmp.pdf",
            res / "notes.tmp.txt", res / "figures" / ".fig4.ABCDEFGH.tmp.pdf",
            res_root / "other" / ".fig4.abcdefgh.tmp.pdf",
            tiny / ".trials.abcdefgh.tmp.csv"]
    for p in temporaries + keep:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")
    link = res / "figures" / ".link.abcdefgh.tmp.csv"
    link.symlink_to(outside)
    r = run_snakemake(tmp_path / "work2", "tiny", tiny.parent, res_root, target)
    text = r.stdout + r.stderr
    for p in temporaries:
        assert not p.exists() and f"removed {p}: temporary file of an interrupted run" in text
    assert all(p.exists() for p in keep) and link.is_symlink() and outside.exists()
    H.parses(Path(target))
    assert not (res / LOCK_NAME).exists()


def test_results_folder_that_cannot_be_made_is_a_clear_error(tmp_path, tiny):
    """results_dir is a regular file: the run stops before any job, naming the folder."""
    res_root = tmp_path / "afile"
    res_root.write_text("x\n")
    r = run_snakemake(tmp_path / "work", "tiny", tiny.parent, res_root,
                      str(res_root / "tiny" / "tracks" / "stopping.parquet"), check=False)
    text = r.stdout + r.stderr
    assert r.returncode == 1 and "Traceback" not in text and "localrule" not in text
    assert (f"results folder {res_root / 'tiny'}: Not a directory: {res_root / 'tiny'}; "
            "results_dir must be a folder you can write to") in text, text[-2000:]


def test_atomic_write_refuses_non_regular_files_and_writes_through_symlinks(tmp_path):
    """A FIFO, a socket or a folder at an output's name is never replaced (WriteError
    naming the path and what it is, nothing written); a symlink is written through: its
    target gets the new content, the link stays a link (red-team 1.1-1.3)."""
    import errno
    import socket

    from threep_analysis.atomic import WriteError, write_text

    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(WriteError) as ei:
        write_text(fifo, "x")
    assert str(ei.value) == (f"{fifo}: is a FIFO, not a regular file; not replaced, nothing "
                             "was written. Give the name of a regular file (or a new name) "
                             "as the output")
    assert ei.value.path == fifo and ei.value.errno == errno.EEXIST
    folder = tmp_path / "dir.json"
    folder.mkdir()
    with pytest.raises(WriteError, match=r"dir\.json: is a folder, not a regular file"):
        write_text(folder, "x")
    sock_path = tmp_path / "s.json"
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(sock_path))
        with pytest.raises(WriteError, match=r"s\.json: is a socket, not a regular file"):
            write_text(sock_path, "x")
    link_to_fifo = tmp_path / "lf.json"
    link_to_fifo.symlink_to(fifo)
    with pytest.raises(WriteError, match=rf"lf\.json: is a symlink to {re.escape(str(fifo))}, "
                       "which is a FIFO, not a regular file"):
        write_text(link_to_fifo, "x")
    assert fifo.is_fifo() and folder.is_dir() and sock_path.is_socket()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.json", "lf.json", "out.json",
                                                          "s.json"]  # no temporary left

    other = tmp_path / "elsewhere"
    other.mkdir()
    target = other / "real.json"
    target.write_text("old\n")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text(link, "new\n")
    assert link.is_symlink() and target.read_text() == "new\n"
    assert sorted(p.name for p in other.iterdir()) == ["real.json"]
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(other / "new.json")
    write_text(dangling, "made\n")
    assert dangling.is_symlink() and (other / "new.json").read_text() == "made\n"
    nowhere = tmp_path / "nowhere.json"
    nowhere.symlink_to(tmp_path / "missing" / "x.json")
    with pytest.raises(WriteError, match=r"nowhere\.json: is a symlink to .*missing/x\.json, "
                       "whose folder does not exist"):
        write_text(nowhere, "x")
    assert not (tmp_path / "missing").exists()
