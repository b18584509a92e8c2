"""Transmission kinematics of the 3P robot (eqs. 1-3, Fig. 4).

One quarter of the symmetric parallelogram: a link of length L at initial angle alpha0;
an input displacement Li (horizontal, positive towards the transmission centre) moves
the output point by Lo (fore-aft):

    L cos(alpha0) - Li = L cos(alpha)                       (1)
    L sin(alpha0) + Lo = L sin(alpha)                       (2)
    Lo = sqrt(L^2 sin^2(alpha0) + 2 L Li cos(alpha0) - Li^2) - L sin(alpha0)   (3)

Eq. 3 keeps the positive root; it is defined for Li in [L (cos a0 - 1), L (cos a0 + 1)]
(NaN outside). The bench fit of the paper replaces L by an effective length 0.6 L.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

LINK_LENGTH_MM: float = 5.0
"""Design link length L (appendix A.1)."""
ALPHA0_DEG: float = 10.0
"""Design initial link angle."""
INPUT_AMPLITUDE_MM: float = 0.25
"""Typical maximum actuator displacement (250 um)."""
EFFECTIVE_LENGTH_RATIO: float = 0.6
"""L_eff / L from the paper's bench fit."""


def output_displacement_mm(
    input_mm: np.ndarray | float,
    link_length_mm: np.ndarray | float = LINK_LENGTH_MM,
    alpha0_deg: np.ndarray | float = ALPHA0_DEG,
) -> np.ndarray:
    """Eq. 3: output displacement Lo (mm) for input displacement Li (mm).

    Broadcasts over all arguments. ``input_mm`` positive towards the transmission centre,
    ``link_length_mm`` L (pass 0.6 L for the effective length), ``alpha0_deg`` the
    initial link angle in degrees. NaN where the linkage cannot reach the input.
    """
    li = np.asarray(input_mm, dtype=float)
    L = np.asarray(link_length_mm, dtype=float)
    a0 = np.deg2rad(np.asarray(alpha0_deg, dtype=float))
    s, c = np.sin(a0), np.cos(a0)
    arg = L**2 * s**2 + 2.0 * L * li * c - li**2
    with np.errstate(invalid="ignore"):
        return np.where(arg >= 0.0, np.sqrt(np.maximum(arg, 0.0)) - L * s, np.nan)


def link_angle_deg(
    input_mm: np.ndarray | float,
    link_length_mm: np.ndarray | float = LINK_LENGTH_MM,
    alpha0_deg: np.ndarray | float = ALPHA0_DEG,
) -> np.ndarray:
    """Link angle alpha (degrees) from eq. 1, alpha = arccos(cos a0 - Li / L); NaN where
    unreachable. Takes the branch alpha in [0, 180] that is continuous with alpha0."""
    li = np.asarray(input_mm, dtype=float)
    L = np.asarray(link_length_mm, dtype=float)
    c = np.cos(np.deg2rad(np.asarray(alpha0_deg, dtype=float))) - li / L
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(c) <= 1.0, np.rad2deg(np.arccos(np.clip(c, -1.0, 1.0))), np.nan)


def output_stroke_mm(
    input_max_mm: np.ndarray | float,
    link_length_mm: np.ndarray | float = LINK_LENGTH_MM,
    alpha0_deg: np.ndarray | float = ALPHA0_DEG,
) -> np.ndarray:
    """Output travel Lo(Li_max) - Lo(0) = Lo(Li_max) (mm) when the input moves from the
    rest configuration (alpha0) to ``input_max_mm`` — the quantity of Fig. 4 (right)."""
    return output_displacement_mm(input_max_mm, link_length_mm, alpha0_deg)


def output_amplitude_ratio(
    amplitude_fraction: float,
    effective_length_ratio: float = EFFECTIVE_LENGTH_RATIO,
    link_length_mm: float = LINK_LENGTH_MM,
    alpha0_deg: float = ALPHA0_DEG,
    input_amplitude_mm: float = INPUT_AMPLITUDE_MM,
) -> float:
    """Output amplitude at a reduced drive divided by the output amplitude at full drive.

    Assumption (documented in docs/model.md): the actuator drives the transmission from
    its rest configuration alpha0 inward, Li in [0, f * Li_full] with f =
    ``amplitude_fraction`` and Li_full = ``input_amplitude_mm`` (the geometry of Fig. 4;
    an input symmetric about alpha0 = 10 deg is out of the linkage's reach for
    Li < -L_eff (1 - cos a0) = -46 um at L_eff = 3 mm). The output amplitude is then
    proportional to Lo(Li_max) (eq. 3 with L_eff = ``effective_length_ratio`` * L), so
    ratio = Lo(f Li_full) / Lo(Li_full). Because eq. 3 is concave in Li, the ratio at
    f = 0.5 is slightly above 0.5.
    """
    L_eff = float(effective_length_ratio) * float(link_length_mm)
    full = output_displacement_mm(input_amplitude_mm, L_eff, alpha0_deg)
    part = output_displacement_mm(float(amplitude_fraction) * input_amplitude_mm, L_eff, alpha0_deg)
    ratio = float(part / full)
    if not np.isfinite(ratio):
        raise ValueError(
            f"transmission cannot reach input {input_amplitude_mm} mm with L_eff = {L_eff} mm"
        )
    return ratio


def fig4_curves(
    alpha0_deg: tuple[float, ...] = (10.0, 20.0, 30.0, 40.0, 50.0),
    link_length_mm: float = LINK_LENGTH_MM,
    input_max_mm: float = INPUT_AMPLITUDE_MM,
    n_points: int = 101,
) -> pd.DataFrame:
    """Fig. 4 (left): Lo vs Li for each alpha0. Columns ``alpha0_deg, input_mm,
    output_mm`` (tidy), Li from 0 to ``input_max_mm``."""
    li = np.linspace(0.0, input_max_mm, int(n_points))
    a0 = np.asarray(alpha0_deg, dtype=float)
    lo = output_displacement_mm(li[None, :], link_length_mm, a0[:, None])
    return pd.DataFrame({
        "alpha0_deg": np.repeat(a0, li.size),
        "input_mm": np.tile(li, a0.size),
        "output_mm": lo.ravel(),
    })


def fig4_max_output(
    alpha0_deg: np.ndarray | None = None,
    link_length_mm: float = LINK_LENGTH_MM,
    input_max_mm: float = INPUT_AMPLITUDE_MM,
) -> pd.DataFrame:
    """Fig. 4 (right): maximum output displacement for Li = ``input_max_mm`` vs alpha0.
    Columns ``alpha0_deg, max_output_mm``; default alpha0 from 1 to 60 degrees."""
    a0 = np.linspace(1.0, 60.0, 119) if alpha0_deg is None else np.asarray(alpha0_deg, float)
    return pd.DataFrame({
        "alpha0_deg": a0,
        "max_output_mm": output_stroke_mm(input_max_mm, link_length_mm, a0),
    })
