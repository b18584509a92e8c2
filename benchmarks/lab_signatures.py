"""Signature of each lab effect switched on alone (docs/virtual-lab.md, Effects table).

Usage: ``python benchmarks/lab_signatures.py [OUT_DIR]``. Generates, with seed 0, a
variant of the quick preset (8 frequencies 10-250 Hz, 3 trials) with every effect off,
then with ``claw_slip`` alone and ``body_resonance`` alone, and prints the free runs'
true mean speed, speed per cycle, backward-slip fraction and vertical sd per frequency,
and the drag peaks. Reads truth files only (a validation tool).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from threep_analysis.lab import params as lab_params
from threep_analysis.lab.generate import generate_dataset

OFF = {"claw_slip": 0, "transmission_compliance": 0, "amplitude_rolloff": 0,
       "body_resonance": 0, "wall_contact": 0, "velocity_drag": 0}


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="lab_sig_"))
    lab_params.PRESETS["signatures"] = {**lab_params.PRESETS["quick"], "loc_trials": 3,
                                        "loc_frequencies_hz": [10, 30, 50, 70, 90, 130, 170, 250]}
    for name, eff in (("all_off", OFF), ("claw_slip", {**OFF, "claw_slip": 1}),
                      ("body_resonance", {**OFF, "body_resonance": 1})):
        t = generate_dataset(out / name / "raw", out / f"{name}.json", 0, "signatures", effects=eff)
        free: dict[float, list] = {}
        for k, v in t["trials"].items():
            if k.startswith("loc_free"):
                free.setdefault(v["frequency_hz"], []).append(v)
        print(name)
        for f in sorted(free):
            vs = free[f]
            sp = float(np.mean([x["mean_speed_mm_s"] for x in vs]))
            print(f"  {f:5.0f} Hz: {sp:6.0f} mm/s ({sp / f:.2f} mm per cycle), backward "
                  f"{np.mean([x['claw_fractions']['backward'] for x in vs]):.2f}, vertical sd "
                  f"{np.mean([x['vertical_sd_mm'] for x in vs]):.3f} mm")
        print(f"  drag peaks {t['quantities']['friction.drag_peak_force_mN']:.1f} mN, sd "
              f"{t['quantity_sd']['friction.drag_peak_force_mN']}")


if __name__ == "__main__":
    main()
