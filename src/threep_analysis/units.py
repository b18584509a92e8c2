"""Unit conventions and the only place where unit conversions live.

Internal quantities carry their unit in the name (``force_mN``, ``speed_mm_s``,
``frequency_hz``, ``mass_mg``). Lengths are millimetres, time seconds, force
millinewtons, mass milligrams. Note that 1 mg * 1 mm/s^2 = 1e-9 N = 1e-6 mN, so
``force_mN = mass_mg * accel_mm_s2 * MG_MM_S2_TO_MN``.
"""

from __future__ import annotations

G_MM_S2: float = 9806.65
"""Standard gravity in mm/s^2."""

UM_TO_MM: float = 1e-3
MM_TO_UM: float = 1e3
M_TO_MM: float = 1e3
CM_TO_MM: float = 10.0
"""Raw data declared in metres or centimetres (dataset.yaml ``units.length``; applied at
ingest by :mod:`threep_analysis.io.units`)."""
MG_MM_S2_TO_MN: float = 1e-6
"""Force in mN of 1 mg accelerated at 1 mm/s^2."""


def weight_mN(mass_mg: float) -> float:
    """Weight in mN of a mass in mg under standard gravity."""
    return mass_mg * G_MM_S2 * MG_MM_S2_TO_MN


def force_mN(mass_mg, accel_mm_s2):
    """Force in mN from mass in mg and acceleration in mm/s^2 (array-friendly)."""
    return mass_mg * accel_mm_s2 * MG_MM_S2_TO_MN


def accel_mm_s2(force_mN_, mass_mg):
    """Acceleration in mm/s^2 of a mass in mg pushed by a force in mN (array-friendly)."""
    return force_mN_ / (mass_mg * MG_MM_S2_TO_MN)
