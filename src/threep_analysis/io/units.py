"""Length units of raw data: the one place they are applied (to mm, at ingest) and checked.

A dataset declares ``units.length`` (``m``, ``cm`` or ``mm``) in dataset.yaml. It is the
unit of the 3-D coordinates in the data: ``xyzpts`` files and the lab frame of the DLT
calibration (coefficients made with a wand in metres reconstruct points in metres).
Every coordinate a reader returns is converted to mm here, once, at ingest
(:func:`to_mm`); quantities whose name carries a unit (``robot.body_length_mm``,
``instruments.bench_camera.mm_per_px``, a force file's ``stage_mm``) are in that unit
and never converted.

Plausibility (:func:`unit_mismatch`): a length measured in the tracks is compared with a
typical value derived from the robot's declared size (or, for a slide to rest, from
gravity). The accepted window is the typical value times or divided by
:data:`PLAUSIBLE_FACTOR` = sqrt(10): it spans a factor 10, so a measurement in the wrong
unit (a factor 10, 100 or 1000 from its true value, which lies in the window) always
leaves it, and the unit that brings it back inside is named.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from threep_analysis.units import CM_TO_MM, M_TO_MM

MM_PER_UNIT: dict[str, float] = {"m": M_TO_MM, "cm": CM_TO_MM, "mm": 1.0}
"""Accepted values of ``units.length`` and how many mm one of them is."""
UNIT_NAMES: dict[str, str] = {"m": "metres", "cm": "centimetres", "mm": "millimetres"}
DEFAULT_UNIT = "mm"
PLAUSIBLE_FACTOR = math.sqrt(10.0)
"""A measured length within this factor of its typical value is plausible (the window
spans a factor 10: a factor-10 unit error always leaves it)."""
TYPICAL_CLAW_DISTANCE_BL = 0.5
"""Body-to-claw distance of a crawler, in body lengths: the claw pairs sit near the front
and rear ends of the body, the body marker near its middle (accepted 0.16-1.6)."""
TYPICAL_SLIDING_FRICTION = math.sqrt(0.1 * 1.0)
"""Typical sliding friction coefficient of a small robot on a lab surface: the geometric
middle of dry friction 0.1-1 (accepted 0.1-1)."""
TYPICAL_STROKE_RATIO = 1.0
"""A sweep output's stroke, in units of the stroke eq. 3 predicts for the declared link
length, initial angle and input amplitude (accepted 0.32-3.2: the paper's effective
length 0.6 L and a resonance of a few x stay inside)."""


def length_unit(meta: Any) -> str:
    """``units.length`` of a parsed dataset.yaml; ``mm`` when absent or not accepted (the
    schema check reports a bad value)."""
    units = meta.get("units") if isinstance(meta, dict) else None
    unit = units.get("length") if isinstance(units, dict) else None
    return unit if isinstance(unit, str) and unit in MM_PER_UNIT else DEFAULT_UNIT


def to_mm(values: np.ndarray, unit: str) -> np.ndarray:
    """Coordinates in ``unit`` (one of :data:`MM_PER_UNIT`) as mm (a new array for m and
    cm; the same values for mm)."""
    scale = MM_PER_UNIT[unit]
    a = np.asarray(values, dtype=float)
    return a if scale == 1.0 else a * scale


def points_to_mm(points: dict[str, np.ndarray], unit: str) -> dict[str, np.ndarray]:
    """:func:`to_mm` for every point of a reader's ``{name: (n, 3)}`` result."""
    return {k: to_mm(v, unit) for k, v in points.items()}


def likely_unit(ratio: float, unit: str, lo: float, hi: float) -> str | None:
    """The accepted unit (other than ``unit``) under which a quantity measured as
    ``ratio`` x its reference in ``unit`` falls inside ``[lo, hi]``; None if none does."""
    for u, mm in MM_PER_UNIT.items():
        if u != unit and lo <= ratio * mm / MM_PER_UNIT[unit] <= hi:
            return u
    return None


def unit_mismatch(what: str, value: float, unit: str, value_unit: str, ratio: float,
                  ratio_name: str, typical: float, source: str = "the tracks") -> str | None:
    """A problem message when ``ratio`` (the measured ``what``, ``value`` in
    ``value_unit`` of the declared ``unit``, divided by its reference) is more than
    :data:`PLAUSIBLE_FACTOR` from ``typical``; None when plausible.

    The message names the unit that would make it plausible, e.g. ``body-to-claw
    distance 0.00267 (m in the declared unit mm) is 0.00015 body lengths (plausible
    0.16-1.6): the tracks look like metres; set units.length: m``."""
    lo, hi = typical / PLAUSIBLE_FACTOR, typical * PLAUSIBLE_FACTOR
    if not math.isfinite(ratio) or lo <= ratio <= hi:
        return None
    head = (f"{what} {value:.3g} {value_unit} in the declared unit {unit} is {ratio:.2g} "
            f"{ratio_name} (plausible {lo:.2g}-{hi:.2g})")
    guess = likely_unit(ratio, unit, lo, hi)
    if guess is not None:
        return f"{head}: {source} look like {UNIT_NAMES[guess]}; set units.length: {guess}"
    return (f"{head}, and no accepted unit ({', '.join(MM_PER_UNIT)}) makes it plausible: "
            f"check {source}, the calibration and the robot section of dataset.yaml")


REST_DRIFT_FRACTION = 0.02
"""A slide is at rest at the end when the last quarter of its frames drifts less than
this fraction of the slide length (else it is not a slide to rest: not checked)."""
MIN_SLIDE_NOISE_RATIO = 20.0
"""The slide length must exceed this many times the position noise at rest to be timed."""


