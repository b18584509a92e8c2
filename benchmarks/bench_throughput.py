"""Throughput of the locomotion chain: 3-D reconstruction -> smoothing -> claw states.

Generates a large synthetic 2-camera dataset in memory (body + two claws per frame,
projected with ideal pinhole DLT cameras from :mod:`threep_analysis.io.dlt`, pixel noise,
dropouts), then times on one core:

1. ``reconstruct``: DLT least-squares 3-D reconstruction of the three points, all frames;
2. ``analyze``: per trial :func:`threep_analysis.measure.locomotion.analyze_trial` -- the
   cycle-averaged path, position along the path, Kalman/RTS body velocity and both claw
   velocities with data-driven noise, claw-state classification, the per-frame table.

Prints frames per second of each stage and of the whole chain (goal >= 1e6 frames/s).
Separately it times file ingest: parsing DLTdv ``*xypts.csv`` files (3 points x 2
cameras, written with :func:`threep_analysis.io.dltdv.write_xypts` to a temporary folder)
with :func:`threep_analysis.io.dltdv.read_xypts`, and prints the chain rate including it.
Usage: ``python benchmarks/bench_throughput.py [--trials N] [--cycles C] [--repeat R]
[--ingest-trials K]``.
Numba kernels are compiled (or loaded from cache) in a warm-up run that is not timed.
"""

from __future__ import annotations

import argparse
import os
import time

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


def run(coefs, trials, clock=time.process_time):
    """Returns (seconds reconstruct, seconds analyze, frames) on ``clock`` (default: this
    process's CPU time, which is what one core delivers even on a shared, loaded machine;
    wall time is printed too)."""
    roles = ("body", "claw_front", "claw_rear")
    frames = sum(t[0].size for t in trials)
    t0 = clock()
    # batched reconstruction of every frame of every trial
    xyz = {}
    for role in roles:
        uv = np.concatenate([tr[1][role] for tr in trials], axis=0)
        xyz[role], _ = reconstruct(coefs, uv)
    t1 = clock()
    off = 0
    n_rows = 0
    for t, _, f, k in trials:
        n = t.size
        sl = slice(off, off + n)
        res = analyze_trial(
            f"t{k}",
            t,
            xyz["body"][sl],
            f,
            "free",
            1.0,
            xyz["claw_front"][sl],
            xyz["claw_rear"][sl],
            35.0,
        )
        n_rows += len(res.frames)
        off += n
    t2 = clock()
    assert n_rows == frames
    return t1 - t0, t2 - t1, frames


def ingest_rate(trials, k: int, repeat: int) -> float:
    """Frames/s of parsing ``k`` trials' DLTdv xypts files (best of ``repeat``, CPU)."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        paths = []
        for _t, uv, _, i in trials[:k]:
            path = Path(d) / f"t{i}xypts.csv"
            write_xypts(path, {"pt1": uv["body"], "pt2": uv["claw_front"],
                               "pt3": uv["claw_rear"]})
            paths.append(path)
        frames = sum(t[0].size for t in trials[:k])
        read_xypts(paths[0])
        best = float("inf")
        for _ in range(repeat):
            t0 = time.process_time()
            for path in paths:
                read_xypts(path)
            best = min(best, time.process_time() - t0)
    return frames / best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ingest-trials", type=int, default=30)
    a = ap.parse_args()
    coefs, trials = make_dataset(a.trials, a.cycles)
    run(coefs, trials[:3])  # warm-up: numba compile / cache load
    best = None
    best_wall = None
    for _ in range(a.repeat):
        r = run(coefs, trials)
        if best is None or sum(r[:2]) < sum(best[:2]):
            best = r
        w = run(coefs, trials, time.perf_counter)
        if best_wall is None or sum(w[:2]) < sum(best_wall[:2]):
            best_wall = w
    t_rec, t_an, frames = best
    print(f"frames: {frames} in {a.trials} trials of {a.cycles * 20} frames (20 per cycle)")
    print(f"reconstruction (3 points, 2 cameras): {frames / t_rec:,.0f} frames/s")
    print(f"path + Kalman/RTS (body, 2 claws) + claw states: {frames / t_an:,.0f} frames/s")
    print(f"whole chain: {frames / (t_rec + t_an):,.0f} frames/s (goal >= 1,000,000)")
    if a.ingest_trials > 0:
        r_in = ingest_rate(trials, a.ingest_trials, a.repeat)
        chain = 1.0 / (1.0 / r_in + (t_rec + t_an) / frames)
        print(f"ingest, parse DLTdv xypts CSV ({a.ingest_trials} files): {r_in:,.0f} frames/s")
        print(f"whole chain including file parsing: {chain:,.0f} frames/s")
    print(
        f"(best of {a.repeat}, process CPU time; wall-clock whole chain: "
        f"{frames / sum(best_wall[:2]):,.0f} frames/s, load average {os.getloadavg()[0]:.1f})"
    )


if __name__ == "__main__":
    main()
