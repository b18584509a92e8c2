"""Summary entries (value, 95 % CI, units, method, n_trials[, sd]) and merging of the
per-stage JSON outputs into ``results/<dataset>/summary.json``."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from threep_analysis.atomic import write_json
from threep_analysis.io.errors import DataError

SUMMARY_UNITS = {
    "transmission.effective_length_ratio": "1",
    "transmission.amplitude_flatness": "1/(100 Hz)",
    "transmission.amplitude_max_rel_deviation": "1",
    "transmission.output_amplitude_mm": "mm",
    "friction.drag_peak_force_mN": "mN",
    "friction.self_pull_peak_force_mN": "mN",
    "friction.mu_plus": "1",
    "friction.mu_minus": "1",
    "friction.resistive_force_mN": "mN",
    "friction.force_asymmetry_ratio": "1",
    "locomotion.breakpoints_hz": "Hz",
    "locomotion.max_speed_mm_s": "mm/s",
    "locomotion.dip_frequencies_hz": "Hz",
    "locomotion.vertical_sd_slope_mm_per_hz": "mm/Hz",
    "claws.p_forward": "1",
    "claws.p_stick": "1, 1/Hz, 1",
    "claws.p_backward": "1, 1/Hz, 1",
    "claws.p_forward_constancy": "1/Hz",
}


def _clean(x: Any) -> Any:
    """Floats -> float (NaN/inf -> None), tuples -> lists, recursively."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, str):
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


def entry(
    key: str,
    value: Any,
    ci95: Any,
    method: str,
    n_trials: int,
    sd: float | None = None,
    units: str | None = None,
    **extra: Any,
) -> dict:
    """One summary entry ``{"value", "ci95", "units", "method", "n_trials"[, "sd"]}``.

    ``units`` defaults to the documented unit of ``key`` (docs/contributing.md). Extra
    keyword fields (e.g. ``frequency_hz`` of the max speed) are kept for provenance."""
    out = {
        "value": _clean(value),
        "ci95": _clean(ci95),
        "units": units if units is not None else SUMMARY_UNITS.get(key, ""),
        "method": method,
        "n_trials": int(n_trials),
    }
    if sd is not None:
        out["sd"] = _clean(sd)
    out.update({k: _clean(v) for k, v in extra.items()})
    return out


def excluded(trial: str, stage: str, reason: str) -> dict:
    """One excluded-trial record ``{"trial", "stage", "reason"}``."""
    return {"trial": str(trial), "stage": stage, "reason": reason}


def write_stage_json(
    path: str | os.PathLike,
    stage: str,
    quantities: dict[str, dict],
    excluded_trials: Iterable[dict] = (),
    notes: Sequence[str] = (),
    parameters: dict | None = None,
) -> None:
    """Atomically write a stage's ``{"stage", "quantities", "excluded_trials", "notes"}``
    (and ``"parameters"``, the settings its results depend on, when given)."""
    doc = {
        "stage": stage,
        "quantities": quantities,
        "excluded_trials": list(excluded_trials),
        "notes": list(notes),
    }
    if parameters:
        doc["parameters"] = dict(parameters)
    write_json(path, doc)


PAPER_CLAW_THRESHOLD_MM_S: float = 35.0
"""The paper's claw-state threshold (mm/s); used when a results folder does not record one."""


def claw_threshold_mm_s(results_dir: str | os.PathLike) -> float:
    """The claw-state threshold (mm/s) the locomotion stage classified the claws with, as
    recorded in ``<results_dir>/locomotion/locomotion.json``; the paper's 35 mm/s when the
    file or the record is missing (results written before it was recorded)."""
    p = Path(results_dir) / "locomotion" / "locomotion.json"
    try:
        v = json.loads(p.read_text(encoding="utf-8")).get("parameters", {}).get(
            "claw_threshold_mm_s")
    except (OSError, json.JSONDecodeError, AttributeError):
        v = None
    return float(v) if isinstance(v, int | float) and v > 0 else PAPER_CLAW_THRESHOLD_MM_S


def write_summary(parts: Sequence[str | os.PathLike], out_path: str | os.PathLike) -> dict:
    """Merge stage JSON files into ``summary.json``.

    Keys must not repeat across parts (DataError naming both files). Excluded trials are
    concatenated, sorted by (stage, trial), duplicates removed. ``summary.json`` holds
    exactly ``quantities`` and ``excluded_trials``; the returned dict also has the stages'
    ``notes`` (they stay in the stage JSON files).
    """
    quantities: dict[str, dict] = {}
    source: dict[str, str] = {}
    excl: list[dict] = []
    notes: list[str] = []
    for p in parts:
        path = Path(p)
        try:
            part = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise DataError(f"{path}: cannot read stage output ({exc})") from None
        for k, v in (part.get("quantities") or {}).items():
            if k in quantities:
                raise DataError(f"{path}: quantity {k!r} already given by {source[k]}")
            quantities[k] = v
            source[k] = str(path)
        excl.extend(part.get("excluded_trials") or [])
        notes.extend(f"{part.get('stage', path.stem)}: {n}" for n in part.get("notes") or [])
    seen = set()
    uniq = []
    for e in sorted(
        excl, key=lambda e: (e.get("stage", ""), e.get("trial", ""), e.get("reason", ""))
    ):
        key = (e.get("stage"), e.get("trial"), e.get("reason"))
        if key not in seen:
            seen.add(key)
            uniq.append(e)
    # notes say why a quantity could not be estimated (a missing key is never silent)
    summary = {"quantities": quantities, "excluded_trials": uniq, "notes": notes}
    write_json(out_path, summary)
    return summary
