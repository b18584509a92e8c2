"""Wall time of a no-op `make all` (nothing changed: no job runs, report.html not rebuilt).

Refuses to start unless the run really is a no-op (Snakemake's dry run has nothing to
do and report.html was built from the current stamp of its inputs), so it never starts
the pipeline. Then runs `make all` ``--repeat`` times and prints each wall time, and the
time of the Snakemake part alone (its dry-run/DAG cost, which dominates). Target: <= 3 s.

    .venv/bin/python benchmarks/bench_report_noop.py            # the demo, after `make all`
    .venv/bin/python benchmarks/bench_report_noop.py --dataset quick --repeat 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = REPO / ".venv" / "bin" / "snakemake"


def _run(cmd: list[str]) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, CPU s of the child processes, result); the CPU time is what a shared,
    loaded machine inflates least."""
    c0, t0 = os.times(), time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    c1 = os.times()
    cpu = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    return time.perf_counter() - t0, cpu, res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="demo")
    ap.add_argument("--repeat", type=int, default=2, help="no-op runs to time (default 2)")
    a = ap.parse_args()
    config = ["--config", f"dataset={a.dataset}"]
    _, _, dry = _run([str(SNAKEMAKE), "-n", "--cores", "1", *config, "--", "all", "report_inputs"])
    res = REPO / "results" / a.dataset / "report"
    stamp, built = res / "inputs.sha256", res / "report_built_from.sha256"
    if "Nothing to be done" not in dry.stdout + dry.stderr:
        print(f"not a no-op: Snakemake has jobs to run for dataset {a.dataset}; run "
              f"`make all DATASET={a.dataset}` first", file=sys.stderr)
        return 2
    if not (stamp.is_file() and built.is_file() and stamp.read_bytes() == built.read_bytes()):
        print(f"not a no-op: results/{a.dataset}/report.html is missing or older than its "
              f"inputs; run `make all DATASET={a.dataset}` first", file=sys.stderr)
        return 2
    runs = [(f"run {i + 1}: no-op make all", []) for i in range(a.repeat)]
    runs.append(("make all FORCE=1 (Snakemake checks, no job)", ["FORCE=1"]))
    for label, extra in runs:
        wall, cpu, out = _run(["make", "--no-print-directory", "all", f"DATASET={a.dataset}",
                               *extra])
        quiet = ("nothing changed since the last make all", "up to date (its inputs are unchanged)")
        if out.returncode != 0 or not any(q in out.stdout for q in quiet) or \
                "report.html: written" in out.stdout:
            print(f"{label}: did more than nothing:\n{out.stdout}\n{out.stderr}", file=sys.stderr)
            return 1
        print(f"{label}: {wall:.2f} s wall, {cpu:.2f} s CPU; report.html not rebuilt; load "
              f"average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
