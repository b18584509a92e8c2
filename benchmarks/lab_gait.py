"""Within-cycle gait of the virtual lab's free runs, straight from the kernel (no cameras).

Usage::

    python benchmarks/lab_gait.py [--freqs 30 50 150] [--over '{"constant": value}']
                                  [--effects '{"body_resonance": 0}'] [--runs 3]

Runs ``--runs`` noise-free free-run trials (the paper preset's 15 warm-up + 40 recorded
cycles, 20 frames per cycle, own random streams ``gait<j>``) per frequency with the default
constants overridden by ``--over`` and the effects by ``--effects``, and prints, averaged
over the runs: mean, minimum and 5th percentile of the true body speed (mm/s);
``measure.gait.within_cycle_gait`` (stop fraction, drive-locked share, cycle-to-cycle
modulation); the fraction of half-strokes in which the propelling claw pair is caught
(ENGAGED) at some recorded frame, and in which it is still caught at the stroke's end;
and the three largest peaks of the velocity spectrum (Hz). Used for the diagnosis in
docs/virtual-lab.md ("Within-cycle gait").
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from threep_analysis.lab import generate as g
from threep_analysis.lab.dynamics import ENGAGED, draw_contacts, param_vector, simulate
from threep_analysis.lab.params import derived, draw_parameters, resolve_effects
from threep_analysis.measure.gait import within_cycle_gait

WARM, CYCLES, FPC = 15, 40, 20


def run(f: float, over: dict, effects: dict | None, j: int) -> tuple[np.ndarray, np.ndarray]:
    """One free run: kernel output and claw states at 20 frames per cycle (recorded part)."""
    p = draw_parameters(None)
    p.update(over)
    d, eff = derived(p), resolve_effects(effects)
    rng = g._rng(0, f"gait{j}")
    k = g._steps_per_frame(f)
    dt = 1.0 / (FPC * f * k)
    hf, sf, rf = draw_contacts(rng, p, eff["claw_slip"], g.N_DRAWS)
    hr, sr, rr = draw_contacts(rng, p, eff["claw_slip"], g.N_DRAWS)
    pv = param_vector(p, d, eff, frequency_hz=f, amplitude=1.0)
    o, s = simulate(pv, dt, (WARM + CYCLES) * FPC * k, k, hf, sf, rf, hr, sr, rr, *g._NO_WALL)
    return o[WARM * FPC:], s[WARM * FPC:]


def catches(o: np.ndarray, s: np.ndarray) -> tuple[float, float]:
    """Fractions of half-strokes whose propelling pair is caught at some frame / at the
    half-stroke's last frame. The rear pair propels while its foot strokes backward
    relative to the body (claw velocity - body velocity < 0), the front pair otherwise."""
    rel_rear = o[:, 6] - o[:, 1]
    prop = np.where(rel_rear < 0, 1, 0)  # column of the propelling pair
    caught = s[np.arange(len(s)), prop] == ENGAGED
    edges = np.flatnonzero(np.diff(prop) != 0) + 1
    segs = np.split(np.arange(len(s)), edges)[1:-1]  # whole half-strokes only
    if not segs:
        return float("nan"), float("nan")
    return (float(np.mean([caught[i].any() for i in segs])),
            float(np.mean([caught[i[-1]] for i in segs])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--freqs", type=float, nargs="+", default=[30.0, 50.0, 150.0, 200.0])
    ap.add_argument("--over", default="{}")
    ap.add_argument("--effects", default="null")
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    over, effects = json.loads(a.over), json.loads(a.effects)
    print(f"over {over} effects {effects}")
    for f in a.freqs:
        rows = []
        for j in range(a.runs):
            o, s = run(f, over, effects, j)
            v = o[:, 1]
            m = within_cycle_gait(np.arange(v.size) / (FPC * f), v, f)
            c_any, c_end = catches(o, s)
            spec = np.abs(np.fft.rfft(v - v.mean()))
            fr = np.fft.rfftfreq(v.size, 1.0 / (FPC * f))
            rows.append([v.mean(), v.min(), np.percentile(v, 5), m["stop_fraction"],
                         m["drive_locked_share"], m["cycle_modulation"], c_any, c_end,
                         *fr[np.argsort(spec)[::-1][:3]]])
        r = np.mean(rows, axis=0)
        peaks = sorted({round(float(x), 1) for row in rows for x in row[8:]})
        print(f"{f:5.0f} Hz: speed mean {r[0]:.1f}, min {r[1]:.1f}, p5 {r[2]:.1f} mm/s; stop "
              f"{r[3]:.2f}, drive-locked {r[4]:.2f}, modulation {r[5]:.3f}; half-strokes caught "
              f"{r[6]:.2f} (at the end {r[7]:.2f}); spectral peaks (3 per run) {peaks} Hz")


if __name__ == "__main__":
    main()
