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

It reads ``<results>/gap/heldout_speeds.csv`` (written by the diagnosis) and the truth
file; like every benchmark it may read truth, the diagnosis never does. Usage::

    python benchmarks/gap_ceiling.py --results results/demo --truth data/truth/demo.json
    python benchmarks/gap_ceiling.py --bench-dir /tmp/eval/work     # every bNNN in a benchmark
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, help="results/<dataset> of one diagnosis")
    ap.add_argument("--truth", type=Path, help="truth file of that dataset")
    ap.add_argument("--bench-dir", type=Path,
                    help="a benchmark work folder (results/bNNN, hidden/bNNN.json)")
    args = ap.parse_args()
    rows = {}
    if args.bench_dir is not None:
        for res in sorted((args.bench_dir / "results").glob("b*")):
            csv, truth = res / "gap" / "heldout_speeds.csv", args.bench_dir / "hidden" / f"{res.name}.json"
            if csv.is_file() and truth.is_file():
                rows[res.name] = ceiling(csv, truth)
    else:
        if args.results is None or args.truth is None:
            ap.error("give --results and --truth, or --bench-dir")
        rows[args.results.name] = ceiling(args.results / "gap" / "heldout_speeds.csv", args.truth)
    rows = {k: v for k, v in rows.items() if v is not None}
    cols = ["n_conditions", "rmse_before_mm_s", "rmse_after_mm_s", "rmse_oracle_mm_s", "closed",
            "closed_ceiling", "rmse_after_vs_oracle_mm_s", "closed_true"]
    df = pd.DataFrame(rows).T[cols].astype(float)
    print(df.round(3).to_string())
    if len(df) > 1:
        print("median", df.median().round(3).to_dict())


if __name__ == "__main__":
    main()
