"""Timing of the gap diagnosis: ``diagnose`` on one measured dataset, and one benchmark job.

Usage::

    python benchmarks/bench_gap.py RESULTS_DIR RAW_DIR     # time diagnose on a dataset
    python benchmarks/bench_gap.py --job SEED WORK_DIR      # time one benchmark job
    python benchmarks/bench_gap.py --tiny WORK_DIR           # time the default-test benchmark

Prints wall-clock seconds (targets: demo diagnose < 120 s; 40 jobs < 30 min on 2 cores).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str]) -> int:
    if argv and argv[0] == "--tiny":
        from threep_analysis.gap.benchmark import TINY_PRESET, run_benchmark

        work = Path(argv[1]) if len(argv) > 1 else Path(tempfile.mkdtemp(prefix="gaptiny"))
        t0 = time.perf_counter()
        agg = run_benchmark(3, 1, work, preset=TINY_PRESET, n_boot_test=4, figure=False,
                            causes=[{}, {"transmission_compliance": 1.0}, {"wall_contact": 1.2}])
        print(f"3-dataset benchmark ({TINY_PRESET}): {time.perf_counter() - t0:.1f} s, "
              f"accuracy {agg['accuracy']:.2f}")
        return 0
    if argv and argv[0] == "--job":
        from threep_analysis.gap.benchmark import run_one

        seed = int(argv[1]) if len(argv) > 1 else 1
        work = Path(argv[2]) if len(argv) > 2 else Path(tempfile.mkdtemp(prefix="gapjob"))
        t0 = time.perf_counter()
        r = run_one(0, seed, work)
        print(f"benchmark job: {time.perf_counter() - t0:.1f} s (phases {r['timing_s']}), "
              f"correct={r['correct']}")
        return 0
    if len(argv) < 2:
        print(__doc__)
        return 1
    from threep_analysis.gap.diagnose import diagnose

    res, raw = Path(argv[0]), Path(argv[1])
    t0 = time.perf_counter()
    rep = diagnose(res, raw, Path(tempfile.mkdtemp(prefix="gapbench")))
    print(f"diagnose {res.name}: {time.perf_counter() - t0:.1f} s; verdict {rep['verdict']['status']} "
          f"{rep['verdict']['effects']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
