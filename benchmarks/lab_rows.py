"""Calibration rows of the virtual lab from truth files (docs/virtual-lab.md tables).

Usage::

    threep lab generate --out OUT/raw/demo --truth OUT/demo.json --seed 0 --preset paper
    python benchmarks/lab_rows.py OUT/demo.json [more truth files ...]

Prints, per truth file (paper preset): least-squares slopes of the per-condition true
mean speeds over 10-90 / 100-170 / 170-250 Hz (50 Hz excluded) for tunnel and free runs
at full amplitude and tunnel runs at half amplitude, the same on the expected speeds
(truth ensemble), breakpoints, top speeds, half/full ratios, the dip depths, vertical sd,
friction peaks (mean +- sd), mu+/mu-, the claw-state fit and a few speeds and fractions.
Reads truth files only: a validation tool, not analysis code.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from threep_analysis.lab.truth import linear_slope

FREQS = (10, 30, 40, 50, 60, 100, 120, 150, 170, 200, 250)


def _slope(d: dict[float, float], lo: float, hi: float) -> float:
    f = [k for k in d if lo <= k <= hi and k != 50]
    return linear_slope(f, [d[k] for k in f])


def rows(t: dict) -> list[str]:
    """Printable calibration rows of one truth dict."""
    q, sd = t["quantities"], t["quantity_sd"]
    cond: dict[tuple, dict[float, float]] = {}
    for c in t["conditions"]:
        cond.setdefault((c["setup"], c["amplitude"]), {})[c["frequency_hz"]] = c["mean_speed_mm_s"]
    tun, fre, hal = cond[("tunnel", 1.0)], cond[("free", 1.0)], cond[("tunnel", 0.5)]
    ens = {s: {float(k): v["mean"] for k, v in e.items()} for s, e in t["ensemble_speed_mm_s"].items()}
    free: dict[float, list[dict]] = {}  # free-run trial truths per frequency
    for k, v in t["trials"].items():
        if k.startswith("loc_free"):
            free.setdefault(v["frequency_hz"], []).append(v)

    def fmean(f: float, key: str) -> float:
        return float(np.mean([v["claw_fractions"][key] for v in free[f]]))

    def vsd(f: float) -> float:
        return float(np.mean([v["vertical_sd_mm"] for v in free[f]]))

    depth = q["locomotion.dip_rel_depth"]
    top = sorted(depth.items(), key=lambda kv: -kv[1])[:2]
    ps, pb = q["claws.p_stick"], q["claws.p_backward"]
    return [
        f"plateau 100-170 tunnel/free {_slope(tun, 100, 170):+.2f}/{_slope(fre, 100, 170):+.2f}; rise 170-250 "
        f"{_slope(tun, 170, 250):+.2f}/{_slope(fre, 170, 250):+.2f}; half amplitude plateau "
        f"{_slope(hal, 100, 170):+.2f} rise {_slope(hal, 170, 250):+.2f}; low 10-90 "
        f"{_slope(tun, 10, 90):.2f}/{_slope(fre, 10, 90):.2f} mm/s/Hz",
        f"ensemble plateau tunnel/free {_slope(ens['tunnel'], 100, 170):+.2f}/{_slope(ens['free'], 100, 170):+.2f}"
        f" rise {_slope(ens['tunnel'], 170, 250):+.2f}/{_slope(ens['free'], 170, 250):+.2f}; free 250 Hz "
        f"{ens['free'][250.0]:.0f} mm/s",
        f"breakpoints {q['locomotion.breakpoints_hz']}; free at 250 Hz {fre[250]:.0f}, max "
        f"{q['locomotion.max_speed_mm_s']:.0f} mm/s; half >= full at {[f for f in sorted(tun) if hal[f] >= tun[f]]}"
        f"; half/full mean {np.mean([hal[f] / tun[f] for f in tun]):.2f}, max "
        f"{max(hal[f] / tun[f] for f in tun):.2f}; tunnel/free at 250 Hz {tun[250] / fre[250]:.2f}",
        f"dips {q['locomotion.dip_frequencies_hz']}; deepest {top}; vertical sd slope "
        f"{q['locomotion.vertical_sd_slope_mm_per_hz']:.2e} mm/Hz; free sd 30/50/100/250 Hz "
        + "/".join(f"{vsd(f):.3f}" for f in (30.0, 50.0, 100.0, 250.0)) + " mm",
        f"drag {q['friction.drag_peak_force_mN']:.1f} +- {sd['friction.drag_peak_force_mN']:.1f} mN; self-pull "
        f"{q['friction.self_pull_peak_force_mN']:.1f} +- {sd['friction.self_pull_peak_force_mN']:.1f} mN; mu+ "
        f"{q['friction.mu_plus']:.2f}, mu- {q['friction.mu_minus']:.3f}, ratio "
        f"{q['friction.mu_plus'] / q['friction.mu_minus']:.1f}; L_eff/L {q['transmission.effective_length_ratio']:.2f}",
        f"P_forward {q['claws.p_forward']:.3f}; stick at 10 Hz {fmean(10.0, 'stick'):.2f}; fit a {ps['a']:.3f}, "
        f"b {ps['b_per_hz']:.3f}, c_stick {ps['c']:.3f}, c_backward {pb['c']:.3f}",
        "speeds (Hz: mm/s) free " + ", ".join(f"{f}:{fre[f]:.0f}" for f in FREQS),
        "  tunnel " + ", ".join(f"{f}:{tun[f]:.0f}" for f in FREQS),
        "  half " + ", ".join(f"{f}:{hal[f]:.0f}" for f in FREQS),
        "free stick/backward " + ", ".join(f"{f:g} Hz {fmean(f, 'stick'):.2f}/{fmean(f, 'backward'):.2f}"
                                           for f in (10.0, 30.0, 100.0, 170.0, 250.0)),
    ] + _gait_rows(t)


def _gait_rows(t: dict) -> list[str]:
    """Within-cycle gait of the free full-amplitude trials (truth files of LAB_VERSION 8
    on; ``benchmarks/gait_rows.py`` also gives the pipeline's numbers)."""
    from gait_rows import truth_rows

    g = truth_rows(t)
    if not g:
        return []
    return ["within-cycle (free, truth) stop / drive-locked / modulation " + ", ".join(
        f"{f:g} Hz {r['stop_fraction']:.2f}/{r['drive_locked_share']:.2f}/{r['cycle_modulation']:.3f}"
        for f, r in g.items())]


def main() -> None:
    for path in sys.argv[1:]:
        with open(path) as fh:
            t = json.load(fh)
        print(f"{path} (lab {t['version']}, seed {t['seed']}, randomize {t['randomize']})")
        for line in rows(t):
            print("  " + line)


if __name__ == "__main__":
    main()
