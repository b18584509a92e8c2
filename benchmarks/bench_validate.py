"""Scale of ``threep validate`` on a huge trial table: time, peak memory and report size.

Builds the small valid test dataset (tests/io_helpers.make_good_dataset) in a temporary
folder and replaces its trials.csv by ``--rows`` rows made from its six trials, in one of
two shapes (``--shape``):

* ``missing``: every row names its own data file that does not exist (one identical
  "not found" problem per row: the report must be summarised);
* ``same``: every row names one of the six real data files (one "also used by row"
  problem per row after the first six; each file is read once).

Then times :func:`threep_analysis.io.validate.validate_dataset` and
:func:`~threep_analysis.io.validate.format_report` (wall clock, best of ``--repeat``),
and prints the number of problems, the report's size in bytes and lines, the peak RSS of
the process and the load average (on the shared machine the process CPU time is the
steadier number). Target (issue 20): linear, <= 5 s for 10^5 rows on the 2-core
project machine. Usage:
``python benchmarks/bench_validate.py [--rows N] [--shape missing|same] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from io_helpers import make_good_dataset  # noqa: E402

from threep_analysis.io.validate import format_report, validate_dataset  # noqa: E402


def build(root: Path, rows: int, shape: str) -> Path:
    """Write the dataset with a ``rows``-row trials.csv under ``root``; return its path."""
    ds = make_good_dataset(root / "big")
    base = pd.read_csv(ds / "trials.csv", dtype=str, keep_default_na=False)
    reps = -(-rows // len(base))
    df = pd.concat([base] * reps, ignore_index=True).iloc[:rows].copy()
    df["trial"] = [f"t{i:07d}" for i in range(rows)]
    if shape == "missing":
        df["file"] = [f"tracks/missing_{i:07d}xyzpts.csv" for i in range(rows)]
    df.to_csv(ds / "trials.csv", index=False)
    return ds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000)
    ap.add_argument("--shape", choices=("missing", "same"), default="missing")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ds = build(Path(tmp), args.rows, args.shape)
        print(f"built {args.rows} rows ({args.shape}) in {time.perf_counter() - t0:.2f} s")
        best_v = best_r = best_cpu = float("inf")
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            problems = validate_dataset(ds)
            t1, c1 = time.perf_counter(), time.process_time()
            report = format_report(problems, ds)
            t2 = time.perf_counter()
            best_v, best_r = min(best_v, t1 - t0), min(best_r, t2 - t1)
            best_cpu = min(best_cpu, c1 - c0)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"validate_dataset: {best_v:.2f} s wall, {best_cpu:.2f} s CPU; format_report: "
          f"{best_r:.3f} s ({len(problems)} problems); load average {os.getloadavg()[0]:.2f}")
    print(f"report: {len(report.encode())} bytes, {report.count(chr(10))} lines; "
          f"peak RSS {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
