"""Recovery validation: run the measurement pipeline on virtual-lab datasets and compare
every summary quantity with the lab's truth file.

For each dataset spec ``NAME:SEED:PRESET[:r]`` (``r`` = ``--randomize``) the script
generates the dataset with the ``threep lab generate`` CLI (skipped when the folder and
truth already exist, unless ``--regenerate``), runs ingest + the four measurement stages +
the summary exactly as the Snakemake rules do (same functions, same config defaults, in
this process), and compares each estimate with the truth:

* scalars and list/dict components with a CI: pass when the truth is inside the 95 % CI;
* ``transmission.amplitude_max_rel_deviation``: a maximum of |deviations| is biased
  upward by noise (it is >= 0 and its noise-free value is 0 when the output is flat), so
  its CI cannot be expected to cover the truth; pass when ``|estimate - truth| <=
  MAXDEV_TOL`` (stated tolerance);
* ``claws.p_stick.c``: CI, or |estimate - truth| <= ``STICK_C_TOL`` (a measured
  classification bias at high frequency that the CI does not carry);
* ``locomotion.dip_frequencies_hz``: a set, no CI; pass when every truth dip (pooled
  ensemble relative depth >= the lab's threshold) is detected and no frequency whose true
  depth is < ``DIP_CLEAR_NO`` is (:func:`judge_dips`).

Prints a table (quantity x dataset: estimate, CI, truth, pass) and writes JSON with every
row. Usage::

    python benchmarks/validate_recovery.py --root results/validation \\
        --datasets s1:1:paper s2:2:paper s3:3:paper r11:11:paper:r r12:12:paper:r \\
        r13:13:paper:r --json results/validation/recovery.json

Only this script and the tests read truth files; the pipeline never does.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

if __name__ == "__main__":  # single-core runs; never change the env of an importing test
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from threep_analysis.atomic import write_json  # noqa: E402

MAXDEV_TOL = 0.03  # absolute tolerance on transmission.amplitude_max_rel_deviation
AMP_REL_TOL = 1e-3  # relative tolerance on transmission.output_amplitude_mm (see compare)
STICK_C_TOL = 0.025
"""Absolute tolerance on ``claws.p_stick.c`` beside its CI: the classifier misses part of
the one-frame stick episodes at >= 170 Hz (20 frames per cycle), a bias of about -0.02 in
the stick fraction there (measured per frequency, docs/validation.md) that the bootstrap
over trials cannot carry; c is fitted mostly from those frequencies."""
EXPERIMENTS = (
    "locomotion",
    "stopping",
    "transmission_bench",
    "transmission_sweep",
)
THREEP = str(Path(sys.executable).with_name("threep"))


@dataclass(frozen=True)
class Spec:
    """One dataset: name, lab seed, preset, randomize flag, extra lab effects."""

    name: str
    seed: int
    preset: str
    randomize: bool
    effects: tuple[str, ...] = ()

    @classmethod
    def parse(cls, text: str) -> Spec:
        """``NAME:SEED:PRESET[:r][:EFFECT=S...]``."""
        parts = text.split(":")
        if len(parts) < 3:
            raise ValueError(f"dataset spec {text!r}: expected NAME:SEED:PRESET[:r]")
        rest = parts[3:]
        rnd = "r" in rest
        eff = tuple(p for p in rest if "=" in p)
        return cls(parts[0], int(parts[1]), parts[2], rnd, eff)


def generate(spec: Spec, root: Path, regenerate: bool = False) -> tuple[Path, Path]:
    """Generate ``root/raw/NAME`` and ``root/truth/NAME.json`` with the lab CLI."""
    raw = root / "raw" / spec.name
    truth = root / "truth" / f"{spec.name}.json"
    if raw.is_dir() and truth.is_file() and not regenerate:
        return raw, truth
    truth.parent.mkdir(parents=True, exist_ok=True)
    cmd = [THREEP, "lab", "generate", "--out", str(raw), "--truth", str(truth),
           "--seed", str(spec.seed), "--preset", spec.preset, "--force"]
    if spec.randomize:
        cmd.append("--randomize")
    for e in spec.effects:
        cmd += ["--effect", e]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return raw, truth


def run_pipeline(raw: Path, res: Path, n_boot: int = 2000, seed: int = 0,
                 threshold_mm_s: float = 35.0) -> dict:
    """Ingest (validated) + transmission, friction, locomotion, claws stages + summary, the
    same calls as workflow/rules/*.smk with the default config. Returns summary.json."""
    from threep_analysis.io.dataset import load_dataset, load_tracks
    from threep_analysis.measure import stages
    from threep_analysis.measure.summary import write_summary

    ds = load_dataset(raw, validate=True)
    tk = res / "tracks"
    tk.mkdir(parents=True, exist_ok=True)
    paths = {}
    for e in EXPERIMENTS:
        ids = ds.trials.loc[ds.trials["experiment"] == e, "trial"].tolist()
        p = tk / f"{e}.parquet"
        load_tracks(ds, ids).to_parquet(p, index=False)
        paths[e] = p if ids else None
    stages.run_transmission(raw, paths["transmission_bench"], paths["transmission_sweep"],
                            res / "transmission", n_boot=n_boot, seed=seed)
    stop_csv = None
    if paths["stopping"] is not None:
        stages.run_stopping(raw, paths["stopping"], res / "friction", n_boot=n_boot, seed=seed)
        stop_csv = res / "friction" / "stopping.csv"
    stages.run_friction(raw, stop_csv, res / "friction", n_boot=n_boot, seed=seed)
    stages.run_locomotion(raw, tk / "locomotion.parquet", res / "locomotion",
                          threshold_mm_s, n_boot=n_boot, seed=seed)
    stages.run_claws(res / "locomotion" / "kinematics.parquet",
                     res / "locomotion" / "trials.csv", res / "claws", n_boot=n_boot, seed=seed)
    parts = [res / s / f"{s}.json" for s in ("transmission", "friction", "locomotion", "claws")]
    if paths["stopping"] is not None:
        parts.append(res / "friction" / "stopping.json")
    return write_summary(parts, res / "summary.json")


def _num(x):
    return None if x is None else float(x)


DIP_DEPTH_KEY = "locomotion.dip_rel_depth"
"""Truth-only key: {frequency: pooled ensemble relative depth} (the yardstick of the dips)."""
TRUTH_ONLY = {DIP_DEPTH_KEY}
DIP_TRUTH_THRESHOLD = 0.08
"""The lab's rule: a truth dip has a pooled ensemble relative depth >= this."""
DIP_CLEAR_NO = 0.03
"""Frequencies whose true pooled relative depth is below this are clearly not dips."""


def judge_dips(estimate: list, truth_set: list, depth: dict | None,
               depth_se: dict | None = None) -> dict:
    """Row fields for the dip set. With the truth's per-frequency ensemble depths: pass when
    every clear truth dip (depth - 2 se >= DIP_TRUTH_THRESHOLD, se = the ensemble's own
    standard error, 0 if not given) is detected and nothing whose true depth + 2 se is
    < DIP_CLEAR_NO is; a frequency in between (a shallow depression, or a truth dip whose
    ensemble depth is within 2 se of the threshold) may go either way. Without depths:
    pass on set equality."""
    est = sorted(float(a) for a in estimate)
    tru = sorted(float(a) for a in truth_set)
    if depth is None:
        return {"estimate": est, "ci95": None, "truth": tru, "yardstick": "set",
                "pass": est == tru, "note": ""}
    d = {float(k): float(x) for k, x in depth.items()}
    se = {float(k): float(x) for k, x in (depth_se or {}).items()}
    clear = [f for f in tru if d.get(f, 1.0) - 2 * se.get(f, 0.0) >= DIP_TRUTH_THRESHOLD]
    missed = [f for f in clear if f not in est]
    grey_missed = [f for f in tru if f not in clear and f not in est]
    false = [f for f in est if f not in tru and d.get(f, 0.0) + 2 * se.get(f, 0.0) < DIP_CLEAR_NO]
    grey = [f for f in est if f not in tru and f not in false]
    note = "; ".join(x for x in (f"missed {missed}" if missed else "",
                                  f"false {false}" if false else "",
                                  f"near-threshold extra {grey}" if grey else "",
                                  f"near-threshold truth dips not found {grey_missed}"
                                  if grey_missed else "") if x)
    return {"estimate": est, "ci95": None, "truth": tru,
            "yardstick": f"clear truth dips found, none with true depth < {DIP_CLEAR_NO}",
            "pass": not missed and not false, "note": note}


def compare(name: str, summary: dict, truth: dict) -> list[dict]:
    """One row per scalar component: dataset, quantity, estimate, ci, truth, yardstick,
    pass (None when the pipeline gave no estimate), note."""
    q = summary.get("quantities", {})
    rows = []
    for key, tv in sorted(truth.get("quantities", {}).items()):
        if key in TRUTH_ONLY:
            continue
        e = q.get(key)
        base = {"dataset": name, "quantity": key}
        if e is None or e.get("value") is None:
            rows.append({**base, "estimate": None, "ci95": None, "truth": tv,
                         "yardstick": "missing", "pass": None,
                         "note": "not estimated (see the stage notes)"})
            continue
        v, ci = e["value"], e.get("ci95")
        if key == "locomotion.dip_frequencies_hz":
            rows.append({**base, **judge_dips(v, tv, truth["quantities"].get(DIP_DEPTH_KEY),
                                              truth.get("quantity_sd", {}).get(DIP_DEPTH_KEY))})
            continue
        if isinstance(tv, dict):
            comps = [(f"{key}.{c}", v.get(c), (ci or {}).get(c), tv[c]) for c in tv]
        elif isinstance(tv, list):
            comps = [(f"{key}[{i}]", v[i], (ci or [None] * len(tv))[i], tv[i])
                     for i in range(len(tv))]
        else:
            comps = [(key, v, ci, tv)]
        for qn, vv, cc, tt in comps:
            r = {**base, "quantity": qn, "estimate": _num(vv), "ci95": cc, "truth": _num(tt)}
            if key == "transmission.amplitude_max_rel_deviation":
                r.update(yardstick=f"|est - truth| <= {MAXDEV_TOL}",
                         **{"pass": abs(float(vv) - float(tt)) <= MAXDEV_TOL},
                         note="max of |deviations|: biased upward by noise")
            elif key == "transmission.output_amplitude_mm" and cc is not None:
                # the CI (bootstrap over ~50 trials) is ~1e-4 wide and holds only noise; the
                # harmonic fit's truncation of the sharp output waveform is a systematic
                # -2e-4 .. -3e-4 relative, so the yardstick is CI or 0.1 % relative
                inside = bool(cc[0] <= tt <= cc[1])
                rel = abs(float(vv) / float(tt) - 1.0)
                r.update(yardstick=f"ci95 or rel <= {AMP_REL_TOL:g}",
                         **{"pass": inside or rel <= AMP_REL_TOL},
                         note=f"rel err {float(vv) / float(tt) - 1.0:+.2e}")
            elif qn == "claws.p_stick.c" and cc is not None and None not in cc:
                inside = bool(cc[0] <= tt <= cc[1])
                r.update(yardstick=f"ci95 or |est - truth| <= {STICK_C_TOL}",
                         **{"pass": inside or abs(float(vv) - float(tt)) <= STICK_C_TOL},
                         note="" if inside else f"outside CI, error {float(vv) - float(tt):+.3f} "
                         "(one-frame sticks at high f, see STICK_C_TOL)")
            elif cc is None or cc[0] is None or cc[1] is None or vv is None:
                r.update(yardstick="ci95", **{"pass": None}, note="no CI")
            else:
                r.update(yardstick="ci95", **{"pass": bool(cc[0] <= tt <= cc[1])}, note="")
            rows.append(r)
    return rows


def selfpull_alternative(name: str, summary: dict, truth: dict) -> list[dict]:
    """The self-pull estimate with whole-spike windows (reported by the friction stage as
    ``whole_spike_mean_mN``; each pull counted once) beside the drive-period estimate and
    the truth, not judged: it is a different estimand (see docs/validation.md)."""
    key = "friction.self_pull_peak_force_mN"
    e = summary.get("quantities", {}).get(key) or {}
    if e.get("whole_spike_mean_mN") is None:
        return []
    return [{"dataset": name, "quantity": key + " (alternative: whole-spike windows)",
             "estimate": float(e["whole_spike_mean_mN"]), "ci95": None,
             "truth": truth.get("quantities", {}).get(key), "yardstick": "diagnostic",
             "pass": None,
             "note": f"local-max fraction of drive-period maxima {e.get('local_max_fraction')}"}]


def _fmt(x, digits=4):
    if x is None:
        return "-"
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(a, digits) for a in x) + "]"
    if isinstance(x, float) and (x == 0 or 1e-3 <= abs(x) < 1e5):
        return f"{x:.{digits}g}"
    if isinstance(x, float):
        return f"{x:.3e}" if math.isfinite(x) else str(x)
    return str(x)


def table(rows: list[dict]) -> str:
    """Markdown table: quantity, dataset, estimate, CI, truth, pass."""
    out = ["| quantity | dataset | estimate | 95 % CI | truth | yardstick | pass |",
           "|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["quantity"], r["dataset"])):
        ci = r["ci95"]
        ci_s = "-" if ci is None else f"[{_fmt(ci[0])}, {_fmt(ci[1])}]"
        p = {True: "yes", False: "**NO**", None: "n/a"}[r["pass"]]
        out.append(f"| {r['quantity']} | {r['dataset']} | {_fmt(r['estimate'])} | {ci_s} | "
                   f"{_fmt(r['truth'])} | {r['yardstick']} | {p} |")
    return "\n".join(out)


def validate(specs: list[Spec], root: Path, n_boot: int = 2000, regenerate: bool = False,
             log=print) -> dict:
    """Generate, run and compare every dataset; returns {rows, datasets, lab_version}."""
    rows, info = [], []
    for s in specs:
        t0 = time.perf_counter()
        raw, truth_path = generate(s, root, regenerate)
        t1 = time.perf_counter()
        summary = run_pipeline(raw, root / "results" / s.name, n_boot=n_boot)
        t2 = time.perf_counter()
        truth = json.loads(truth_path.read_text(encoding="utf-8"))
        r = compare(s.name, summary, truth)
        r += selfpull_alternative(s.name, summary, truth)
        rows += r
        n_pass = sum(1 for x in r if x["pass"])
        n_fail = sum(1 for x in r if x["pass"] is False)
        info.append({"name": s.name, "seed": s.seed, "preset": s.preset,
                     "randomize": s.randomize, "effects": list(s.effects),
                     "lab_version": truth.get("version"),
                     "excluded_trials": len(summary.get("excluded_trials", [])),
                     "generate_s": round(t1 - t0, 1), "pipeline_s": round(t2 - t1, 1),
                     "pass": n_pass, "fail": n_fail})
        log(f"{s.name}: {n_pass} pass, {n_fail} fail, "
            f"{sum(1 for x in r if x['pass'] is None)} n/a "
            f"(generate {t1 - t0:.0f} s, pipeline {t2 - t1:.0f} s)")
    return {"datasets": info, "rows": rows, "n_boot": n_boot, "maxdev_tol": MAXDEV_TOL}


# the paper's reported numbers (Zhou & Gravish 2020), keyed like summary.json
PAPER = [
    ("transmission.effective_length_ratio", None, "0.6 (L_eff = 0.6 L)"),
    ("transmission.amplitude_flatness", None, "flat over 10-250 Hz (fig. 6)"),
    ("friction.drag_peak_force_mN", None, "21.1 +- 3.4 mN"),
    ("friction.self_pull_peak_force_mN", None, "47 +- 18 mN"),
    ("friction.mu_plus", None, "9.6"),
    ("friction.mu_minus", None, "0.33"),
    ("friction.resistive_force_mN", None, "1.62 mN"),
    ("friction.force_asymmetry_ratio", None, "~40 in the text; 9.6 / 0.33 = 29"),
    ("locomotion.breakpoints_hz", 0, "~100 Hz"),
    ("locomotion.breakpoints_hz", 1, "~170 Hz"),
    ("locomotion.max_speed_mm_s", None, "434 mm/s (free run)"),
    ("locomotion.dip_frequencies_hz", None, "50 Hz"),
    ("locomotion.vertical_sd_slope_mm_per_hz", None, "sd increases linearly with f"),
    ("claws.p_forward", None, "0.559"),
    ("claws.p_stick", "a", "0.388"),
    ("claws.p_stick", "b_per_hz", "0.015 /Hz"),
    ("claws.p_stick", "c", "0.024"),
    ("claws.p_backward", "c", "0.417"),
]


def paper_table(summary: dict, truth: dict | None = None) -> str:
    """Markdown: each of the paper's numbers beside the pipeline's estimate, 95 % CI (and
    sd where reported) and, when given, the lab truth."""
    q = summary.get("quantities", {})
    tq = (truth or {}).get("quantities", {})
    head = "| quantity | paper | estimate | 95 % CI | sd | truth (lab) |"
    lines = [head, "|---|---|---|---|---|---|"]
    for key, comp, paper in PAPER:
        e = q.get(key) or {}
        v, ci, t = e.get("value"), e.get("ci95"), tq.get(key)
        if comp is not None:
            v = None if v is None else v[comp]
            ci = None if ci is None else ci[comp]
            t = None if t is None else t[comp]
        name = key if comp is None else f"{key}[{comp}]" if isinstance(comp, int) else \
            f"{key}.{comp}"
        ci_s = "-" if ci is None else f"[{_fmt(ci[0])}, {_fmt(ci[1])}]"
        sd = e.get("sd") if comp is None else None
        lines.append(f"| {name} | {paper} | {_fmt(v)} | {ci_s} | {_fmt(sd)} | {_fmt(t)} |")
    return "\n".join(lines)


DEFAULT = ["s1:1:paper", "s2:2:paper", "s3:3:paper", "r11:11:paper:r", "r12:12:paper:r",
           "r13:13:paper:r"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=Path("results/validation"))
    ap.add_argument("--datasets", nargs="+", default=DEFAULT,
                    help="NAME:SEED:PRESET[:r][:EFFECT=S] (default: %(default)s)")
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--regenerate", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--md", type=Path, default=None, help="write the table as markdown")
    ap.add_argument("--paper-table", metavar="NAME", default=None,
                    help="also print the paper's numbers beside the estimates of NAME")
    a = ap.parse_args(argv)
    specs = [Spec.parse(s) for s in a.datasets]
    if any(s.seed == 0 and s.preset == "paper" and not s.randomize for s in specs):
        print("note: the demo dataset (paper, seed 0) is not a validation set; use it for "
              "the paper table only", file=sys.stderr)
    out = validate(specs, a.root, a.n_boot, a.regenerate)
    print(table(out["rows"]))
    n_fail = sum(1 for r in out["rows"] if r["pass"] is False)
    print(f"\n{sum(1 for r in out['rows'] if r['pass'])} pass, {n_fail} fail, "
          f"{sum(1 for r in out['rows'] if r['pass'] is None)} n/a")
    if a.json:
        write_json(a.json, out)
    if a.md:
        from threep_analysis.atomic import write_text

        write_text(a.md, table(out["rows"]) + "\n")
    if a.paper_table:
        summ = json.loads((a.root / "results" / a.paper_table / "summary.json").read_text())
        tru = json.loads((a.root / "truth" / f"{a.paper_table}.json").read_text())
        print("\n" + paper_table(summ, tru))
    return 0


if __name__ == "__main__":
    sys.exit(main())
