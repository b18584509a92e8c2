"""Calibration probe of the virtual lab: what one set of constants does to the
quantities the paper reports, in seconds instead of a whole paper-preset generation.

Usage::

    python benchmarks/lab_probe.py '{"forward_impact_drag_mN_s2_per_mm2": 8e-6}' [--randomize SEED] [--runs N]

The JSON overrides ``lab.params.DEFAULT_PARAMETERS`` (after ``--randomize`` drew them, if
given). Prints, for the default effects:

* expected speeds (mean of ``--runs`` noise-free runs of 20 cycles after 10 warm-up per
  frequency >= 70 Hz, 3 runs below) on 10-250 Hz (10 Hz steps) for tunnel and free runs
  at full amplitude and (20 Hz steps) tunnel at half amplitude; least-squares slopes of
  10-90 / 100-170 / 170-250 Hz, speed at 250 Hz; the truth's two breakpoints and pooled
  dips on these curves; the frequencies where half amplitude is not slower;
* claw-state fractions of the free runs (35 mm/s threshold) and the vertical sd;
* the within-cycle gait of the free runs at 30, 50, 150, 200, 250 Hz (stop fraction,
  drive-locked share, cycle-to-cycle modulation; ``measure.gait``);
* drag peaks (3 x 20 s) and self-pull per-cycle peaks (3 x 3 s at 80 Hz): mean, sd.

The probe's own noise on speeds is about 2-3 % at 8 runs. Used for the sensitivity table
in docs/virtual-lab.md ("Sensitivities measured for the next calibration").
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from threep_analysis.lab import generate as g
from threep_analysis.lab import truth as tr
from threep_analysis.lab.params import PRESETS, derived, draw_parameters, resolve_effects
from threep_analysis.measure.gait import within_cycle_gait


def friction_peaks(p: dict, d: dict, eff: dict, seeds=(0, 1, 2)) -> dict[str, np.ndarray]:
    """Drag and self-pull peaks (mN) with the paper preset's protocol (the generator's own
    noise-free test simulations, one trial per seed)."""
    plan = PRESETS["paper"]
    f = plan["self_pull_frequency_hz"]
    drag = [tr.drag_peaks(g.drag_sim(g._rng(s, "drag_r1"), p, d, eff, plan)[:, 7]) for s in seeds]
    pull = [tr.cycle_peaks(g.self_pull_sim(g._rng(s, "self_pull_r1"), p, d, eff, plan)[:, 7],
                           g.SELF_PULL_SAMPLES_PER_CYCLE, int(0.3 * f)) for s in seeds]
    return {"drag": np.concatenate(drag), "self_pull": np.concatenate(pull)}


GAIT_FREQUENCIES_HZ = (30, 50, 150, 200, 250)
"""Free-run frequencies whose within-cycle gait :func:`speeds` reports."""


def speeds(p: dict, d: dict, eff: dict, runs: int,
           gait: dict | None = None) -> tuple[dict, dict, dict]:
    """Expected speeds per (setup, amplitude), free-run claw fractions and vertical sd;
    with ``gait`` (a dict, filled in place) also the within-cycle gait
    (``measure.gait.within_cycle_gait`` of the true body velocity, averaged over the runs)
    of the free runs at :data:`GAIT_FREQUENCIES_HZ`."""
    f25, f13 = list(range(10, 251, 10)), list(range(10, 251, 20))
    curves, claws, vz = {}, {}, {}
    for setup, amp, freqs in (("tunnel", 1.0, f25), ("free", 1.0, f25), ("tunnel", 0.5, f13)):
        v_f = []
        for f in freqs:
            v, cf, zz, gg = [], [], [], []
            for j in range(runs if f >= 70 else 3):
                key = f"probe_{setup}_{amp}_{f}_{j}"
                o = g._loco_sim(g._rng(11, key), g._rng(11, key + "/w"), setup, amp, float(f),
                                p, d, eff, 10, 20, False, g.ENSEMBLE_DRAWS)
                v.append((o[-1, 0] - o[0, 0]) * f / 20)
                if setup == "free":
                    cf.append(tr.claw_fractions(o[:, 5:7]))
                    zz.append(np.std(o[:, 2]))
                    if gait is not None and f in GAIT_FREQUENCIES_HZ:
                        gg.append(within_cycle_gait(np.arange(len(o)) / (20.0 * f), o[:, 1], f))
            if gg:
                gait[f] = {k: float(np.mean([x[k] for x in gg])) for k in gg[0]}
            v_f.append(np.mean(v))
            if cf:
                claws[f] = {k: float(np.mean([c[k] for c in cf])) for k in cf[0]}
                vz[f] = float(np.mean(zz))
        curves[(setup, amp)] = (np.array(freqs, float), np.array(v_f))
    return curves, claws, vz


def _slope(f: np.ndarray, v: np.ndarray, lo: float, hi: float) -> float:
    m = (f >= lo) & (f <= hi)
    return float(np.polyfit(f[m], v[m], 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("overrides", nargs="?", default="{}", help="JSON {constant: value}")
    ap.add_argument("--randomize", type=int, default=None, metavar="SEED")
    ap.add_argument("--runs", type=int, default=8)
    a = ap.parse_args()
    over = json.loads(a.overrides)
    rng = g._rng(a.randomize, "parameters") if a.randomize is not None else None
    p = draw_parameters(rng)
    unknown = set(over) - set(p)
    if unknown:
        raise SystemExit(f"unknown constants: {sorted(unknown)}")
    p.update(over)
    d, eff = derived(p), resolve_effects(None)
    t0 = time.perf_counter()
    gait: dict = {}
    curves, claws, vz = speeds(p, d, eff, a.runs, gait)
    fz = friction_peaks(p, d, eff)
    print(json.dumps(over), "randomize", a.randomize, f"({time.perf_counter() - t0:.0f} s)")
    for (setup, amp), (f, v) in curves.items():
        print(f"  {setup} a={amp:g}: slope 10-90 {_slope(f, v, 10, 90):.2f}, 100-170 "
              f"{_slope(f, v, 100, 170):+.2f}, 170-250 {_slope(f, v, 170, 250):+.2f} mm/s/Hz; "
              f"250 Hz {v[-1]:.0f} mm/s; speeds {np.round(v).astype(int).tolist()}")
    ft, vt = curves[("tunnel", 1.0)]
    fh, vh = curves[("tunnel", 0.5)]
    dips, pooled = tr.pooled_dips({s: curves[(s, 1.0)] for s in ("tunnel", "free")})
    print(f"  breakpoints (tunnel, 50 Hz excluded) {tr.two_breakpoints(ft[ft != 50], vt[ft != 50])}; "
          f"dips {dips} (50 Hz depth {pooled.get(50.0, float('nan')):.3f}); half amplitude not slower at "
          f"{[int(x) for x, y in zip(fh, vh, strict=True) if y >= np.interp(x, ft, vt)]} Hz")
    print("  half / full (tunnel): " + " ".join(
        f"{y / np.interp(x, ft, vt):.2f}" for x, y in zip(fh, vh, strict=True)))
    print("  claws (free) forward/stick/backward: " + ", ".join(
        f"{f} Hz {c['forward']:.2f}/{c['stick']:.2f}/{c['backward']:.2f}"
        for f, c in claws.items() if f in (10, 30, 70, 110, 170, 250))
        + f"; mean forward {np.mean([c['forward'] for c in claws.values()]):.3f}")
    print("  vertical sd (free) mm: " + ", ".join(f"{f} Hz {vz[f]:.3f}" for f in (30, 50, 100, 170, 250)))
    print("  within-cycle gait (free, true velocity) stop fraction / drive-locked share / "
          "cycle modulation: " + ", ".join(
              f"{f} Hz {g['stop_fraction']:.2f}/{g['drive_locked_share']:.2f}/{g['cycle_modulation']:.3f}"
              for f, g in gait.items()))
    dr, pu = fz["drag"], fz["self_pull"]
    print(f"  drag peaks {dr.mean():.1f} +- {dr.std(ddof=1):.1f} mN (n {dr.size}); self-pull "
          f"{pu.mean():.1f} +- {pu.std(ddof=1):.1f} mN (n {pu.size}; 5/50/95 % "
          f"{np.round(np.percentile(pu, [5, 50, 95])).astype(int).tolist()}); mu+ "
          f"{pu.mean() / d['weight_mN']:.2f}")


if __name__ == "__main__":
    main()
