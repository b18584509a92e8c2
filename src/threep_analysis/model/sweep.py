"""Mean speed vs drive frequency for the two-anchor models (``threep model sweep``).

``sweep`` is the function the CLI calls; ``parse_freqs`` parses its ``--freqs`` value.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from threep_analysis.model.params import (
    PAPER_AMPLITUDE_MM,
    PAPER_CLAW_FIT,
    PAPER_FORCE_SCALE_HZ,
    ClawSlipModel,
    TwoAnchorParams,
    a_plus_from_force_scale,
)
from threep_analysis.model.two_anchor import DEFAULT_WARMUP_CYCLES, mean_speed

MODELS: tuple[str, str] = ("deterministic", "stochastic")


PARSE_MAX_FREQUENCIES = 10**6
"""Most frequencies :func:`parse_freqs` builds (the CLI's own limit is lower): a range like
``1:1000:1e-9`` is refused before any array is made."""


def parse_freqs(spec: str, max_count: int = PARSE_MAX_FREQUENCIES) -> np.ndarray:
    """Frequencies (Hz) from ``"start:stop:step"`` (inclusive stop), ``"start:stop"``
    (step 10 Hz), a comma list ``"10,50,250"`` or one number. Raises ``ValueError`` whose
    message starts with the offending text (the CLI names the option) for anything else:
    an empty item (``10,,20``, ``10,``), non-finite or non-positive frequencies or steps,
    or more than ``max_count`` frequencies."""
    text = str(spec).strip()
    form = ("expected 'start:stop:step' (inclusive stop, step > 0), 'a,b,c' or a number")
    if ":" in text:
        try:
            parts = [float(p) for p in text.split(":")]
        except ValueError:
            raise ValueError(f"{spec!r}: {form}") from None
        if len(parts) == 2:
            parts.append(10.0)
        if len(parts) != 3 or not all(np.isfinite(parts)):
            raise ValueError(f"{spec!r}: {form}; every part a finite number")
        start, stop, step = parts
        if step <= 0 or stop < start:
            raise ValueError(f"{spec!r}: {form}")
        count = np.floor((stop - start) / step + 1e-9) + 1
        if not np.isfinite(count) or count > max_count:
            n = f"{int(count)} frequencies, more than {max_count}" if np.isfinite(count) \
                and count < 1e15 else f"more than {max_count} frequencies"
            raise ValueError(f"{spec!r} gives {n}")
        freqs = start + step * np.arange(int(count))
    else:
        items = text.split(",")
        empty = [i + 1 for i, p in enumerate(items) if not p.strip()]
        if empty:
            raise ValueError(f"{spec!r}: item {empty[0]} of {len(items)} is empty (two commas "
                             "in a row, or a comma at an end); expected 'a,b,c'")
        if len(items) > max_count:
            raise ValueError(f"{spec!r} gives {len(items)} frequencies, more than {max_count}")
        try:
            freqs = np.array([float(p) for p in items], dtype=float)
        except ValueError:
            raise ValueError(f"{spec!r}: {form}") from None
    if freqs.size == 0 or not np.all(np.isfinite(freqs)) or np.any(freqs <= 0):
        raise ValueError(f"{spec!r}: frequencies must be finite and > 0 Hz")
    return freqs


def build_params(
    model: str,
    gamma: float,
    beta: float = 1.0,
    amplitude_mm: float = PAPER_AMPLITUDE_MM,
    *,
    a_plus_mm_s2: float | None = None,
    force_scale_hz: float = PAPER_FORCE_SCALE_HZ,
    force_amplitude_mm: float = PAPER_AMPLITUDE_MM,
    claw_fit: Mapping[str, Any] | None = None,
) -> TwoAnchorParams:
    """Parameters for ``model`` in ``("deterministic", "stochastic")``.

    F+max/m is ``a_plus_mm_s2`` if given, else ``force_amplitude_mm (2 pi
    force_scale_hz)^2`` (the paper: 0.89 mm, 150 Hz). It is a claw property and does not
    follow ``amplitude_mm``, the drive amplitude A. The stochastic model uses
    ``claw_fit`` (default: the paper's Fig. 9 fit) for the slip probability; the
    deterministic model ignores ``beta``.
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    a_plus = (float(a_plus_mm_s2) if a_plus_mm_s2 is not None
              else a_plus_from_force_scale(force_scale_hz, force_amplitude_mm))
    if model == "deterministic":
        return TwoAnchorParams(amplitude_mm=amplitude_mm, a_plus_mm_s2=a_plus, gamma=gamma)
    slip = ClawSlipModel.from_claw_fit(PAPER_CLAW_FIT if claw_fit is None else claw_fit)
    return TwoAnchorParams(amplitude_mm=amplitude_mm, a_plus_mm_s2=a_plus, gamma=gamma,
                           beta=beta, slip=slip)


def sweep(
    model: str,
    gamma: float,
    beta: float,
    freqs_hz: np.ndarray,
    seeds: int = 1,
    amplitude_mm: float = PAPER_AMPLITUDE_MM,
    **params: Any,
) -> pd.DataFrame:
    """Steady-state mean speed vs frequency.

    Returns columns ``frequency_hz, mean_speed_mm_s, sd_mm_s, n_seeds``. For the
    stochastic model each seed k uses ``numpy.random.default_rng([seed, k])`` (``seed``
    keyword, default 0); ``mean_speed_mm_s`` is the mean over seeds of the per-seed mean
    speed over ``n_cycles`` cycles and ``sd_mm_s`` their standard deviation (ddof = 1;
    NaN for one seed). The deterministic model has no randomness: it is solved once,
    ``n_seeds`` = 1 and ``sd_mm_s`` = 0.

    Extra keywords: ``a_plus_mm_s2``, ``force_scale_hz``, ``force_amplitude_mm``,
    ``claw_fit`` (see :func:`build_params`), ``n_cycles``, ``n_warmup``, ``seed``.
    """
    known = {"a_plus_mm_s2", "force_scale_hz", "force_amplitude_mm", "claw_fit",
             "n_cycles", "n_warmup", "seed"}
    unknown = set(params) - known
    if unknown:
        raise TypeError(f"sweep() got unknown parameters {sorted(unknown)}; known: {sorted(known)}")
    if int(seeds) < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    f = np.asarray(freqs_hz, dtype=float).ravel()
    p = build_params(model, gamma, beta, amplitude_mm,
                     **{k: params[k] for k in ("a_plus_mm_s2", "force_scale_hz",
                                               "force_amplitude_mm", "claw_fit") if k in params})
    n_cycles = params.get("n_cycles")
    n_warmup = int(params.get("n_warmup", DEFAULT_WARMUP_CYCLES))
    base = int(params.get("seed", 0))
    if not p.stochastic:
        v = mean_speed(p, f, n_cycles=n_cycles, n_warmup=n_warmup)
        return pd.DataFrame({"frequency_hz": f, "mean_speed_mm_s": v,
                             "sd_mm_s": np.zeros_like(v), "n_seeds": 1})
    runs = np.stack([mean_speed(p, f, n_cycles=n_cycles, n_warmup=n_warmup, seed=[base, k])
                     for k in range(int(seeds))])
    sd = runs.std(axis=0, ddof=1) if runs.shape[0] > 1 else np.full(f.size, np.nan)
    return pd.DataFrame({"frequency_hz": f, "mean_speed_mm_s": runs.mean(axis=0),
                         "sd_mm_s": sd, "n_seeds": int(seeds)})
