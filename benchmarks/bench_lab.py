"""Benchmark: wall-clock time of the virtual lab per preset (prints measured seconds).

Run: ``.venv/bin/python benchmarks/bench_lab.py [quick|paper ...]``. The first call
compiles the numba kernel (cached on disk afterwards); it is timed separately.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from threep_analysis.lab.generate import generate_dataset


def main(presets: list[str]) -> None:
    """Generate each preset once into a temporary folder and print the timings."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        generate_dataset(root / "warm", root / "warm.json", seed=0, preset="quick")
        print(f"warm-up (quick, includes numba compile/cache load): "
              f"{time.perf_counter() - t0:.1f} s")
        for preset in presets:
            t0 = time.perf_counter()
            generate_dataset(root / preset, root / f"{preset}.json", seed=0, preset=preset)
            n = sum(1 for p in (root / preset).rglob("*") if p.is_file())
            print(f"{preset}: {time.perf_counter() - t0:.1f} s, {n} files")


if __name__ == "__main__":
    main(sys.argv[1:] or ["quick", "paper"])
