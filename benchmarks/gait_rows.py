"""Within-cycle gait rows of a generated dataset: truth and pipeline side by side.

Usage::

    python benchmarks/gait_rows.py data/truth/demo.json [results/demo]

For the free, full-amplitude trials at 30, 50, 150, 200 and 250 Hz prints the mean over
the trials of ``measure.gait.within_cycle_gait`` (stop fraction, drive-locked share,
cycle-to-cycle modulation) from the truth file (the lab's true body velocity,
``trials.<id>.within_cycle``) and, given a results folder, from the pipeline's Kalman
velocity (``locomotion/kinematics.parquet`` with ``locomotion/trials.csv``), plus the
Kalman velocity's minimum and 5th percentile (mm/s) and the trial mean speed. Used for
the within-cycle rows of docs/virtual-lab.md. (Benchmark code: it reads the truth file,
which analysis code never does.)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.measure.gait import gait_table

FREQS_HZ = (30.0, 50.0, 150.0, 200.0, 250.0)
KEYS = ("stop_fraction", "drive_locked_share", "cycle_modulation")


def truth_rows(truth: dict) -> dict[float, dict[str, float]]:
    """Mean within-cycle numbers of the free full-amplitude trials per frequency."""
    out = {}
    for f in FREQS_HZ:
        w = [v["within_cycle"] for v in truth["trials"].values()
             if v.get("setup") == "free" and v.get("amplitude") == 1.0
             and v.get("frequency_hz") == f and "within_cycle" in v]
        if w:
            out[f] = {k: float(np.mean([x[k] for x in w])) for k in KEYS} | {"n": len(w)}
    return out


def pipeline_rows(res: Path) -> dict[float, dict[str, float]]:
    """The same from the pipeline's Kalman velocity, plus its min / 5th percentile."""
    kin = pd.read_parquet(res / "locomotion" / "kinematics.parquet",
                          columns=["trial", "time_s", "body_vel_kf_mm_s"])
    trials = pd.read_csv(res / "locomotion" / "trials.csv")
    sel = trials[(trials["setup"] == "free") & np.isclose(trials["amplitude"], 1.0)
                 & trials["frequency_hz"].isin(FREQS_HZ) & trials["used"].astype(bool)]
    g = gait_table(kin, sel)
    kin = kin[kin["trial"].astype(str).isin(set(sel["trial"].astype(str)))]
    out = {}
    for f, gg in g.groupby("frequency_hz"):
        v = kin[kin["trial"].astype(str).isin(set(gg["trial"]))]["body_vel_kf_mm_s"].to_numpy(float)
        v = v[np.isfinite(v)]
        mins = [float(np.nanmin(kin[kin["trial"].astype(str) == t]["body_vel_kf_mm_s"])) for t in gg["trial"]]
        out[float(f)] = {k: float(gg[k].mean()) for k in KEYS} | {
            "n": len(gg), "kf_min": float(np.min(mins)), "kf_min_max": float(np.max(mins)),
            "kf_p5": float(np.percentile(v, 5)), "mean": float(gg["mean_speed_mm_s"].mean())}
    return out


def main() -> None:
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    t = truth_rows(json.loads(Path(sys.argv[1]).read_text()))
    p = pipeline_rows(Path(sys.argv[2])) if len(sys.argv) > 2 else {}
    print("f (Hz) | truth: stop / drive-locked / modulation | pipeline (Kalman): stop / "
          "drive-locked / modulation; min (range over trials), p5, mean (mm/s)")
    for f in FREQS_HZ:
        a = t.get(f)
        b = p.get(f)
        ts = f"{a['stop_fraction']:.2f} / {a['drive_locked_share']:.2f} / {a['cycle_modulation']:.3f}" if a else "-"
        ps = (f"{b['stop_fraction']:.2f} / {b['drive_locked_share']:.2f} / {b['cycle_modulation']:.3f}; "
              f"{b['kf_min']:.0f}-{b['kf_min_max']:.0f}, {b['kf_p5']:.0f}, {b['mean']:.0f}") if b else "-"
        print(f"{f:g} | {ts} | {ps}")


if __name__ == "__main__":
    main()
