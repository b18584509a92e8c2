"""Parameter objects of the two-anchor push-pull models (section 4 of the paper).

All forces are expressed per unit mass, i.e. as accelerations in mm/s^2 (the paper
simulates with m = 1). ``TwoAnchorParams`` holds the deterministic model (eqs. 4-16);
setting ``slip`` turns it into the stochastic model (eqs. 17-19).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

PAPER_AMPLITUDE_MM: float = 0.89
"""Claw oscillation amplitude A used in the paper's simulations (mm)."""

PAPER_FORCE_SCALE_HZ: float = 150.0
"""The paper sets F+max / m = A (2 pi f_c)^2 with f_c = 150 Hz."""

PAPER_CLAW_FIT: dict[str, Any] = {
    "p_forward": 0.559,
    "p_stick": {"a": 0.388, "b_per_hz": 0.015, "c": 0.024},
    "p_backward": {"a": 0.388, "b_per_hz": 0.015, "c": 0.417},
}
"""Claw-state probability fits of Fig. 9(b) as printed in the paper."""


def a_plus_from_force_scale(force_scale_hz: float, amplitude_mm: float = PAPER_AMPLITUDE_MM) -> float:
    """Maximum propulsive acceleration F+max/m = A (2 pi f_c)^2 in mm/s^2.

    ``force_scale_hz`` is f_c (the paper uses 150 Hz) and ``amplitude_mm`` the A of that
    definition. The result is a property of the claws, not of the drive: it does not
    change with the drive frequency or the drive amplitude once computed.
    """
    return float(amplitude_mm) * (2.0 * math.pi * float(force_scale_hz)) ** 2


@dataclass(frozen=True)
class ClawSlipModel:
    """Probability that the propelling claw slips backward at a propulsion stroke.

    The claw-state fits of Fig. 9(b) describe the fraction of a *whole period* spent in
    each state: ``P_forward`` (constant; the claw is being reset or the body glides),
    ``P_stick(f) = a exp(-b f) + c`` and ``P_backward(f)``. Forward slip is not a
    propulsion-stroke outcome, so the per-stroke slip probability is the conditional

        p_slip(f) = P_backward(f) / (P_stick(f) + P_backward(f)).

    When ``backward`` is not given, ``P_backward = 1 - P_forward - P_stick`` (the three
    fits sum to one, as in the paper). Result is clipped to [0, 1].
    """

    p_forward: float = 0.559
    stick_a: float = 0.388
    stick_b_per_hz: float = 0.015
    stick_c: float = 0.024
    backward: tuple[float, float, float] | None = None
    """Optional (a, b_per_hz, c) of P_backward = -a exp(-b f) + c."""

    @classmethod
    def from_claw_fit(cls, claw_fit: Mapping[str, Any]) -> ClawSlipModel:
        """Build from ``{"p_forward": float, "p_stick": {"a","b_per_hz","c"}}``.

        An optional ``"p_backward": {"a","b_per_hz","c"}`` entry is used for P_backward
        instead of ``1 - P_forward - P_stick``. Raises ``ValueError`` on missing keys.
        """
        try:
            ps = claw_fit["p_stick"]
            model = cls(
                p_forward=float(claw_fit["p_forward"]),
                stick_a=float(ps["a"]),
                stick_b_per_hz=float(ps["b_per_hz"]),
                stick_c=float(ps["c"]),
            )
            pb = claw_fit.get("p_backward")
            if pb is not None:
                model = replace(model, backward=(float(pb["a"]), float(pb["b_per_hz"]), float(pb["c"])))
        except (KeyError, TypeError) as exc:
            raise ValueError(
                "claw_fit must be {'p_forward': float, 'p_stick': {'a', 'b_per_hz', 'c'}}"
                f" (optional 'p_backward'); got {dict(claw_fit)!r}"
            ) from exc
        return model

    def p_stick(self, frequency_hz: np.ndarray | float) -> np.ndarray:
        """P_stick(f) = a exp(-b f) + c (fraction of a period), f in Hz."""
        f = np.asarray(frequency_hz, dtype=float)
        return self.stick_a * np.exp(-self.stick_b_per_hz * f) + self.stick_c

    def p_backward(self, frequency_hz: np.ndarray | float) -> np.ndarray:
        """P_backward(f) (fraction of a period), f in Hz."""
        f = np.asarray(frequency_hz, dtype=float)
        if self.backward is None:
            return 1.0 - self.p_forward - self.p_stick(f)
        a, b, c = self.backward
        return -a * np.exp(-b * f) + c

    def __call__(self, frequency_hz: np.ndarray | float) -> np.ndarray:
        """Per-stroke backward-slip probability p_slip(f) in [0, 1], f in Hz."""
        ps = np.clip(self.p_stick(frequency_hz), 0.0, None)
        pb = np.clip(self.p_backward(frequency_hz), 0.0, None)
        tot = ps + pb
        with np.errstate(invalid="ignore", divide="ignore"):
            p = np.where(tot > 0.0, pb / np.where(tot > 0.0, tot, 1.0), 0.0)
        return np.clip(p, 0.0, 1.0)


