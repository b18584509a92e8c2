"""How much of the held-out speed gap *any* model could close: the oracle ceiling.

The gap metric of ``threep gap diagnose`` is the RMSE of held-out condition-mean speeds
against a prediction. Held-out means carry the gait's trial-to-trial scatter (with a
stochastic gait, pins holding or losing grip for many cycles, single trials scatter by
10-15 % in the transition band), so even a perfect model of the *expected* speed leaves
an RMSE floor. This script puts the lab's expected speed (the truth file's
``ensemble_speed_mm_s``: noise-free runs averaged until the standard error is small,
full drive amplitude only) in place of the model and reports, over the held-out
full-amplitude conditions of a diagnosis:

* RMSE before (recalibrated sim), after (sim + selected effects) and of the oracle;
* closed fraction achieved and the oracle's (the ceiling of the raw metric);
* RMSE of the after-prediction against the oracle (the structural error that remains,
  free of sampling noise) and the corresponding "true" closed fraction.

A model may use per-trial measured inputs (the claw_slip candidate uses each trial's
measured slip probability), so it can in principle predict part of a trial's deviation from
the expected speed, and the oracle is not a strict bound for it. With ``--raw`` (the raw
dataset folder, for the split) the script also reports an *input-aware oracle*: the
expected speed plus a per-trial correction b (p_trial - p_condition), p the measured
per-stroke slip probability, p_condition its mean over all trials of the condition and b
the within-condition least-squares slope of speed on p in each of three frequency bands
(< 100, 100-180, > 180 Hz), fitted in-sample on all full-amplitude trials (held-out ones
included, so the bound is generous). Its closure is the ceiling for a model that uses the
claw inputs linearly.

It reads ``<results>/gap/heldout_speeds.csv`` (written by the diagnosis) and the truth
file; like every benchmark it may read truth, the diagnosis never does. Usage::

    python benchmarks/gap_ceiling.py --results results/demo --truth data/truth/demo.json \
        --raw data/raw/demo
    python benchmarks/gap_ceiling.py --bench-dir OUT/work     # every bNNN in a benchmark
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd


def ceiling(heldout_csv: Path, truth_json: Path) -> dict | None:
    """Oracle analysis of one diagnosis (None when no held-out condition has an oracle)."""
    h = pd.read_csv(heldout_csv)
    ens = json.loads(Path(truth_json).read_text()).get("ensemble_speed_mm_s") or {}

    def oracle(setup: str, freq: float) -> float:
        e = ens.get(setup, {}).get(f"{freq:g}")
        return float(e["mean"]) if e else np.nan

    h = h[np.isclose(h["amplitude"], 1.0)].copy()
    h["oracle"] = [oracle(s, f) for s, f in zip(h["setup"], h["frequency_hz"], strict=True)]
    h = h[np.isfinite(h["oracle"])]
    if h.empty:
        return None
    y = h["mean_speed_mm_s"].to_numpy(float)

    def rmse(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.sqrt(np.mean((a - b) ** 2)))

    pb, pa, po = (h[c].to_numpy(float) for c in ("pred_before_mm_s", "pred_after_mm_s", "oracle"))
    b, a, o = rmse(y, pb), rmse(y, pa), rmse(y, po)
    tb, ta = rmse(po, pb), rmse(po, pa)
    return {"n_conditions": int(len(h)), "n_trials": int(h["n"].sum()),
            "rmse_before_mm_s": b, "rmse_after_mm_s": a, "rmse_oracle_mm_s": o,
            "closed": 1 - a / b if b > 0 else np.nan,
            "closed_ceiling": 1 - o / b if b > 0 else np.nan,
            "rmse_before_vs_oracle_mm_s": tb, "rmse_after_vs_oracle_mm_s": ta,
            "closed_true": 1 - ta / tb if tb > 0 else np.nan}


BANDS_HZ: tuple[float, ...] = (100.0, 180.0)
"""Band edges (Hz) of the input-aware oracle's per-band slopes."""


