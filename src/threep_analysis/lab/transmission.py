"""Transmission kinematics of the virtual lab: the four-bar of eqs. 1-3 with flexure
compliance and (optionally) actuator low-pass roll-off.

The actuator is driven with a bias (paper section 2.2), so its tip swings +-250 um about
mid-stroke: the four-bar input runs from the rest position,
``Li(t) = a_eff Li_max (1 - cos(w t - phase)) / 2`` in ``[0, a_eff Li_max]`` with
``Li_max = input_swing_um`` = 500 um (eq. 3 has no real root for inputs much below zero
with alpha0 = 10 deg). The output is eq. 3 evaluated with the effective link length
``L_eff`` (flexure compliance), an asymmetric periodic function of time. The claw pins
move ``foot_lever_gain`` times this output (folded feet; see ``dynamics``).
"""

from __future__ import annotations

import numpy as np


def output_mm(li_mm, length_mm: float, alpha0_deg: float):
    """Eq. 3: output displacement (mm) of the four-bar for input ``li_mm`` (mm)."""
    a0 = np.deg2rad(alpha0_deg)
    s0, c0 = np.sin(a0), np.cos(a0)
    q = length_mm**2 * s0**2 + 2 * length_mm * np.asarray(li_mm) * c0 - np.asarray(li_mm) ** 2
    return np.sqrt(np.maximum(q, 0.0)) - length_mm * s0


def effective_length_mm(p: dict, strength: float) -> float:
    """Effective link length (mm) under flexure compliance of the given strength."""
    return p["link_length_mm"] * max(1.0 - p["compliance_length_loss"] * strength, 0.05)


def rolloff_gain(frequency_hz, p: dict, strength: float) -> tuple[np.ndarray, np.ndarray]:
    """Actuator second-order low-pass: ``(|H|, phase_rad)`` at ``frequency_hz``.

    Strength 0 gives ``(1, 0)``; strength s puts the corner at ``rolloff_corner_hz / s``.
    """
    f = np.asarray(frequency_hz, dtype=float)
    if strength <= 0:
        return np.ones_like(f), np.zeros_like(f)
    r = f / (p["rolloff_corner_hz"] / strength)
    z = p["rolloff_damping_ratio"]
    den = (1 - r**2) + 2j * z * r
    h = 1.0 / den
    return np.abs(h), -np.angle(h)


def input_mm(t_s, frequency_hz: float, amplitude: float, p: dict, rolloff: float):
    """Actuator tip input ``Li(t)`` (mm) for drive ``amplitude`` (fraction of full)."""
    g, ph = rolloff_gain(frequency_hz, p, rolloff)
    li_max = amplitude * float(g) * p["input_swing_um"] * 1e-3
    w = 2 * np.pi * frequency_hz
    return li_max * (1 - np.cos(w * np.asarray(t_s) - float(ph))) / 2


def output_amplitude_mm(frequency_hz: float, amplitude: float, p: dict, effects: dict) -> float:
    """Half peak-to-peak output amplitude (mm) at a drive frequency (noise-free)."""
    g, _ = rolloff_gain(frequency_hz, p, effects["amplitude_rolloff"])
    li_max = amplitude * float(g) * p["input_swing_um"] * 1e-3
    lo = output_mm(li_max, effective_length_mm(p, effects["transmission_compliance"]),
                   p["alpha0_deg"])
    return float(lo) / 2.0