SlipProbability = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TwoAnchorParams:
    """Parameters of the two-anchor model, forces per unit mass (mm/s^2).

    - ``amplitude_mm``: claw amplitude A of l1 = A cos(wt), l2 = -A cos(wt) (eqs. 4-5).
    - ``a_plus_mm_s2``: F+max/m, the largest total forward force of eq. 13 (sticking
      claw). Default A_paper (2 pi 150 Hz)^2 = 7.905e5 mm/s^2.
    - ``gamma``: |F-max| / |F+max| (eq. 15); the braking bound is -gamma * a_plus.
    - ``beta``: F+max,low / F+max,high (eq. 19), used only by the stochastic model.
    - ``slip``: ``None`` for the deterministic model; otherwise a callable
      ``p_slip(frequency_hz) -> probability`` (e.g. :class:`ClawSlipModel`) giving the
      chance that the propelling claw slips at a stroke, which then has
      F+max,low = beta * F+max,high.
    """

    amplitude_mm: float = PAPER_AMPLITUDE_MM
    a_plus_mm_s2: float = field(default_factory=lambda: a_plus_from_force_scale(PAPER_FORCE_SCALE_HZ))
    gamma: float = 1.0
    beta: float = 1.0
    slip: SlipProbability | None = None

    def __post_init__(self) -> None:
        if not (self.amplitude_mm > 0 and math.isfinite(self.amplitude_mm)):
            raise ValueError(f"amplitude_mm must be > 0, got {self.amplitude_mm}")
        if not (self.a_plus_mm_s2 >= 0 and math.isfinite(self.a_plus_mm_s2)):
            raise ValueError(f"a_plus_mm_s2 must be >= 0, got {self.a_plus_mm_s2}")
        if not (self.gamma >= 0 and math.isfinite(self.gamma)):
            raise ValueError(f"gamma must be >= 0, got {self.gamma}")
        if not (self.beta >= 0 and math.isfinite(self.beta)):
            raise ValueError(f"beta must be >= 0, got {self.beta}")

    @property
    def stochastic(self) -> bool:
        """True when a slip probability is set (stochastic model, eqs. 17-19)."""
        return self.slip is not None

    @property
    def a_minus_mm_s2(self) -> float:
        """F-max/m = -gamma * a_plus (mm/s^2, <= 0)."""
        return -self.gamma * self.a_plus_mm_s2

    def with_(self, **changes: Any) -> TwoAnchorParams:
        """Copy with fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)

    @classmethod
    def paper(cls, model: str = "deterministic", gamma: float = 1.0, beta: float = 0.3) -> TwoAnchorParams:
        """The paper's parameters (A = 0.89 mm, f_c = 150 Hz) for ``deterministic`` or
        ``stochastic`` (with the Fig. 9 claw fit)."""
        if model == "deterministic":
            return cls(gamma=gamma, beta=1.0)
        if model == "stochastic":
            return cls(gamma=gamma, beta=beta, slip=ClawSlipModel.from_claw_fit(PAPER_CLAW_FIT))
        raise ValueError(f"model must be 'deterministic' or 'stochastic', got {model!r}")
