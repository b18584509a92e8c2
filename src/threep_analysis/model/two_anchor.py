"""User-facing simulation of the deterministic and stochastic two-anchor models.

Wraps the exact event-driven kernels of :mod:`threep_analysis.model.solver` with
:class:`~threep_analysis.model.params.TwoAnchorParams`: mean speed vs frequency,
reproducible stochastic draws, and sampled velocity traces (Fig. 10b, c).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from threep_analysis.model.params import TwoAnchorParams
from threep_analysis.model.solver import ANCHORED, PHASE_NAMES, mean_speed_batch, stroke_segments

SeedLike = int | list[int] | np.random.SeedSequence
"""Anything ``numpy.random.default_rng`` accepts as an explicit seed."""

DEFAULT_WARMUP_CYCLES: int = 50
"""Gait cycles discarded before averaging. From rest the stroke-start velocity converges
geometrically; any anchored stroke end resets it exactly (v = 0), and over 10-250 Hz
with the paper's parameters the deterministic orbit is periodic to machine precision
after < 30 strokes (tests check the result does not change with more warm-up)."""

DEFAULT_CYCLES_DETERMINISTIC: int = 20
DEFAULT_CYCLES_STOCHASTIC: int = 2000


def slip_flags(params: TwoAnchorParams, frequency_hz: np.ndarray | float, n_strokes: int,
               seed: SeedLike = 0) -> np.ndarray:
    """Boolean draws ``flags[..., j]``: does the propelling claw slip at stroke j?

    One uniform number per stroke from ``numpy.random.default_rng(seed)``, shared by all
    frequencies (common random numbers: a curve vs frequency is smooth and monotone in the
    slip probability), compared with ``params.slip(f)``. Shape ``(*f.shape, n_strokes)``.
    """
    if params.slip is None:
        raise ValueError("slip_flags needs a stochastic model (params.slip is None)")
    f = np.asarray(frequency_hz, dtype=float)
    p = np.asarray(params.slip(f), dtype=float)
    u = np.random.default_rng(seed).random(int(n_strokes))
    return u < p[..., None]


def mean_speed(
    params: TwoAnchorParams,
    frequency_hz: np.ndarray | float,
    *,
    n_cycles: int | None = None,
    n_warmup: int = DEFAULT_WARMUP_CYCLES,
    seed: SeedLike = 0,
    flags: np.ndarray | None = None,
) -> np.ndarray:
    """Steady-state mean body speed (mm/s) at each drive frequency (Hz).

    Starts from rest, discards ``n_warmup`` gait cycles and averages displacement over
    ``n_cycles`` (default 20 deterministic, 2000 stochastic). The stochastic model
    draws its slip sequence from ``seed`` unless ``flags`` is given.
    """
    f = np.asarray(frequency_hz, dtype=float)
    if n_cycles is None:
        n_cycles = DEFAULT_CYCLES_STOCHASTIC if params.stochastic else DEFAULT_CYCLES_DETERMINISTIC
    n_strokes = 2 * (n_warmup + n_cycles)
    if params.stochastic and flags is None:
        flags = slip_flags(params, f, n_strokes, seed)
    if not params.stochastic:
        flags = None
    return mean_speed_batch(params.amplitude_mm, params.a_plus_mm_s2, params.gamma, f,
                            beta=params.beta, slip_flags=flags, n_cycles=n_cycles,
                            n_warmup=n_warmup)


def velocity_trace(
    params: TwoAnchorParams,
    frequency_hz: float,
    n_cycles: int = 4,
    *,
    n_warmup: int = DEFAULT_WARMUP_CYCLES,
    samples_per_cycle: int = 400,
    seed: SeedLike = 0,
) -> pd.DataFrame:
    """Body velocity sampled over ``n_cycles`` gait cycles after ``n_warmup`` cycles.

    Columns: ``time_s`` (0 at the first kept cycle), ``cycle_phase`` (t f),
    ``speed_mm_s``, ``ref_speed_mm_s`` (no-slip reference A w |sin wt|),
    ``speed_norm`` and ``ref_speed_norm`` (divided by A w, as in Fig. 10c),
    ``phase`` (anchored / backward_slip / forward_glide), ``stroke`` (index from the start
    of the run), ``claw`` (1 or 2: the propelling claw) and ``claw_slipped`` (the
    stochastic draw for this stroke; always False for the deterministic model).
    Velocities are the exact closed-form solution evaluated on the grid.
    """
    f = float(frequency_hz)
    n_total = int(n_warmup) + int(n_cycles)
    flags = slip_flags(params, f, 2 * n_total, seed) if params.stochastic else None
    seg, _ = stroke_segments(params.amplitude_mm, params.a_plus_mm_s2, params.gamma, f, n_total,
                             beta=params.beta, slip_flags=flags)
    n = int(n_cycles) * int(samples_per_cycle) + 1
    theta = 2.0 * np.pi * (n_warmup + np.arange(n) / samples_per_cycle)  # global omega t
    stroke = np.minimum(np.floor(theta / np.pi).astype(np.int64), 2 * n_total - 1)
    local = theta - stroke * np.pi
    seg_start = seg[:, 0] * np.pi + seg[:, 1]
    k = np.clip(np.searchsorted(seg_start, theta, side="right") - 1, 0, len(seg) - 1)
    ph = seg[k, 3].astype(np.int64)
    u = np.where(ph == ANCHORED, np.sin(local), seg[k, 4] + np.nan_to_num(seg[k, 5]) * (local - seg[k, 1]))
    aw = params.amplitude_mm * 2.0 * np.pi * f
    ref = np.abs(np.sin(theta))
    slipped = (flags[stroke] if flags is not None else np.zeros(n, dtype=bool))
    return pd.DataFrame({
        "time_s": (theta / (2.0 * np.pi) - n_warmup) / f,
        "cycle_phase": theta / (2.0 * np.pi) - n_warmup,
        "speed_mm_s": aw * u,
        "ref_speed_mm_s": aw * ref,
        "speed_norm": u,
        "ref_speed_norm": ref,
        "phase": np.asarray(PHASE_NAMES, dtype=object)[ph],
        "stroke": stroke,
        "claw": np.where(stroke % 2 == 0, 1, 2),
        "claw_slipped": np.asarray(slipped, dtype=bool),
    })
