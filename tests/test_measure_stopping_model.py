"""The stopping fit knows when its model does not apply (issue 22, item 8).

The model is a body sliding to rest under Coulomb friction (constant deceleration, then
rest, plus white tracking noise). A speaker moved back and forth was fitted as a stop
before, and two copies of its track differing by <= 5.9e-7 gave decelerations 0.718 and
2.878 mm/s^2: the direction of motion (last minus first sample) flipped with the noise and
the fit fell into different minima. Perturbation test: noise of 1e-6 of the track's span,
many seeds; a good stop's estimate moves within its standard error, a non-stop is refused
every time with the reason for its kind.
"""

from __future__ import annotations

import numpy as np
import pytest

from threep_analysis.measure.friction import (
    MIN_PHASE_SAMPLES,
    _stop_model,
    fit_stopping,
    position_noise_sd,
    stop_model_problem,
)

RATE_HZ = 1000.0
T = np.arange(120) / RATE_HZ  # 0.12 s
SEEDS = range(12)


def _stop(noise_mm: float = 0.0, seed: int = 0) -> np.ndarray:
    """Release at 0.02 s at 60 mm/s, 3200 mm/s^2 (mu- 0.33): rest from 0.039 s on."""
    x = _stop_model([10.0, 0.02 + 60.0 / 3200.0, 3200.0, 60.0], T)
    return x + np.random.default_rng(seed).normal(0.0, noise_mm, T.size)


NON_STOPS = {
    # name: (track, the start of the reason every seed must give)
    "speaker, back and forth": (2.0 * np.sin(2 * np.pi * 10.0 * T), "the body moves backwards"),
    "out and back once": (3.0 * np.sin(np.pi * T / T[-1]), "the body moves backwards"),
    "damped oscillation to rest": (3.0 * (1 - np.exp(-T / 0.02) * np.cos(2 * np.pi * 25 * T)),
                                   "the body moves backwards"),
    "constant speed": (50.0 * T, "no rest phase"),
    "accelerating": (1500.0 * T**2, "residual sd"),
    "smooth approach to rest": (3.0 * (1 - (1 + T / 0.01) * np.exp(-T / 0.01)),
                                "residual sd"),
    "stop, then moves on": (np.where(T < 0.08, _stop(), _stop()[-1] + 40.0 * (T - 0.08)),
                            "residual sd"),
    "stop, a nudge, rest again": (_stop() + np.clip(50.0 * (T - 0.06), 0.0, 1.0),
                                  "residual sd"),
    "at rest throughout": (np.full(T.size, 4.0), "net displacement"),
}


def _perturbed(x: np.ndarray, seed: int) -> np.ndarray:
    span = float(np.ptp(x)) or 1.0
    return x + np.random.default_rng(1000 + seed).normal(0.0, 1e-6 * span, x.size)


@pytest.mark.parametrize("noise_mm", [0.0, 0.01])
def test_a_good_stop_is_accepted_and_its_estimate_moves_within_its_standard_error(noise_mm):
    x = _stop(noise_mm, seed=3)
    base = fit_stopping(T, x)
    assert stop_model_problem(T, x, base) is None
    assert base.decel_mm_s2 == pytest.approx(3200.0, rel=0.05)
    assert 0 < base.se_decel_mm_s2 < 0.05 * base.decel_mm_s2
    moves = []
    for seed in SEEDS:
        xp = _perturbed(x, seed)
        r = fit_stopping(T, xp)
        assert stop_model_problem(T, xp, r) is None
        moves.append(abs(r.decel_mm_s2 - base.decel_mm_s2) / base.se_decel_mm_s2)
    assert max(moves) < 1.0, moves


def test_a_noise_free_stop_has_a_finite_standard_error():
    """Without noise the residuals are ~0: the s.e. comes from the position resolution
    (1e-5 of the span), not from rounding error (it was ~1e-9 mm/s^2 before)."""
    r = fit_stopping(T, _stop())
    assert r.decel_mm_s2 == pytest.approx(3200.0, rel=1e-4)
    assert 1e-3 < r.se_decel_mm_s2 < 10.0


@pytest.mark.parametrize("name", list(NON_STOPS))
def test_a_track_that_is_not_a_stop_is_refused_every_time(name):
    x, reason = NON_STOPS[name]
    for seed in SEEDS:
        xp = _perturbed(x, seed)
        problem = stop_model_problem(T, xp, fit_stopping(T, xp))
        assert problem is not None and problem.startswith(f"not a stop: {reason}"), \
            (seed, problem)


def test_two_copies_of_a_speaker_track_are_both_refused_for_the_same_reason():
    """The reported case: copies differing by <= 5.9e-7 (one rounded to 6 decimals)."""
    x = 0.8 * np.sin(2 * np.pi * 7.0 * T) + 0.3 * np.sin(2 * np.pi * 3.0 * T)
    y = np.round(x, 6)
    assert 0 < np.max(np.abs(x - y)) <= 5.9e-7
    px, py = (stop_model_problem(T, v, fit_stopping(T, v)) for v in (x, y))
    assert px is not None and py is not None
    assert px.split(" by ")[0] == py.split(" by ")[0] == \
        "not a stop: the body moves backwards"


def test_the_rest_and_deceleration_phases_need_three_samples():
    assert MIN_PHASE_SAMPLES == 3
    x = _stop(0.01, seed=4)
    cut = int(np.searchsorted(T, 0.02 + 60.0 / 3200.0)) + 2  # 2 samples after the stop
    r = fit_stopping(T[:cut], x[:cut])
    assert stop_model_problem(T[:cut], x[:cut], r) == (
        "not a stop: no rest phase (2 sample(s) after the fitted stop, needs >= 3): the "
        "body is still moving at the end of the recording")


def test_noise_estimate_ignores_a_constant_curvature():
    x = 0.5 * 3000.0 * T**2 + np.random.default_rng(0).normal(0.0, 0.02, T.size)
    assert position_noise_sd(x) == pytest.approx(0.02, rel=0.2)
    assert position_noise_sd(0.5 * 3000.0 * T**2) == pytest.approx(0.0, abs=1e-9)