def input_aware_ceiling(results_dir: Path, raw_dir: Path, truth_json: Path) -> dict | None:
    """Closure of the input-aware oracle (see the module docstring) over the held-out
    full-amplitude conditions of the diagnosis's own split."""
    from threep_analysis.gap.observables import load_observations
    from threep_analysis.gap.split import make_split

    ens = json.loads(Path(truth_json).read_text()).get("ensemble_speed_mm_s") or {}
    obs = load_observations(results_dir, raw_dir, waveform=False)
    held = set(make_split(obs).heldout.loco["trial"])
    t = obs.loco[np.isclose(obs.loco["amplitude"], 1.0)].copy()
    t["oracle"] = [float(ens.get(s, {}).get(f"{f:g}", {}).get("mean", np.nan))
                   for s, f in zip(t["setup"], t["frequency_hz"], strict=True)]
    t = t[np.isfinite(t["oracle"]) & np.isfinite(t["claw_p_slip"])].copy()
    if t.empty or not held & set(t["trial"]):
        return None
    g = t.groupby(["setup", "frequency_hz"])
    t["dp"] = t["claw_p_slip"] - g["claw_p_slip"].transform("mean")
    t["dv"] = t["speed_mm_s"] - g["speed_mm_s"].transform("mean")
    t["band"] = np.digitize(t["frequency_hz"], BANDS_HZ)
    slope = {b: float(x["dp"] @ x["dv"] / (x["dp"] @ x["dp"])) if (x["dp"] @ x["dp"]) > 0 else 0.0
             for b, x in t.groupby("band")}
    t["pred"] = t["oracle"] + t["band"].map(slope) * t["dp"]
    h = t[t["trial"].isin(held)].groupby(["setup", "frequency_hz"])[
        ["speed_mm_s", "pred", "oracle"]].mean()
    csv = pd.read_csv(results_dir / "gap" / "heldout_speeds.csv")
    csv = csv[np.isclose(csv["amplitude"], 1.0)].set_index(["setup", "frequency_hz"])
    h = h.join(csv["pred_before_mm_s"], how="inner")

    def rmse(a: pd.Series) -> float:
        return float(np.sqrt(np.mean(a.to_numpy(float) ** 2)))

    b = rmse(h["speed_mm_s"] - h["pred_before_mm_s"])
    o = rmse(h["speed_mm_s"] - h["pred"])
    return {"rmse_input_oracle_mm_s": o, "closed_ceiling_input": 1 - o / b if b > 0 else np.nan,
            **{f"slope_band{k}_mm_s": v for k, v in slope.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, help="results/<dataset> of one diagnosis")
    ap.add_argument("--truth", type=Path, help="truth file of that dataset")
    ap.add_argument("--bench-dir", type=Path,
                    help="a benchmark work folder (results/bNNN, hidden/bNNN.json)")
    ap.add_argument("--raw", type=Path, help="raw dataset folder of --results (adds the "
                    "input-aware oracle; with --bench-dir the raw folders are found there)")
    args = ap.parse_args()
    rows = {}
    if args.bench_dir is not None:
        for res in sorted((args.bench_dir / "results").glob("b*")):
            csv, truth = res / "gap" / "heldout_speeds.csv", args.bench_dir / "hidden" / f"{res.name}.json"
            if csv.is_file() and truth.is_file():
                rows[res.name] = ceiling(csv, truth)
                raw = args.bench_dir / "raw" / res.name
                if rows[res.name] is not None and raw.is_dir():
                    rows[res.name].update(input_aware_ceiling(res, raw, truth) or {})
    else:
        if args.results is None or args.truth is None:
            ap.error("give --results and --truth, or --bench-dir")
        rows[args.results.name] = ceiling(args.results / "gap" / "heldout_speeds.csv", args.truth)
        if args.raw is not None and rows[args.results.name] is not None:
            rows[args.results.name].update(
                input_aware_ceiling(args.results, args.raw, args.truth) or {})
    rows = {k: v for k, v in rows.items() if v is not None}
    cols = ["n_conditions", "rmse_before_mm_s", "rmse_after_mm_s", "rmse_oracle_mm_s", "closed",
            "closed_ceiling", "rmse_after_vs_oracle_mm_s", "closed_true",
            "rmse_input_oracle_mm_s", "closed_ceiling_input"]
    df = pd.DataFrame(rows).T
    df = df[[c for c in cols if c in df.columns]].astype(float)
    print(df.round(3).to_string())
    if len(df) > 1:
        print("median", df.median().round(3).to_dict())


if __name__ == "__main__":
    main()
