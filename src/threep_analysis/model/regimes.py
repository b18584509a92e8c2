"""Shape of a speed-frequency curve: linear-plateau-linear or not.

Uses the two-breakpoint continuous piecewise-linear fit of
:func:`threep_analysis.measure.stats.fit_two_breakpoints` (the same estimator the
measured data go through) and calls the curve linear-plateau-linear when both outer
segments rise and the middle one is nearly flat.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from threep_analysis.measure.stats import fit_two_breakpoints

PLATEAU_SLOPE_FRACTION: float = 0.2
"""A middle segment counts as a plateau when |s2| < 0.2 min(s1, s3)."""


@dataclass(frozen=True)
class CurveShape:
    """Two-breakpoint summary of speed vs frequency.

    ``f1_hz``, ``f2_hz`` breakpoints; ``slopes_mm_s_per_hz`` (s1, s2, s3); ``rss``
    (mm/s)^2; ``linear_plateau_linear`` the classification.
    """

    f1_hz: float
    f2_hz: float
    slopes_mm_s_per_hz: tuple[float, float, float]
    rss: float
    linear_plateau_linear: bool


def curve_shape(frequency_hz: np.ndarray, speed_mm_s: np.ndarray,
                plateau_fraction: float = PLATEAU_SLOPE_FRACTION) -> CurveShape:
    """Fit two breakpoints and classify: linear-plateau-linear iff s1 > 0, s3 > 0 and
    |s2| < ``plateau_fraction`` * min(s1, s3). Frequencies in Hz, speeds in mm/s."""
    fit = fit_two_breakpoints(np.asarray(frequency_hz, float), np.asarray(speed_mm_s, float))
    s1, s2, s3 = (float(s) for s in fit.slopes)
    lpl = bool(s1 > 0 and s3 > 0 and abs(s2) < plateau_fraction * min(s1, s3))
    return CurveShape(float(fit.f1_hz), float(fit.f2_hz), (s1, s2, s3), float(fit.rss), lpl)
