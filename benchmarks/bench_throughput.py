"""Throughput of the locomotion chain: DLTdv file ingest -> 3-D reconstruction ->
smoothing -> claw states, frames per second on one core.

Generates a large synthetic 2-camera dataset (body + two claws per frame, projected with
ideal pinhole DLT cameras from :mod:`threep_analysis.io.dlt`, pixel noise, dropouts) and
writes every trial as a DLTdv ``*xypts.csv`` (3 points x 2 cameras,
:func:`threep_analysis.io.dltdv.write_xypts`, not timed) to a temporary folder. Then, in
one timed pass over the trials, per trial:

1. ``ingest``: :func:`threep_analysis.io.dltdv.read_xypts` parses the file;
2. ``reconstruct``: DLT least-squares 3-D reconstruction of the three points;
3. ``analyze``: :func:`threep_analysis.measure.locomotion.analyze_trial` -- the
   cycle-averaged path, position along the path, Kalman/RTS body velocity and both claw
   velocities with data-driven noise, claw-state classification, the per-frame table.

The headline is the whole chain, file -> claw states, in frames per second of process CPU
time (what one core delivers, also on a shared machine); each stage's own rate comes from
the same pass. Best of ``--repeat`` passes, after a warm-up pass over a few trials that
compiles the numba kernels or loads them from the cache. Also printed: the wall-clock
rate of the best pass, the load average and the CPU model.
Usage: ``python benchmarks/bench_throughput.py [--trials N] [--cycles C] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from threep_analysis.io.dlt import dlt_look_at, project, reconstruct  # noqa: E402
from threep_analysis.io.dltdv import read_xypts, write_xypts  # noqa: E402
from threep_analysis.measure.locomotion import analyze_trial  # noqa: E402


def _look_at(position_mm, target_mm, focal_px=3800.0, w=1280, h=1024):
    return dlt_look_at(position_mm, target_mm, focal_px, w / 2, h / 2)


def make_dataset(n_trials: int, cycles: int, seed: int = 0):
    """List of trials: (time_s, uv dict role -> (n, 2 cams, 2), frequency_hz)."""
    rng = np.random.default_rng(seed)
    coefs = np.column_stack(
        [
            _look_at([60.0, -450.0, 20.0], [60.0, 0.0, 2.0]),
            _look_at([60.0, 15.0, 450.0], [60.0, 0.0, 0.0]),
        ]
    )
    trials = []
    for k in range(n_trials):
        f = float(rng.choice(np.arange(10.0, 251.0, 10.0)))
        n = cycles * 20
        t = np.arange(n) / (20 * f)
        w = 2 * np.pi * f
        speed = 0.4 * f
        amp = speed * np.pi / (2 * w)
        ph = w * t
        kk = np.floor(ph / np.pi)
        s = amp * (2 * kk + 1 - np.cos(ph - kk * np.pi))
        heading = 0.2 * rng.normal() + 0.002 * s
        body = np.stack(
            [10 + s * np.cos(heading), s * np.sin(heading), 2 + 0.05 * np.sin(2 * ph)], axis=1
        )
        hvec = np.stack([np.cos(heading), np.sin(heading), 0 * heading], axis=1)
        stroke = 0.4 * np.sin(ph)[:, None] * hvec
        pts = {
            "body": body,
            "claw_front": body + 6 * hvec + stroke,
            "claw_rear": body - 6 * hvec - stroke,
        }
        uv = {}
        for role, xyz in pts.items():
            p = project(coefs, xyz) + rng.normal(0, 0.5, (n, 2, 2))
            drop = rng.random(n) < 0.02
            p[drop, 0, :] = np.nan
            uv[role] = p
        trials.append((t, uv, f, k))
    return coefs, trials


ROLES = ("body", "claw_front", "claw_rear")
POINTS = {"pt1": "body", "pt2": "claw_front", "pt3": "claw_rear"}


def write_files(trials, folder: Path) -> list[Path]:
    """Write each trial as a DLTdv xypts file (pt1 body, pt2 front claw, pt3 rear claw)."""
    paths = []
    for _t, uv, _, i in trials:
        path = folder / f"t{i}xypts.csv"
        write_xypts(path, {pt: uv[role] for pt, role in POINTS.items()})
        paths.append(path)
    return paths


def run(coefs, trials, paths) -> tuple[dict, float, int]:
    """One pass file -> claw states over all trials. Returns (CPU seconds per stage,
    wall seconds of the pass, frames)."""
    cpu = {"ingest": 0.0, "reconstruct": 0.0, "analyze": 0.0}
    clock = time.process_time
    frames = 0
    w0 = time.perf_counter()
    for (t, _, f, k), path in zip(trials, paths, strict=True):
        c0 = clock()
        pts = read_xypts(path)
        c1 = clock()
        xyz = {role: reconstruct(coefs, pts[pt])[0] for pt, role in POINTS.items()}
        c2 = clock()
        res = analyze_trial(f"t{k}", t, xyz["body"], f, "free", 1.0, xyz["claw_front"],
                            xyz["claw_rear"], 35.0)
        c3 = clock()
        cpu["ingest"] += c1 - c0
        cpu["reconstruct"] += c2 - c1
        cpu["analyze"] += c3 - c2
        assert len(res.frames) == t.size
        frames += t.size
    return cpu, time.perf_counter() - w0, frames


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    coefs, trials = make_dataset(a.trials, a.cycles)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as d:
        paths = write_files(trials, Path(d))
        mb = sum(p.stat().st_size for p in paths) / 1e6
        run(coefs, trials[:3], paths[:3])  # warm-up: numba compile / cache load
        best = None
        for _ in range(a.repeat):
            r = run(coefs, trials, paths)
            if best is None or sum(r[0].values()) < sum(best[0].values()):
                best = r
    cpu, wall, frames = best
    total = sum(cpu.values())
    load_after = os.getloadavg()
    print(f"frames: {frames} in {a.trials} trials of {a.cycles * 20} frames (20 per cycle), "
          f"{a.trials} DLTdv xypts files ({mb:.0f} MB)")
    print(f"ingest, parse DLTdv xypts CSV (3 points x 2 cameras): "
          f"{frames / cpu['ingest']:,.0f} frames/s")
    print(f"reconstruction (3 points, 2 cameras): {frames / cpu['reconstruct']:,.0f} frames/s")
    print(f"path + Kalman/RTS (body, 2 claws) + claw states: "
          f"{frames / cpu['analyze']:,.0f} frames/s")
    print(f"without ingest (image points in memory -> claw states): "
          f"{frames / (cpu['reconstruct'] + cpu['analyze']):,.0f} frames/s")
    print(f"WHOLE CHAIN, DLTdv files -> claw states: {frames / total:,.0f} frames/s per core "
          f"(goal >= 1,000,000; {frames / total / 1e6:.2f}x the goal)")
    print(f"(best of {a.repeat} passes, process CPU time, one thread; wall clock of that "
          f"pass: {frames / wall:,.0f} frames/s; CPU: {_cpu_model()}, {os.cpu_count()} "
          f"logical cores; load average {load_before[0]:.1f} before, {load_after[0]:.1f} "
          f"after)")


if __name__ == "__main__":
    main()
