"""Reliability of the Snakemake workflow as a whole: bad input that must stop the run with
a named problem (no traceback, nothing under the failing job's output names), safety
(paths stay in the dataset folder, safe YAML, no pickle/eval of dataset content, viewer on
127.0.0.1), determinism of two cold runs, and a SIGKILLed run restarted with
``--rerun-incomplete``.

Default suite: the bad-input and safety tests (a few small workflow runs on the tiny
io_helpers dataset, up to ``summary.json`` only). ``-m slow``: determinism and interruption
(two more full workflow runs of the quick dataset, ~70 s each on 2 cores; they share the
session's ``quick_run`` as the uninterrupted reference).
"""

from __future__ import annotations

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


# --- metadata and config, refused while the workflow is parsed (before any job) ----------


def _planning_fails(tmp_path: Path, raw: Path, *needles: str, config=(),
                    results: Path | None = None) -> str:
    """``snakemake -n`` on ``raw`` stops while parsing: exit != 0, every needle in its
    output, a WorkflowError and no Python traceback, and no job planned or run."""
    res_root = results or tmp_path / "results"
    res = run_snakemake(tmp_path / "work", raw.name, raw.parent, res_root, "-n",
                        str(res_root / raw.name / "summary.json"), check=False, config=config)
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
])
def test_workflow_refuses_bad_config_while_parsing(tmp_path, tiny, item, needle):
    text = _planning_fails(tmp_path, tiny, needle, config=(item,))
    if "loc_fre" in item:
        assert "did you mean 'loc_free_f050'?" in text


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
    assert "trials.csv, row 8, column rate_hz: warning: rate_hz 1200 is 2 x the 600 Hz" in log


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
    leftovers = [p.name for p in res.rglob(".*") if p.is_file()]
    assert all(re.fullmatch(r"\.[\w.-]+\.tmp\.\w+", n) for n in leftovers), leftovers
    subprocess.run([*base, "--unlock", *cfg], check=True, capture_output=True)
    r = subprocess.run([*base, "all", "--rerun-incomplete", *cfg], capture_output=True,
                       text=True)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert compare_results(quick_run["results"], res) == []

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


def test_result_files_are_written_through_atomic():
    """Every file write in the package goes to the temporary of
    ``threep_analysis.atomic.atomic_path`` (named ``tmp``) or through its ``write_*``
    helpers, so a crash never leaves a truncated file under a final name; no bare
    ``open(..., "w")``."""
    hits = []
    for f in sorted((REPO / "src" / "threep_analysis").rglob("*.py")):
        if f.name == "atomic.py":
            continue
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0]
            bad = [m.group(2) for m in _WRITE_TO.finditer(code) if m.group(2) != "tmp"]
            bad += [m.group(1) for m in _WRITE_ON.finditer(code) if m.group(1) != "tmp"]
            if re.search(r"\bopen\([^)]*['\"][wax]b?\+?['\"]", code):
                bad.append("open(..., 'w')")
            if bad:
                hits.append(f"{f.relative_to(REPO)}:{i}: {line.strip()}")
    assert hits == []
