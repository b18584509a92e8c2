"""Coverage of the pipeline's 95 % CIs over many small randomized virtual-lab datasets.

Generates (or reuses) ``quick``-preset ``--randomize`` datasets for seeds ``--seeds``
(default 100-119), runs the pipeline on each (:mod:`validate_recovery`), and for every
quantity counts how often the truth lies inside the reported 95 % CI. Prints the coverage
per quantity with its binomial uncertainty (Wilson 95 % interval of the coverage
proportion; +-1 binomial sd is also given), the median CI width relative to the truth,
and the mean signed error in units of the CI half-width (a bias indicator), and writes
JSON with every row.

Usage::

    python benchmarks/ci_coverage.py --root results/validation --json results/validation/coverage.json

(Named ``ci_coverage.py``, not ``coverage.py``: a ``coverage.py`` in benchmarks/ shadows the
``coverage`` package for every script run from this folder, and numba imports it.)

Quantities without a CI (the dip set) or judged by a stated tolerance
(``transmission.amplitude_max_rel_deviation``) are reported as pass rates, not coverage.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
from pathlib import Path

# load the sibling module from its file (benchmarks/ is not a package)
_HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("validate_recovery", _HERE / "validate_recovery.py")
_vr = importlib.util.module_from_spec(_spec)
sys.modules["validate_recovery"] = _vr
_spec.loader.exec_module(_vr)
Spec, validate = _vr.Spec, _vr.validate

from threep_analysis.atomic import write_json  # noqa: E402


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (95 % by default)."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (centre - half, centre + half)


def coverage_table(rows: list[dict]) -> list[dict]:
    """Per quantity: n datasets with an estimate, k covered, coverage, Wilson interval,
    binomial sd, median relative CI width, mean error / CI half-width."""
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["quantity"], []).append(r)
    out = []
    for q, rs in sorted(by.items()):
        judged = [r for r in rs if r["pass"] is not None]
        n, k = len(judged), sum(1 for r in judged if r["pass"])
        widths, zs = [], []
        for r in judged:
            ci, est, tr = r.get("ci95"), r.get("estimate"), r.get("truth")
            if r["yardstick"] != "ci95" or ci is None or est is None or tr is None:
                continue
            half = 0.5 * (ci[1] - ci[0])
            if tr != 0:
                widths.append((ci[1] - ci[0]) / abs(tr))
            if half > 0:
                zs.append((est - tr) / half)
        widths.sort()
        lo, hi = wilson(k, n)
        out.append({
            "quantity": q,
            "yardstick": judged[0]["yardstick"] if judged else rs[0]["yardstick"],
            "n": n,
            "n_missing": len(rs) - n,
            "covered": k,
            "coverage": k / n if n else float("nan"),
            "wilson95": [lo, hi],
            "binomial_sd": math.sqrt((k / n) * (1 - k / n) / n) if n else float("nan"),
            "median_rel_ci_width": widths[len(widths) // 2] if widths else None,
            "mean_err_over_halfwidth": sum(zs) / len(zs) if zs else None,
        })
    return out


def markdown(table: list[dict]) -> str:
    """Markdown coverage table."""
    lines = ["| quantity | yardstick | n | covered | coverage | Wilson 95 % | +-1 sd | "
             "median CI width / truth | mean (est - truth) / half-width |",
             "|---|---|---|---|---|---|---|---|---|"]
    for t in table:
        if t["n"] == 0:
            lines.append(f"| {t['quantity']} | {t['yardstick']} | 0 | - | not estimated "
                         f"({t['n_missing']} datasets) | - | - | - | - |")
            continue
        w = t["median_rel_ci_width"]
        z = t["mean_err_over_halfwidth"]
        flag = "" if t["yardstick"] != "ci95" or t["coverage"] >= 0.85 else " **under**"
        lines.append(
            f"| {t['quantity']} | {t['yardstick']} | {t['n']} | {t['covered']} | "
            f"{t['coverage']:.2f}{flag} | [{t['wilson95'][0]:.2f}, {t['wilson95'][1]:.2f}] | "
            f"{t['binomial_sd']:.2f} | {'-' if w is None else f'{w:.3g}'} | "
            f"{'-' if z is None else f'{z:+.2f}'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=Path("results/validation"))
    ap.add_argument("--seeds", type=int, nargs=2, default=[100, 119], metavar=("FIRST", "LAST"))
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--regenerate", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    specs = [Spec(f"c{s}", s, a.preset, True) for s in range(a.seeds[0], a.seeds[1] + 1)]
    res = validate(specs, a.root, a.n_boot, a.regenerate,
                   log=lambda m: print(m, file=sys.stderr))
    table = coverage_table([r for r in res["rows"] if r["yardstick"] != "diagnostic"])
    print(markdown(table))
    if a.json:
        write_json(a.json, {**res, "coverage": table})
    return 0


if __name__ == "__main__":
    sys.exit(main())
