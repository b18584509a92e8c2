"""Benchmark: write a 10 000-frame locomotion trial as a rerun recording (target < 1 s).

Run: ``.venv/bin/python benchmarks/bench_viewer.py [n_frames] [repeats]``. Prints the
measured wall-clock seconds of ``build_recording`` (min and median over repeats), the
file size, and whether the file passes ``rerun rrd verify``. Uses the synthetic tables of
``tests/viewer_helpers.py`` (2 cameras, trail of 20 frames, model series on).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from viewer_helpers import make_synthetic_trial  # noqa: E402

from threep_analysis.viewer import _analytics  # noqa: E402
from threep_analysis.viewer.recording import build_recording  # noqa: E402

TARGET_S = 1.0


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    tracks, kin, meta = make_synthetic_trial(n, seed=0)
    mt = kin["time_s"].to_numpy()
    mv = 20.0 + 5.0 * np.sin(2 * np.pi * meta["frequency_hz"] * mt)
    times = []
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "bench.rrd"
        build_recording(
            tracks, kin, meta, out, amplitude_mm=0.89, model_time_s=mt, model_vel_mm_s=mv
        )  # warm-up
        for _ in range(repeats):
            t0 = time.perf_counter()
            build_recording(
                tracks, kin, meta, out, amplitude_mm=0.89, model_time_s=mt, model_vel_mm_s=mv
            )
            times.append(time.perf_counter() - t0)
        size_mb = out.stat().st_size / 1e6
        r = subprocess.run([_analytics.rerun_executable(), "rrd", "verify", str(out)],
                           env=_analytics.rerun_env(), capture_output=True, text=True)  # fmt: skip
    best, med = min(times), statistics.median(times)
    print(f"build_recording: {n} frames, {repeats} repeats: min {best:.3f} s, median {med:.3f} s "
          f"(target < {TARGET_S:g} s), file {size_mb:.1f} MB, rrd verify rc={r.returncode}")  # fmt: skip
    return 0 if med < TARGET_S and r.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
