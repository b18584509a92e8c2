"""Calibration search of the virtual lab's constants against the paper's numbers.

This calibrates the *lab* (the ground truth generator), never an estimator: the score
compares what the lab produces with the numbers the paper reports. Each evaluation runs
the quick probe of ``benchmarks/lab_probe.py`` (expected speeds at both amplitudes,
claw fractions, drag and self-pull peaks; ~5 s on this machine).

Usage::

    python benchmarks/lab_calibrate.py random --seed 1 --n 150 > random1.jsonl
    python benchmarks/lab_calibrate.py local --start best.json --seed 11 --n 70 > local1.jsonl

``random`` draws every constant of :data:`SPACE` uniformly (log-uniformly where marked);
``local`` runs a (1+1) evolution strategy from ``--start`` (a JSON of constants), moving
2-5 constants at a time by 0.12 of their range. Each line printed is
``{"score", "over", "m"}``; lower is better. The probe's random streams are fixed, so a
score difference below the probe noise (docs/virtual-lab.md) is not a real difference:
check a candidate on whole paper-preset generations with other seeds
(``benchmarks/lab_rows.py``) before adopting it. Used for LAB_VERSION 6 and 7 (for 7 with
the spreads weighted as much as the means, and the hold's stiffness, strength cv and rate
reference searched too) and for the within-cycle candidate of docs/virtual-lab.md (with
the gait terms, :data:`GAIT_TARGETS`, and the forward hold, reversal search and pin
damping searched too; not adopted).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lab_probe as lp  # noqa: E402

from threep_analysis.lab import truth as tr  # noqa: E402
from threep_analysis.lab.params import derived, draw_parameters, resolve_effects  # noqa: E402

SPACE: dict[str, tuple[float, float, bool]] = {  # name: (low, high, log-uniform)
    "fibre_slope_median": (0.3, 1.5, True), "fibre_slope_shape": (1.0, 4.0, False),
    "foot_mode_hz": (120.0, 200.0, False), "foot_damping_ratio": (0.3, 0.6, False),
    "foot_load_coupling_mg": (-0.3, 0.0, False), "catch_skip_speed_mm_s": (470.0, 3000.0, True),
    "kinetic_ratio": (0.05, 0.15, False), "plough_strengthening": (0.0, 1.5, False),
    "backward_impact_drag_mN_s2_per_mm2": (2e-5, 5e-5, True),
    "forward_impact_drag_mN_s2_per_mm2": (4e-6, 1e-5, True),
    "asperity_strength_mN": (8.0, 18.0, False), "rate_strengthening": (1.5, 5.0, False),
    "asperity_strength_cv": (0.08, 0.25, False), "pin_stiffness_mN_per_mm": (150.0, 2000.0, True),
    "rate_ref_mN_s": (1500.0, 20000.0, True),
    "landing_friction": (4.0, 10.0, False), "landing_search_mm": (0.2, 0.8, False),
    "asperity_spacing_mm": (0.6, 2.0, True),
    "reversal_search_ratio": (0.01, 0.3, True), "hold_forward_ratio": (0.0, 2.5, False),
    "pin_damping_ratio": (0.2, 1.0, False),
}
"""Constants searched and their ranges."""


GAIT_TARGETS: dict[str, float] = {"stop30_min": 0.6, "lock_min": 0.4, "mod_hi_max": 0.05}
"""Within-cycle targets of the score (``measure.gait`` on the probe's free runs): at 30 Hz
a stop fraction of at least ``stop30_min`` ("most" cycles, with margin) and a drive-locked
share of at least ``lock_min`` at 30 and 50 Hz; at 50 Hz fewer stops than at 30 Hz; at
150-250 Hz a cycle-to-cycle modulation of at most ``mod_hi_max``."""


def measure(over: dict[str, float], runs: int = 6) -> dict[str, float]:
    """Probe quantities for the default constants overridden by ``over``."""
    p = draw_parameters(None)
    p.update(over)
    d, eff = derived(p), resolve_effects(None)
    gait: dict = {}
    c, claws, _ = lp.speeds(p, d, eff, runs, gait)
    fz = lp.friction_peaks(p, d, eff, seeds=(0, 1))
    ft, vt = c[("tunnel", 1.0)]
    _, vf = c[("free", 1.0)]
    fh, vh = c[("tunnel", 0.5)]
    ratio = vh / np.interp(fh, ft, vt)
    dips, pooled = tr.pooled_dips({s: c[(s, 1.0)] for s in ("tunnel", "free")})
    bp = tr.two_breakpoints(ft[ft != 50], vt[ft != 50])
    sl = lp._slope
    return dict(
        pt=sl(ft, vt, 100, 170), pf=sl(ft, vf, 100, 170), rt=sl(ft, vt, 170, 250),
        rf=sl(ft, vf, 170, 250), ph=sl(fh, vh, 100, 170), rh=sl(fh, vh, 170, 250),
        v250=float(vf[-1]), v100=float(vf[9]), rmax=float(ratio.max()), r10=float(ratio[0]),
        bp1=bp[0], bp2=bp[1], d50=float(pooled.get(50.0, np.nan)),
        nd=float(len([x for x in dips if x != 50.0])),
        pfwd=float(np.mean([x["forward"] for x in claws.values()])),
        bk250=claws[250]["backward"], dm=float(fz["drag"].mean()), ds=float(fz["drag"].std(ddof=1)),
        sm=float(fz["self_pull"].mean()), ss=float(fz["self_pull"].std(ddof=1)),
        stop30=gait[30]["stop_fraction"], lock30=gait[30]["drive_locked_share"],
        stop50=gait[50]["stop_fraction"], lock50=gait[50]["drive_locked_share"],
        mod_hi=max(gait[f]["cycle_modulation"] for f in (150, 200, 250)))


def score(m: dict[str, float]) -> float:
    """Distance from the paper (dimensionless; 0 = every target met)."""
    s = ((m["bp1"] - 100) / 15) ** 2 + ((m["bp2"] - 170) / 20) ** 2
    s += (m["pt"] / 0.4) ** 2 + (m["pf"] / 0.4) ** 2 + (m["ph"] / 0.5) ** 2
    s += sum(max(0.0, 0.8 - m[k]) ** 2 / 0.1 for k in ("rt", "rf")) + max(0.0, 0.5 - m["rh"]) ** 2 / 0.1
    s += ((m["v250"] - 434) / 25) ** 2 + max(0.0, m["rmax"] - 0.85) ** 2 / 0.005
    s += max(0.0, 0.13 - m["d50"]) ** 2 / 0.0004 + 2 * m["nd"]
    s += ((m["dm"] - 21.1) / 2) ** 2 + ((m["ds"] - 3.4) / 1.5) ** 2
    s += ((m["sm"] - 47) / 6) ** 2 + ((m["ss"] - 18) / 6) ** 2
    s += 0.5 * ((m["pfwd"] - 0.559) / 0.05) ** 2
    # within-cycle gait (paper section 3.2, Fig. 7): stop-start at 30 Hz (most cycles reach
    # < 20 % of the mean speed, the fluctuation locked to the drive), fewer stops but still
    # drive-locked fluctuations at 50 Hz, little cycle-to-cycle modulation at >= 150 Hz
    s += max(0.0, GAIT_TARGETS["stop30_min"] - m["stop30"]) ** 2 / 0.01
    s += max(0.0, GAIT_TARGETS["lock_min"] - m["lock30"]) ** 2 / 0.01
    s += max(0.0, GAIT_TARGETS["lock_min"] - m["lock50"]) ** 2 / 0.01
    s += max(0.0, m["stop50"] - m["stop30"]) ** 2 / 0.01
    s += max(0.0, m["mod_hi"] - GAIT_TARGETS["mod_hi_max"]) ** 2 / 0.0004
    return float(s)


def _to_unit(over: dict) -> dict[str, float]:
    return {k: float(np.log(over[k] / lo) / np.log(hi / lo) if lg else (over[k] - lo) / (hi - lo))
            for k, (lo, hi, lg) in SPACE.items()}


def _from_unit(u: dict) -> dict[str, float]:
    return {k: float(np.exp(np.log(lo) + u[k] * np.log(hi / lo)) if lg else lo + u[k] * (hi - lo))
            for k, (lo, hi, lg) in SPACE.items()}


def _emit(over: dict, s: float, m: dict) -> None:
    print(json.dumps({"score": round(s, 3), "over": over,
                      "m": {k: round(float(v), 3) for k, v in m.items()}}), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("random", "local"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--start", type=Path, help="JSON of constants (local mode)")
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    if a.mode == "random":
        for _ in range(a.n):
            over = _from_unit({k: rng.random() for k in SPACE})
            m = measure(over)
            _emit(over, score(m), m)
        return
    best = {k: v for k, v in json.loads(a.start.read_text()).items() if k in SPACE}
    best = {**{k: draw_parameters(None)[k] for k in SPACE}, **best}
    m = measure(best)
    bs, u = score(m), _to_unit(best)
    _emit(best, bs, m)
    for _ in range(a.n):
        u2 = dict(u)
        for k in rng.choice(list(SPACE), size=int(rng.integers(2, 6)), replace=False):
            u2[k] = float(np.clip(u[k] + 0.12 * rng.standard_normal(), 0.0, 1.0))
        cand = _from_unit(u2)
        m = measure(cand)
        s = score(m)
        if s < bs:
            best, bs, u = cand, s, u2
            _emit(best, bs, m)


if __name__ == "__main__":
    main()