SPEED_NOISE_FRACTION = 0.03
"""Speeds are differenced over enough frames that position noise makes at most this
fraction of the initial speed."""


def slide_deceleration_mm_s2(xyz_mm: np.ndarray, rate_hz: float) -> float | None:
    """Deceleration (mm/s^2) of a body sliding to rest, or None when the track is not a
    measurable slide to rest (too few frames, still moving at the end, a slide within the
    noise, a deceleration too short for the frames that resolve it).

    Model-light, and indifferent to a cruise before the release (as the stopping fit
    is): positions along the net displacement (first tracked frame to the rest
    position, the median of the last quarter) are differenced over ``L`` frames (``L``
    set by the noise at rest, :data:`SPEED_NOISE_FRACTION`); after the speed last
    exceeds 0.9 of its largest value ``v0``, it falls through 0.8 and 0.2 ``v0``, and
    ``a`` is minus the slope of the speeds between those times (a window's mean speed is
    the speed at its middle while the deceleration is constant; with fewer than 3
    speeds in between, ``0.6 v0`` over the time between the crossings)."""
    xyz = np.asarray(xyz_mm, dtype=float)
    idx = np.flatnonzero(np.isfinite(xyz).all(axis=1))
    if idx.size < 8 or not rate_hz > 0:
        return None
    p = xyz[idx]
    t = idx / rate_hz
    q = max(idx.size // 4, 2)
    rest = np.median(p[-q:], axis=0)
    d = rest - p[0]
    dist = float(np.linalg.norm(d))
    if not dist > 0:
        return None
    s = (p - p[0]) @ (d / dist)
    half = q // 2
    drift = abs(float(np.median(s[-q:-q + half]) - np.median(s[-half:])))
    noise = 1.4826 * float(np.median(np.abs(s[-q:] - np.median(s[-q:]))))
    if drift > REST_DRIFT_FRACTION * dist or dist < MIN_SLIDE_NOISE_RATIO * noise:
        return None

    def speeds(lag: int) -> tuple[np.ndarray, np.ndarray]:
        return (s[lag:] - s[:-lag]) / (t[lag:] - t[:-lag]), 0.5 * (t[lag:] + t[:-lag])

    v, _ = speeds(1)
    v0 = float(v.max())
    if not v0 > 0:
        return None
    lag = max(1, math.ceil(math.sqrt(2.0) * noise / (SPEED_NOISE_FRACTION * v0) * rate_hz))
    if lag >= idx.size // 2:
        return None
    v, tc = speeds(lag)
    v0 = float(v.max())
    start = int(np.flatnonzero(v >= 0.9 * v0)[-1])

    def crossing(level: float, after: int) -> tuple[float, int] | None:
        below = np.flatnonzero(v[after:] <= level)
        if below.size == 0:
            return None
        j = after + int(below[0])
        if j == 0:
            return None
        f = (v[j - 1] - level) / (v[j - 1] - v[j])
        return float(tc[j - 1] + f * (tc[j] - tc[j - 1])), j

    hi = crossing(0.8 * v0, start)
    lo = crossing(0.2 * v0, hi[1]) if hi is not None else None
    if hi is None or lo is None or not lo[0] > hi[0]:
        return None
    a = 0.6 * v0 / (lo[0] - hi[0])
    inside = (tc >= hi[0]) & (tc <= lo[0])
    if np.count_nonzero(inside) >= 3:  # the slope of the speeds in between, if sampled
        a = -float(np.polyfit(tc[inside], v[inside], 1)[0])
    if not a > 0 or lag / rate_hz > 0.4 * v0 / a:  # the window reaches the kinks
        return None
    return a


MIN_STROKE_NOISE_RATIO = 5.0
"""A point whose stroke is below this many frame-to-frame noise sds does not move (a
still point's 2.5-97.5 percentile range is 3.9 sd): its stroke is not compared."""


def stroke_mm(xyz_mm: np.ndarray) -> float | None:
    """Full stroke of a point oscillating along one line: the 2.5-97.5 percentile range
    of its positions along their principal axis (in the input's unit); None with fewer
    than 8 frames or when it does not move beyond its noise (:data:`MIN_STROKE_NOISE_RATIO`
    x the sd from second differences, ``1.4826 MAD / sqrt(6)``): a drive that was off is
    the analysis' to report, not a unit error."""
    xyz = np.asarray(xyz_mm, dtype=float)
    p = xyz[np.isfinite(xyz).all(axis=1)]
    if p.shape[0] < 8:
        return None
    c = p - p.mean(axis=0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    s = c @ axis
    stroke = float(np.percentile(s, 97.5) - np.percentile(s, 2.5))
    d2 = np.diff(s, 2)
    noise = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0)
    if not stroke > MIN_STROKE_NOISE_RATIO * noise:
        return None
    return stroke


def scale_mismatch(what: str, value_mm: float, ratio: float, ratio_name: str,
                   typical: float, key: str) -> str | None:
    """Like :func:`unit_mismatch` for lengths scaled from pixels by a declared mm/px
    ``key``: the message says by which power of ten ``key`` looks off."""
    lo, hi = typical / PLAUSIBLE_FACTOR, typical * PLAUSIBLE_FACTOR
    if not math.isfinite(ratio) or not ratio > 0 or lo <= ratio <= hi:
        return None
    k = 10.0 ** round(math.log10(typical / ratio))
    off = f"{k:g}x too small" if k > 1 else f"{1 / k:g}x too large"
    return (f"{what} {value_mm:.3g} mm (pixels x {key}) is {ratio:.2g} {ratio_name} "
            f"(plausible {lo:.2g}-{hi:.2g}): {key} looks {off}")
