"""The Snakemake workflow end to end on a quick virtual-lab dataset.

Checks the outputs contract (summary keys with value/CI/units), that a second run does
nothing, and that changing one raw file re-runs only the jobs that depend on it.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

from workflow_helpers import run_snakemake

REQUIRED_KEYS = [
    "transmission.effective_length_ratio", "transmission.amplitude_flatness",
    "friction.drag_peak_force_mN", "friction.self_pull_peak_force_mN", "friction.mu_plus",
    "friction.mu_minus", "friction.resistive_force_mN", "locomotion.breakpoints_hz",
    "locomotion.max_speed_mm_s", "locomotion.dip_frequencies_hz", "claws.p_forward",
    "claws.p_stick", "claws.p_backward",
]


def _planned_jobs(res_stdout: str) -> dict[str, int]:
    """Parse the 'Job stats' table of a dry run into {rule: count}."""
    jobs: dict[str, int] = {}
    m = re.search(r"Job stats:\n(.*?)\n\n", res_stdout + "\n\n", re.S)
    if not m:
        return jobs
    for line in m.group(1).splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit() and parts[0] != "total":
            jobs[parts[0]] = int(parts[1])
    return jobs


def test_summary_has_every_headline_key(quick_run) -> None:
    summary = json.loads((quick_run["results"] / "summary.json").read_text())
    q = summary["quantities"]
    notes = " ".join(summary.get("notes", []))
    for key in REQUIRED_KEYS:
        if key not in q:  # allowed only when the summary says why it could not be estimated
            assert key.split(".")[1].split("_")[0] in notes, key
            continue
        entry = q[key]
        for field in ("value", "ci95", "units", "method", "n_trials"):
            assert field in entry, (key, field)
    assert isinstance(summary["excluded_trials"], list)
    for e in summary["excluded_trials"]:
        assert e["reason"] and e["trial"] and e["stage"]


def test_second_run_does_nothing(quick_run) -> None:
    res = run_snakemake(quick_run["work"], "quick", quick_run["raw"],
                        quick_run["results"].parent, "all", "--dry-run",
                        truth_dir=quick_run["root"] / "truth")
    assert "Nothing to be done" in res.stdout + res.stderr


def test_stating_a_default_on_the_command_line_reruns_nothing(quick_run) -> None:
    """`--config claw_threshold_mm_s=35` arrives as a string (or int): it is the default
    35.0, so nothing re-runs; the same for integer keys given as strings."""
    r = quick_run
    res = run_snakemake(r["work"], "quick", r["raw"], r["root"] / "results", "all", "-n",
                        truth_dir=r["root"] / "truth")
    assert "Nothing to be done" in res.stdout + res.stderr  # baseline: the run is complete
    for extra in ("claw_threshold_mm_s=35", "bootstrap={n_resamples: '2000', seed: 0}"):
        res = run_snakemake(r["work"], "quick", r["raw"], r["root"] / "results", "all", "-n",
                            truth_dir=r["root"] / "truth", config=(extra,))
        assert "Nothing to be done" in res.stdout + res.stderr, (extra, res.stdout[-1500:])


def test_bad_config_values_are_refused_before_any_job(tmp_path: Path) -> None:
    for extra, needle in (("claw_threshold_mm_s=nan", "must be a finite number"),
                          ("claw_threshold_mm_s=inf", "must be a finite number"),
                          ("claw_threshold_mm_s=-1", "Error validating config"),
                          ("dataset=-x", "Error validating config"),
                          ("dataset=..", "Error validating config"),
                          ("viewer={trials: []}", "Error validating config")):
        res = run_snakemake(tmp_path / "work", "demo", tmp_path / "raw", tmp_path / "res",
                            "all", "-n", check=False, config=(extra,))
        assert res.returncode != 0 and needle in res.stdout + res.stderr, (extra, res.stderr)


def test_changing_one_force_file_reruns_only_friction(quick_run, tmp_path: Path) -> None:
    # work on a copy (mtimes preserved) so the shared run stays untouched
    root = tmp_path / "copy"
    shutil.copytree(quick_run["root"], root, symlinks=True)
    raw = root / "raw" / "quick"
    trials = (raw / "trials.csv").read_text().splitlines()
    header = trials[0].split(",")
    row = next(r.split(",") for r in trials[1:] if ",claw_drag," in r)
    force_file = raw / row[header.index("file")]
    force_file.write_text(force_file.read_text())  # same content, new mtime
    res = run_snakemake(root / "work", "quick", root / "raw", root / "results", "all",
                        "--dry-run", truth_dir=root / "truth")
    jobs = _planned_jobs(res.stdout)
    jobs.pop("all", None)
    # the force traces are re-checked (forces), the friction figure is drawn with the other
    # figures in one job, so it reruns too; the stopping fits (and the gap diagnosis, which
    # reads them) do not depend on force files
    assert jobs == {"forces": 1, "friction": 1, "summary": 1, "headline": 1, "figures": 1}, \
        res.stdout


def test_viewer_recordings_one_per_frequency_and_setup(quick_run, tmp_path: Path) -> None:
    import subprocess
    import sys

    import pandas as pd

    index = json.loads((quick_run["results"] / "viewer" / "index.json").read_text())
    trials = pd.read_csv(quick_run["results"] / "locomotion" / "trials.csv")
    chosen = index["trials"]
    assert len(chosen) == trials.groupby(["setup", "frequency_hz"]).ngroups
    for tid, entry in chosen.items():
        assert (quick_run["results"] / "viewer" / entry["file"]).is_file(), tid
    # `threep view --save` writes any trial, even one not chosen by default
    other = sorted(set(trials["trial"]) - set(chosen))[0]
    out = tmp_path / "one.rrd"
    res = subprocess.run([sys.executable, "-m", "threep_analysis.cli", "view", "--results",
                          str(quick_run["results"].parent), "--dataset", "quick", other,
                          "--save", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert out.stat().st_size > 10_000
