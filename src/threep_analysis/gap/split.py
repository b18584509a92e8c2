"""Deterministic train / held-out split of a dataset's observables.

Held out (never used for fitting the sim or any candidate):

- locomotion: every third frequency of each condition (setup x drive amplitude; sorted;
  the k-th condition, setups alphabetically and full amplitude first, starts with
  frequency index 1 + k, so every frequency keeps training data in some condition and a
  narrow feature is not lost). Reduced-amplitude runs train at two thirds of their
  frequencies: an effect whose size depends on the drive amplitude (claw slip, body
  resonance) cannot be learned from full-amplitude runs alone;
  and, in conditions with >= 3 trials, the last replicate (sorted by trial id);
- transmission bench: every third drive cycle of each bench trial (cycles 2, 5, 8, ...);
  when there are several bench trials the held-out cycles cover all of them;
- transmission sweep: every third sweep frequency (starting with the second).

The rule depends only on the design of the dataset (conditions, trial ids), never on the
measured values, so it is the same for any dataset with the same plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from threep_analysis.gap.observables import Observations


@dataclass(frozen=True)
class Split:
    """Train and held-out observables plus the rule that made them."""

    train: Observations
    heldout: Observations
    heldout_frequencies_hz: list[float]
    rule: str


def _every_third(values: np.ndarray, start: int = 1) -> set[float]:
    u = np.unique(np.asarray(values, float))
    return {float(x) for i, x in enumerate(u) if i % 3 == start % 3}


def make_split(obs: Observations) -> Split:
    """Split ``obs`` with the module's deterministic rule (see the module docstring)."""
    lo = obs.loco
    held = np.zeros(len(lo), dtype=bool)
    hf: set[float] = set()
    amp = lo["amplitude"].to_numpy(float)
    groups = sorted({(s, float(a)) for s, a in zip(lo["setup"], amp, strict=True)},
                    key=lambda g: (g[0], -g[1]))
    for k, (setup, a) in enumerate(groups):
        m = (lo["setup"] == setup).to_numpy() & np.isclose(amp, a)
        hk = _every_third(lo.loc[m, "frequency_hz"], 1 + k)
        hf |= hk
        held = held | (m & lo["frequency_hz"].isin(hk).to_numpy())
    key = lo["setup"] + "|" + lo["amplitude"].astype(str) + "|" + lo["frequency_hz"].astype(str)
    order = lo.assign(_k=key).sort_values(["_k", "trial"])
    counts = order.groupby("_k")["trial"].transform("count")
    last = order.groupby("_k").cumcount() == counts - 1
    last_ids = set(order.loc[last & (counts >= 3), "trial"])
    held = held | lo["trial"].isin(last_ids).to_numpy()
    tr_ids = set(lo.loc[~held, "trial"])
    ho_ids = set(lo.loc[held, "trial"])
    tr_b = ho_b = None
    if obs.bench is not None:
        pairs = obs.bench[["trial", "cycle"]].drop_duplicates()
        hb = (pairs["cycle"] % 3 == 2).to_numpy()
        if not hb.any() or hb.all():  # too few cycles: alternate samples by cycle parity
            hb = (pairs["cycle"] % 2 == 1).to_numpy()
        tr_b = {(a, int(b)) for a, b in pairs[~hb].itertuples(index=False)}
        ho_b = {(a, int(b)) for a, b in pairs[hb].itertuples(index=False)}
    tr_s = ho_s = None
    if obs.sweep is not None:
        sf = _every_third(obs.sweep["frequency_hz"])
        hs = obs.sweep["frequency_hz"].isin(sf)
        tr_s = set(obs.sweep.loc[~hs, "trial"])
        ho_s = set(obs.sweep.loc[hs, "trial"])
    rule = ("held out: every third frequency per setup and drive amplitude "
            f"(offset by condition; union {', '.join(f'{x:g}' for x in sorted(hf))} Hz), the "
            "last replicate of conditions "
            "with >= 3 trials; every third bench cycle; every third sweep frequency")
    return Split(obs.subset(tr_ids, tr_b, tr_s), obs.subset(ho_ids, ho_b, ho_s), sorted(hf), rule)
