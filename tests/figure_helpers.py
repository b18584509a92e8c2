"""Synthetic, paper-shaped input tables for the figure tests (seeded, deterministic).

Shapes follow Zhou & Gravish 2020: linear speed rise to ~100 Hz, plateau 100-170 Hz,
rise above 170 Hz, a dip at 50 Hz; claw-state fractions from the printed fits; bench
output from eq. 3 with L_eff = 0.6 L; drag peaks ~21 mN, self-pull peaks ~47 mN, stopping
with mu- = 0.33.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from threep_analysis.figures.transmission import output_displacement_mm
from threep_analysis.units import G_MM_S2

PAPER_FIT = {
    "p_forward": 0.559,
    "p_stick": {"a": 0.388, "b_per_hz": 0.015, "c": 0.024},
    "p_backward": {"a": 0.388, "b_per_hz": 0.015, "c": 0.417},
}
FREQS_HZ = np.arange(10.0, 251.0, 10.0)
BREAKPOINTS = {"tunnel": [100.0, 170.0]}


def speed_shape(f: np.ndarray, dip: bool = True, plateau: bool = True) -> np.ndarray:
    """Linear-plateau-linear speed (mm/s) vs frequency (Hz), optional 50 Hz dip."""
    f = np.asarray(f, float)
    if plateau:
        v = np.where(f <= 100, 1.4 * f, np.where(f <= 170, 140 + 0.1 * (f - 100), 147 + 2.2 * (f - 170)))
    else:
        v = 1.3 * f
    if dip:
        v = np.where(np.isclose(f, 50.0), 0.45 * v, v)
    return v


def condition_table(seed: int = 1, dip: bool = True, plateau: bool = True) -> pd.DataFrame:
    """Condition means: tunnel full/half amplitude and free full amplitude."""
    rng = np.random.default_rng(seed)
    rows = []
    for setup, amp, scale in (("tunnel", 1.0, 1.0), ("tunnel", 0.5, 0.55), ("free", 1.0, 1.3)):
        v = scale * speed_shape(FREQS_HZ, dip, plateau) * (1 + 0.02 * rng.standard_normal(FREQS_HZ.size))
        rows.append(pd.DataFrame({"setup": setup, "amplitude": amp, "frequency_hz": FREQS_HZ,
                                  "mean_speed_mm_s": v, "sd_mm_s": 0.08 * v + 2.0, "n": 3}))
    return pd.concat(rows, ignore_index=True)


def model_table() -> pd.DataFrame:
    """Model overlays for the tunnel series (no dip)."""
    f = np.linspace(10, 250, 49)
    return pd.concat([pd.DataFrame({"setup": "tunnel", "amplitude": a, "frequency_hz": f,
                                    "model_speed_mm_s": s * speed_shape(f, dip=False)}) for a, s in ((1.0, 1.0), (0.5, 0.55))],
                     ignore_index=True)


def bench_table(seed: int = 2, ratio: float = 0.6, freq_hz: float = 20.0) -> pd.DataFrame:
    """Bench test: input 0-250 um sinusoid, output eq. 3 with L_eff = ratio * 5 mm + noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, 0.15, 1 / 2000.0)
    li = 0.125 * (1 - np.cos(2 * np.pi * freq_hz * t))
    fit = output_displacement_mm(li, 10.0, ratio * 5.0)
    return pd.DataFrame({"time_s": t, "input_mm": li + 0.002 * rng.standard_normal(t.size),
                         "output_mm": fit + 0.006 * rng.standard_normal(t.size),
                         "output_rigid_mm": output_displacement_mm(li, 10.0, 5.0), "output_fit_mm": fit})


def kinematics_table(seed: int = 3, freqs=(30.0, 50.0, 110.0, 200.0)) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Kinematics of four example trials (frame rate 20x drive) and their trial table."""
    rng = np.random.default_rng(seed)
    parts, trials = [], []
    for f in freqs:
        fs = 20 * f
        t = np.arange(0, 20 / f, 1 / fs)
        vmean = float(speed_shape(np.array([f]))[0])
        vel = vmean * (1 - np.cos(4 * np.pi * f * t)) * (1.0 if f < 100 else 0.3) + (0 if f < 100 else 0.7 * vmean)
        pos = np.concatenate([[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) / fs)])
        meas = pos + 0.02 * rng.standard_normal(t.size)
        raw = np.gradient(meas, 1 / fs)
        name = f"loc_free_f{int(f):03d}_r1"
        parts.append(pd.DataFrame({"trial": name, "frame": np.arange(t.size), "time_s": t, "body_s_mm": meas,
                                   "body_vel_raw_mm_s": raw, "body_vel_kf_mm_s": vel * (1 + 0.02 * np.sin(2 * np.pi * t / t[-1]))}))
        trials.append({"trial": name, "frequency_hz": f})
    return pd.concat(parts, ignore_index=True), pd.DataFrame(trials)


def phase_table(seed: int = 4, freqs=(30.0, 130.0, 230.0)) -> pd.DataFrame:
    """Phase-folded claw velocity (mm/s) over many cycles."""
    rng = np.random.default_rng(seed)
    parts = []
    for f in freqs:
        ph = rng.random(2000)
        aw = 0.89 * 2 * np.pi * f
        v = 0.4 * aw * np.clip(np.sin(2 * np.pi * ph), 0, None) - 0.15 * aw * np.clip(-np.sin(2 * np.pi * ph), 0, None) * (f / 230)
        parts.append(pd.DataFrame({"frequency_hz": f, "phase": ph, "claw_vel_mm_s": v + 0.05 * aw * rng.standard_normal(ph.size)}))
    return pd.concat(parts, ignore_index=True)


def fractions_table(seed: int = 5, fit=PAPER_FIT) -> pd.DataFrame:
    """Claw-state fractions (mean, sd) from the fit plus noise; rows sum to one."""
    rng = np.random.default_rng(seed)
    f = np.arange(30.0, 251.0, 20.0)
    from threep_analysis.figures.claws import claw_fit_curves

    c = claw_fit_curves(fit, f)
    stick = c["stick"] + 0.01 * rng.standard_normal(f.size)
    fwd = c["forward"] + 0.01 * rng.standard_normal(f.size)
    back = 1 - stick - fwd
    return pd.DataFrame({"frequency_hz": f, "p_stick": stick, "p_forward": fwd, "p_backward": back,
                         "p_stick_sd": 0.03, "p_forward_sd": 0.03, "p_backward_sd": 0.03})


def model_timeseries() -> pd.DataFrame:
    """Fig. 10 (b)/(c)-like velocity examples over three periods."""
    t = np.linspace(0, 3, 601)
    ref = np.abs(np.sin(2 * np.pi * t))
    rows = []
    for model, f, vel in (("deterministic", 50.0, ref), ("deterministic", 250.0, 0.55 + 0.1 * np.sin(4 * np.pi * t)),
                          ("stochastic", 50.0, ref * np.where(np.floor(2 * t) % 3 == 1, 0.5, 1.0)),
                          ("stochastic", 250.0, 0.35 + 0.1 * np.sin(4 * np.pi * t))):
        rows.append(pd.DataFrame({"time_over_period": t, "vel_over_aw": vel, "ref_over_aw": ref, "model": model, "frequency_hz": f}))
    return pd.concat(rows, ignore_index=True)


def model_sweeps() -> pd.DataFrame:
    """Fig. 10 (d)-like mean speed sweeps over gamma and beta."""
    f = np.linspace(10, 250, 25)
    vmax = 0.89 * 2 * np.pi * f
    rows = []
    for g in (0.0, 0.25, 0.5, 0.75, 1.0):
        rows.append(pd.DataFrame({"model": "deterministic", "gamma": g, "beta": 1.0, "frequency_hz": f,
                                  "mean_speed_mm_s": vmax * (2 / np.pi) / (1 + g * f / 150)}))
        rows.append(pd.DataFrame({"model": "stochastic", "gamma": g, "beta": 0.3, "frequency_hz": f,
                                  "mean_speed_mm_s": speed_shape(f, dip=False) * (1.5 - 0.5 * g)}))
    for b in (0.1, 0.5, 0.9):
        rows.append(pd.DataFrame({"model": "stochastic", "gamma": 1.0, "beta": b, "frequency_hz": f,
                                  "mean_speed_mm_s": speed_shape(f, dip=False) * (0.7 + 0.5 * b)}))
    return pd.concat(rows, ignore_index=True)


def friction_tables(seed: int = 6) -> dict[str, pd.DataFrame]:
    """Drag sawtooth (~21 mN peaks), self-pull (~47 mN), stopping with mu- = 0.33."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, 20, 0.01)
    period = 2.0
    phase = (t % period) / period
    amp = 21.1 + 3.4 * rng.standard_normal(int(t[-1] / period) + 1)
    drag = amp[(t // period).astype(int)] * phase + 0.3 * rng.standard_normal(t.size)
    i_pk = np.array([np.argmax(np.where((t // period) == k, drag, -np.inf)) for k in range(int(t[-1] / period))])
    t2 = np.arange(0, 0.5, 1 / 5000)
    cyc = (t2 * 80).astype(int)
    amp2 = np.clip(47 + 18 * rng.standard_normal(cyc.max() + 1), 5, None)
    pull = amp2[cyc] * np.clip(np.sin(2 * np.pi * 80 * t2), 0, None) + 0.5 * rng.standard_normal(t2.size)
    j_pk = np.array([np.argmax(np.where(cyc == k, pull, -np.inf)) for k in range(cyc.max())])
    v0, a = 100.0, 0.33 * G_MM_S2
    ts = np.arange(0, 0.04, 1 / 2000)
    tt = np.minimum(ts, v0 / a)
    fit = v0 * tt - 0.5 * a * tt**2
    return {
        "drag": pd.DataFrame({"time_s": t, "force_mN": drag}),
        "drag_peaks": pd.DataFrame({"time_s": t[i_pk], "force_mN": drag[i_pk]}),
        "self_pull": pd.DataFrame({"time_s": t2, "force_mN": pull}),
        "self_pull_peaks": pd.DataFrame({"time_s": t2[j_pk], "force_mN": pull[j_pk]}),
        "stopping": pd.DataFrame({"time_s": ts, "position_mm": fit + 0.02 * rng.standard_normal(ts.size), "fit_mm": fit}),
    }


def amplitude_table(seed: int = 7) -> pd.DataFrame:
    """Fig. 13: output amplitude of both claws, flat in frequency."""
    rng = np.random.default_rng(seed)
    return pd.concat([pd.DataFrame({"frequency_hz": FREQS_HZ, "claw": c,
                                    "amplitude_mm": 0.89 + 0.02 * rng.standard_normal(FREQS_HZ.size), "sd_mm": 0.03})
                      for c in ("claw_front", "claw_rear")], ignore_index=True)
