"""Checks that catch a WRONG figure, not just a missing one.

Two kinds of check, all returning a list of problems (empty list: passes):

* :func:`check_figure_files` checks the files of a saved figure: PNG/PDF/CSV present,
  PNG size and non-blankness (fraction of non-background pixels, number of distinct
  colours), deterministic PDF (no timestamps), and from the record embedded in the PNG:
  no overlapping text, required axis labels and legend entries present, units on every
  axis label.
* Data checkers read the CSV saved beside a figure (or the equivalent pipeline table)
  and check what it shows: the linear-plateau-linear speed curve with the 50 Hz dip
  (:func:`check_speed_curve`, :func:`check_fig8`), claw-state fractions against the
  fitted curves in ``summary.json`` (:func:`check_claw_fractions`), eq. 3 curves
  (:func:`check_transmission_curves`), the bench fit (:func:`check_bench`), the flat
  amplitude sweep (:func:`check_amplitude_sweep`), friction peaks and the stopping fit
  (:func:`check_friction`), model sweeps (:func:`check_model_sweeps`) and the example
  trials (:func:`check_kinematics_examples`).

``summary`` arguments accept the whole ``summary.json`` dict (``{"quantities": ...}``)
or its ``quantities`` mapping; entries may be plain values or ``{"value": ...}``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from threep_analysis.figures._common import RECORD_KEY
from threep_analysis.figures.claws import claw_fit_curves
from threep_analysis.figures.transmission import output_displacement_mm
from threep_analysis.tables import read_result_csv
from threep_analysis.units import G_MM_S2, UM_TO_MM

UNIT_RE = re.compile(r"\(([^()]+)\)\s*$")
"""An axis label must end with its unit in parentheses, e.g. 'Mean speed (mm/s)'."""

TableLike = str | Path | pd.DataFrame


def _table(csv: TableLike) -> pd.DataFrame:
    return csv.copy() if isinstance(csv, pd.DataFrame) else read_result_csv(csv)


def _name(csv: TableLike) -> str:
    return "<table>" if isinstance(csv, pd.DataFrame) else str(csv)


def _quantity(summary: Mapping[str, Any] | None, key: str) -> Any:
    if summary is None:
        return None
    q = summary.get("quantities", summary)
    v = q.get(key)
    return v["value"] if isinstance(v, Mapping) and "value" in v else v


# --------------------------------------------------------------------------- files


def read_record(png: str | Path) -> dict[str, Any] | None:
    """The figure record embedded in a PNG by ``save_figure`` (None when absent)."""
    from PIL import Image

    with Image.open(png) as im:
        txt = im.text.get(RECORD_KEY) if hasattr(im, "text") else None
    return None if txt is None else json.loads(txt)


def check_image(
    png: str | Path,
    min_size_px: tuple[int, int] = (600, 450),
    max_width_px: int = 2200,
    min_ink_fraction: float = 0.01,
    min_colours: int = 3,
) -> list[str]:
    """Size and non-blankness of a rendered PNG.

    Ink = pixels differing from the dominant (background) colour by more than 24 levels
    in some channel; colours = distinct 5-bit-per-channel colours covering at least 0.05 %
    of the image besides the background. ``max_width_px`` (7.3 in at 300 dpi) keeps the
    figure within a double column.
    """
    from PIL import Image

    problems: list[str] = []
    with Image.open(png) as im:
        arr = np.asarray(im.convert("RGB"), dtype=np.int16)
    h, w = arr.shape[:2]
    if w < min_size_px[0] or h < min_size_px[1]:
        problems.append(f"{png}: image {w}x{h} px smaller than {min_size_px[0]}x{min_size_px[1]}")
    if w > max_width_px:
        problems.append(f"{png}: image width {w} px exceeds {max_width_px} px (wider than a double column)")
    flat = arr.reshape(-1, 3)
    q = (flat >> 3).astype(np.int64)
    key = (q[:, 0] << 10) | (q[:, 1] << 5) | q[:, 2]
    vals, counts = np.unique(key, return_counts=True)
    bg_key = vals[np.argmax(counts)]
    bg = flat[np.argmax(key == bg_key)]
    ink = float(np.mean(np.any(np.abs(flat - bg) > 24, axis=1)))
    if ink < min_ink_fraction:
        problems.append(f"{png}: nearly blank ({100 * ink:.2f} % non-background pixels < {100 * min_ink_fraction:g} %)")
    n_col = int(np.sum((counts >= 5e-4 * flat.shape[0]) & (vals != bg_key)))
    if n_col < min_colours:
        problems.append(f"{png}: only {n_col} distinct colour(s) besides the background (< {min_colours})")
    return problems


def _contains(haystack: Iterable[str], needle: str) -> bool:
    n = needle.casefold()
    return any(n in h.casefold() for h in haystack)


def check_figure_files(
    stem: str | Path,
    required_labels: Sequence[str] = (),
    required_legend: Sequence[str] = (),
    require_units: bool = True,
) -> list[str]:
    """Problems of the figure saved under ``stem`` (``stem.png/.pdf/.csv``).

    ``required_labels`` must each occur (case-insensitive substring) in some axis label;
    ``required_legend`` in some legend entry. With ``require_units`` every non-empty axis
    label must end with a unit in parentheses. Text problems recorded at save time
    (overlapping text, text outside the canvas, fonts < 7 pt) are reported too.
    """
    stem = Path(stem)
    png, pdf, csv = (stem.with_name(stem.name + s) for s in (".png", ".pdf", ".csv"))
    problems: list[str] = []
    for p in (png, pdf, csv):
        if not p.is_file() or p.stat().st_size == 0:
            problems.append(f"{p}: missing or empty")
    if problems:
        return problems
    head = pdf.read_bytes()
    if not head.startswith(b"%PDF"):
        problems.append(f"{pdf}: not a PDF")
    if b"/CreationDate" in head or b"/ModDate" in head:
        problems.append(f"{pdf}: contains a timestamp (not deterministic)")
    try:
        table = read_result_csv(csv)
        if len(table) == 0:
            problems.append(f"{csv}: no rows")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        problems.append(f"{csv}: unreadable ({exc})")
    problems += check_image(png)
    rec = read_record(png)
    if rec is None:
        problems.append(f"{png}: no '{RECORD_KEY}' record (not saved by save_figure)")
        return problems
    problems += [f"{png}: {p}" for p in rec.get("problems", [])]
    axes = rec.get("axes", [])
    labels = [a[k] for a in axes for k in ("xlabel", "ylabel") if a.get(k)]
    legend = [e for a in axes for e in a.get("legend", [])]
    for lab in required_labels:
        if not _contains(labels, lab):
            problems.append(f"{png}: no axis label contains '{lab}' (labels: {labels})")
    for ent in required_legend:
        if not _contains(legend, ent):
            problems.append(f"{png}: no legend entry contains '{ent}' (legend: {legend})")
    if require_units:
        for lab in labels:
            if not UNIT_RE.search(lab):
                problems.append(f"{png}: axis label '{lab}' has no unit in parentheses")
    if not labels:
        problems.append(f"{png}: no axis labels at all")
    return problems


# --------------------------------------------------------------------------- captions

GREEK_RE = re.compile(r"[\u0391-\u03a9\u03b1-\u03c9\u00b5]")
"""A Greek letter (µ, U+00B5, counts as μ)."""
UNIT_PREFIX_RE = re.compile(r"[\u00b5\u03bc](?:m|s|N|g|L)\b")
"""µ as a unit prefix (µm, µs, µN, ...), not a symbol."""
CAPTION_GREEK_EXEMPT: frozenset[str] = frozenset({"π"})
"""Greek letters that are constants, not symbols a figure must show."""
ASSIGN_RE = re.compile(r"(?<![\w.])([A-Za-z](?:_[A-Za-z0-9]+)?)\s*=\s*[-−\d.]")
"""A one-letter (or subscripted) symbol given a value in a figure, e.g. 'a = 1', 'L_eff = 0.60'."""
IDENT_RE = re.compile(r"\b[A-Za-z]+_[A-Za-z0-9]+\b")
"""An identifier-like symbol in a figure, e.g. 'P_forward', 'L_eff'."""
CAPTION_DESCRIPTION_END: tuple[str, ...] = ("Look for:", "Paper:")
"""A caption describes the figure up to the first of these markers (the rest compares with
the paper and may name symbols the figure does not show)."""


def _greek(text: str) -> set[str]:
    text = UNIT_PREFIX_RE.sub("", text)
    return {("μ" if c == "\u00b5" else c) for c in GREEK_RE.findall(text)} - CAPTION_GREEK_EXEMPT


def caption_description(caption: str) -> str:
    """The part of a caption that describes the figure (before 'Look for:' / 'Paper:')."""
    cut = [i for i in (caption.find(m) for m in CAPTION_DESCRIPTION_END) if i >= 0]
    return caption[: min(cut)] if cut else caption


def check_caption_symbols(caption: str, figure_texts: Sequence[str], where: str = "figure") -> list[str]:
    """Caption and figure name the same symbols.

    * every Greek-letter symbol of the caption's description (:func:`caption_description`;
      µ as a unit prefix and π excepted) appears in some text of the figure;
    * every symbol the figure shows — Greek letters, identifiers with an underscore
      (``P_forward``) and one-letter symbols given a value (``a = 1``) — appears in the
      caption (anywhere), i.e. the caption explains it.
    """
    problems: list[str] = []
    fig_text = " ".join(figure_texts)
    cap = " ".join(caption.split())
    missing = sorted(_greek(caption_description(cap)) - _greek(fig_text))
    if missing:
        problems.append(f"{where}: caption symbol(s) {', '.join(missing)} not shown in the figure")
    unexplained = sorted(_greek(fig_text) - _greek(cap))
    for sym in sorted(set(IDENT_RE.findall(fig_text)) | {m.group(1) for m in ASSIGN_RE.finditer(fig_text)}):
        if not re.search(rf"(?<![\w]){re.escape(sym)}(?![\w])", cap):
            unexplained.append(sym)
    if unexplained:
        problems.append(f"{where}: figure symbol(s) {', '.join(unexplained)} not explained in the caption")
    return problems


def check_caption_files(png: str | Path, caption_rst: str | Path) -> list[str]:
    """:func:`check_caption_symbols` of a saved figure (texts from its PNG record) against
    its caption file."""
    cap = Path(caption_rst)
    if not cap.is_file():
        return [f"{png}: no caption file {cap}"]
    rec = read_record(png)
    if rec is None or "texts" not in rec:
        return [f"{png}: no figure texts in the record (saved by an older save_figure?)"]
    return check_caption_symbols(cap.read_text(encoding="utf-8"), rec["texts"], str(png))


# --------------------------------------------------------------------------- locomotion


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    if x.size < 2 or np.ptp(x) == 0:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


def _speed_series(df: pd.DataFrame, setup: str, amplitude: float) -> tuple[np.ndarray, np.ndarray]:
    if "series" in df.columns:
        d = df[(df["series"] == "data") & (df["setup"].astype(str) == setup) & np.isclose(df["amplitude"].astype(float), amplitude)]
        col = "speed_mm_s"
    else:
        d = df[(df["setup"].astype(str) == setup) & np.isclose(df["amplitude"].astype(float), amplitude)] if "setup" in df.columns else df
        col = "mean_speed_mm_s" if "mean_speed_mm_s" in d.columns else "speed_mm_s"
    d = d.sort_values("frequency_hz")
    return d["frequency_hz"].to_numpy(float), d[col].to_numpy(float)


def check_speed_curve(
    csv: TableLike,
    expect_dip_hz: float | None = 50.0,
    expect_plateau: tuple[float, float] | None = (100.0, 170.0),
    setup: str = "tunnel",
    amplitude: float = 1.0,
    min_dip_rel: float = 0.15,
    plateau_slope_ratio: float = 0.35,
) -> list[str]:
    """Check the mean speed vs frequency curve has the paper's shape.

    Reads the Fig. 8 CSV (``series == "data"`` rows) or a condition table
    (``frequency_hz, mean_speed_mm_s``), for one ``setup``/``amplitude``. Checks:
    finite non-negative speeds at unique frequencies; a rising low-frequency segment
    (below the plateau, dip excluded); a plateau whose least-squares slope (mm/s per Hz)
    is below ``plateau_slope_ratio`` times both neighbouring segments' slopes, with a
    rising segment after it; and a dip: the speed at ``expect_dip_hz`` is at least
    ``min_dip_rel`` below the straight line through its two neighbours.
    """
    name = _name(csv)
    f, v = _speed_series(_table(csv), setup, amplitude)
    tag = f"{name} [{setup}, amplitude {amplitude:g}]"
    need = 6 if expect_plateau is not None else 3
    if f.size < need:
        return [f"{tag}: only {f.size} conditions (need >= {need} to check the curve's shape)"]
    problems: list[str] = []
    if not np.all(np.isfinite(v)):
        problems.append(f"{tag}: non-finite speeds")
    if np.any(v < 0):
        problems.append(f"{tag}: negative mean speed at {f[v < 0].tolist()} Hz")
    if np.unique(f).size != f.size:
        problems.append(f"{tag}: repeated frequencies")
    ok = np.isfinite(v)
    if expect_dip_hz is not None:
        ok &= np.abs(f - expect_dip_hz) > 5.0
    if expect_plateau is not None:
        p0, p1 = expect_plateau
        lo = ok & (f < p0)
        pl = ok & (f >= p0) & (f <= p1)
        hi = ok & (f > p1)
        if lo.sum() < 2 or pl.sum() < 2 or hi.sum() < 2:
            problems.append(f"{tag}: too few conditions around the plateau {p0:g}-{p1:g} Hz")
        else:
            s_lo, s_pl, s_hi = _slope(f[lo], v[lo]), _slope(f[pl], v[pl]), _slope(f[hi], v[hi])
            if not s_lo > 0:
                problems.append(f"{tag}: speed does not rise below {p0:g} Hz (slope {s_lo:.3g} mm/s per Hz)")
            if not s_hi > 0:
                problems.append(f"{tag}: speed does not rise above {p1:g} Hz (slope {s_hi:.3g} mm/s per Hz)")
            if not abs(s_pl) < plateau_slope_ratio * min(abs(s_lo), abs(s_hi)):
                problems.append(
                    f"{tag}: no plateau in {p0:g}-{p1:g} Hz (slope {s_pl:.3g} vs {s_lo:.3g} below and {s_hi:.3g} above, mm/s per Hz)"
                )
    elif (fin := np.isfinite(v)).sum() >= 2 and not _slope(f[fin], v[fin]) > 0:
        problems.append(f"{tag}: speed does not increase with frequency")
    if expect_dip_hz is not None:
        i = int(np.argmin(np.abs(f - expect_dip_hz)))
        if abs(f[i] - expect_dip_hz) > 5.0:
            problems.append(f"{tag}: no condition near the expected dip at {expect_dip_hz:g} Hz")
        elif i == 0 or i == f.size - 1:
            problems.append(f"{tag}: dip frequency {f[i]:g} Hz has no neighbour on both sides")
        else:
            base = v[i - 1] + (v[i + 1] - v[i - 1]) * (f[i] - f[i - 1]) / (f[i + 1] - f[i - 1])
            if not v[i] < (1.0 - min_dip_rel) * base:
                problems.append(
                    f"{tag}: no dip at {f[i]:g} Hz (speed {v[i]:.3g} mm/s vs {base:.3g} mm/s interpolated from neighbours)"
                )
    return problems


def check_fig8(
    csv: TableLike,
    summary: Mapping[str, Any] | None = None,
    expect_dip_hz: float | None = 50.0,
    expect_plateau: tuple[float, float] | None = (100.0, 170.0),
    breakpoint_tol_hz: float = 1e-6,
    rel_tol: float = 0.02,
) -> list[str]:
    """Fig. 8 CSV: speed-curve shape for every full-amplitude setup, half amplitude
    slower than full, model overlays present and finite for the tunnel, and (with
    ``summary``) breakpoints equal to ``locomotion.breakpoints_hz`` and the highest
    full-amplitude mean equal to ``locomotion.max_speed_mm_s`` within ``rel_tol``."""
    name = _name(csv)
    df = _table(csv)
    problems: list[str] = []
    data = df[df["series"] == "data"]
    for setup in sorted(set(data["setup"].astype(str))):
        if np.isclose(data.loc[data["setup"] == setup, "amplitude"].astype(float), 1.0).any():
            problems += check_speed_curve(df, expect_dip_hz, expect_plateau, setup=setup, amplitude=1.0)
    t = data[data["setup"] == "tunnel"]
    full = t[np.isclose(t["amplitude"].astype(float), 1.0)].set_index("frequency_hz")["speed_mm_s"]
    half = t[np.isclose(t["amplitude"].astype(float), 0.5)].set_index("frequency_hz")["speed_mm_s"]
    common = full.index.intersection(half.index)
    if len(common) and not float(half[common].mean()) < float(full[common].mean()):
        problems.append(f"{name}: half-amplitude tunnel runs are not slower than full amplitude on average")
    model = df[(df["series"] == "model") & (df["setup"] == "tunnel")]
    if len(model) == 0:
        problems.append(f"{name}: no model overlay for the tunnel runs")
    elif not np.all(np.isfinite(model["speed_mm_s"])) or (model["speed_mm_s"] < 0).any():
        problems.append(f"{name}: model overlay has non-finite or negative speeds")
    if summary is not None:
        bp = _quantity(summary, "locomotion.breakpoints_hz")
        got = np.sort(df.loc[(df["series"] == "breakpoint") & (df["setup"] == "tunnel"), "frequency_hz"].to_numpy(float))
        if bp is not None and (got.size != len(bp) or not np.allclose(got, np.sort(np.asarray(bp, float)), atol=breakpoint_tol_hz)):
            problems.append(f"{name}: breakpoints drawn {got.tolist()} Hz differ from summary {list(bp)} Hz")
        vmax = _quantity(summary, "locomotion.max_speed_mm_s")
        fulls = data[np.isclose(data["amplitude"].astype(float), 1.0)]["speed_mm_s"]
        if vmax is not None and len(fulls) and not np.isclose(float(fulls.max()), float(vmax), rtol=rel_tol):
            problems.append(f"{name}: highest plotted mean speed {float(fulls.max()):.4g} mm/s differs from summary {float(vmax):.4g} mm/s")
    return problems


def check_kinematics_examples(csv: TableLike, rel_tol: float = 0.25) -> list[str]:
    """Fig. 7 CSV: per trial, net forward progress, a Kalman velocity smoother than the
    raw derivative (smaller sd of the second difference) and a mean Kalman velocity
    equal to net displacement / duration within ``rel_tol``."""
    name = _name(csv)
    df = _table(csv)
    problems: list[str] = []
    trials = df["trial"].astype(str).unique()
    if trials.size == 0:
        return [f"{name}: no example trials"]
    for tr in trials:
        g = df[df["trial"].astype(str) == tr].sort_values("time_s")
        t, x = g["time_s"].to_numpy(float), g["position_mm"].to_numpy(float)
        raw, kf = g["vel_raw_mm_s"].to_numpy(float), g["vel_kf_mm_s"].to_numpy(float)
        if t.size < 10:
            problems.append(f"{name}: trial {tr}: only {t.size} samples")
            continue
        net = x[-1] - x[0]
        if not net > 0:
            problems.append(f"{name}: trial {tr}: no forward progress ({net:.3g} mm)")
        r, k = np.diff(raw[np.isfinite(raw)], n=2), np.diff(kf[np.isfinite(kf)], n=2)
        if r.size and k.size and not np.std(k) < np.std(r):
            problems.append(f"{name}: trial {tr}: Kalman velocity not smoother than the raw derivative")
        vbar = net / (t[-1] - t[0])
        if not np.isclose(np.nanmean(kf), vbar, rtol=rel_tol):
            problems.append(f"{name}: trial {tr}: mean Kalman velocity {np.nanmean(kf):.3g} mm/s vs {vbar:.3g} mm/s from position")
    return problems


STOP_START_MIN_FRACTION = 0.5
"""Paper, section 3.2 on Fig. 7 at 30 Hz: stop-start locomotion, the body "accelerated from
rest at the beginning of the half-cycle" and coming "to rest at the end of the half-cycle",
though "not ... exactly at the end of every half-cycle": the typical drive cycle reaches
near-zero speed, i.e. more than half of them do."""


def check_stop_start(csv: TableLike, frequency_hz: float = 30.0, tol_hz: float = 5.0,
                     min_fraction: float = STOP_START_MIN_FRACTION,
                     velocity_column: str = "vel_kf_mm_s") -> list[str]:
    """Fig. 7 CSV: the example trial driven at ``frequency_hz`` (within ``tol_hz``) moves
    stop-start: in at least ``min_fraction`` of its complete drive cycles the Kalman
    velocity falls below ``measure.gait.STOP_FRACTION_OF_MEAN`` (20 %) of its mean
    (``measure.gait.within_cycle_gait``). No problem is reported when no example trial is
    near ``frequency_hz`` (a dataset without one cannot show it)."""
    from threep_analysis.measure.gait import STOP_FRACTION_OF_MEAN, within_cycle_gait

    name = _name(csv)
    df = _table(csv)
    f_all = df["frequency_hz"].astype(float)
    near = df[np.abs(f_all - frequency_hz) <= tol_hz]
    if near.empty:
        return []
    problems: list[str] = []
    for tr, g in near.groupby(near["trial"].astype(str)):
        g = g.sort_values("time_s")
        f = float(g["frequency_hz"].iloc[0])
        m = within_cycle_gait(g["time_s"].to_numpy(float), g[velocity_column].to_numpy(float), f)
        if not m["n_cycles"] >= 2:
            problems.append(f"{name}: trial {tr} ({f:g} Hz): fewer than 2 complete drive cycles")
        elif not m["stop_fraction"] >= min_fraction:
            problems.append(
                f"{name}: trial {tr} ({f:g} Hz): no stop-start: {m['stop_fraction']:.2f} of "
                f"{m['n_cycles']:.0f} drive cycles reach < {STOP_FRACTION_OF_MEAN:.0%} of the "
                f"mean speed {m['mean_speed_mm_s']:.3g} mm/s (paper: most, >= {min_fraction:g})")
    return problems


# --------------------------------------------------------------------------- claws


def check_claw_fractions(
    csv: TableLike,
    summary: Mapping[str, Any],
    tol: float = 0.06,
    curve_tol: float = 1e-6,
    sum_tol: float = 0.02,
) -> list[str]:
    """Fig. 9(b): fractions in [0, 1] summing to one per frequency; the drawn fit curves
    equal the summary's ``claws.p_forward/p_stick/p_backward`` (within ``curve_tol``);
    data within ``tol`` RMS of the summary curves; stick falling and backward slip
    rising with frequency.

    Accepts the Fig. 9 CSV (panel ``b`` rows) or a fractions table
    ``frequency_hz, p_stick, p_forward, p_backward``.
    """
    name = _name(csv)
    df = _table(csv)
    problems: list[str] = []
    if "panel" in df.columns:
        b = df[df["panel"] == "b"]
        data = b[b["kind"] == "data"].pivot_table(index="frequency_hz", columns="state", values="fraction")
        fits = b[b["kind"] == "fit"]
    else:
        data = df.set_index("frequency_hz")[["p_stick", "p_forward", "p_backward"]]
        data.columns = [c.removeprefix("p_") for c in data.columns]
        fits = None
    missing = [s for s in ("stick", "forward", "backward") if s not in data.columns]
    if missing or len(data) < 3:
        return [f"{name}: fractions table lacks states {missing} or has < 3 frequencies"]
    vals = data[["stick", "forward", "backward"]].to_numpy(float)
    f = data.index.to_numpy(float)
    if np.any(vals < -1e-9) or np.any(vals > 1 + 1e-9):
        problems.append(f"{name}: state fractions outside [0, 1]")
    bad = np.abs(vals.sum(axis=1) - 1.0) > sum_tol
    if bad.any():
        problems.append(f"{name}: fractions do not sum to 1 at {f[bad].tolist()} Hz")
    try:
        curves = claw_fit_curves(summary, f)
    except (KeyError, TypeError) as exc:
        return problems + [f"summary: claw fit missing or malformed ({exc})"]
    for j, st in enumerate(("stick", "forward", "backward")):
        rms = float(np.sqrt(np.nanmean((vals[:, j] - curves[st]) ** 2)))
        if not rms <= tol:
            problems.append(f"{name}: {st} fractions are {rms:.3f} RMS from the summary fit (> {tol:g})")
    if fits is not None:
        if len(fits) == 0:
            problems.append(f"{name}: no fitted curves drawn")
        for st in ("stick", "forward", "backward"):
            g = fits[fits["state"] == st]
            if len(g) == 0:
                problems.append(f"{name}: no fitted {st} curve")
                continue
            want = claw_fit_curves(summary, g["frequency_hz"].to_numpy(float))[st]
            err = float(np.max(np.abs(g["fraction"].to_numpy(float) - want)))
            if err > curve_tol:
                problems.append(f"{name}: drawn {st} curve contradicts the summary fit (max deviation {err:.3g})")
    if not _slope(f, vals[:, 0]) < 0:
        problems.append(f"{name}: stick fraction does not fall with frequency")
    if not _slope(f, vals[:, 2]) > 0:
        problems.append(f"{name}: backward-slip fraction does not rise with frequency")
    return problems


def check_claw_velocity(csv: TableLike, threshold_mm_s: float = 35.0) -> list[str]:
    """Fig. 9(a): threshold drawn at ±``threshold_mm_s``; phases in [0, 1]; claw velocity
    swing (max - min of the phase-binned mean) grows with frequency."""
    name = _name(csv)
    df = _table(csv)
    a = df[df["panel"].astype(str).str.startswith("a")]
    problems: list[str] = []
    thr = np.sort(a.loc[a["kind"] == "threshold", "claw_vel_mm_s"].unique())
    if thr.size != 2 or not np.allclose(thr, [-threshold_mm_s, threshold_mm_s]):
        problems.append(f"{name}: threshold lines {thr.tolist()} mm/s, expected ±{threshold_mm_s:g}")
    d = a[a["kind"] == "data"]
    ph = d["phase"].to_numpy(float)
    if ph.size == 0 or np.any(ph < 0) or np.any(ph > 1):
        problems.append(f"{name}: phases missing or outside [0, 1]")
    swing = d.groupby("frequency_hz")["claw_vel_mm_s"].agg(lambda s: float(np.nanmax(s) - np.nanmin(s)))
    if len(swing) >= 2 and not np.all(np.diff(swing.sort_index().to_numpy()) > 0):
        problems.append(f"{name}: claw-velocity swing does not grow with frequency ({swing.round(1).to_dict()})")
    return problems


# --------------------------------------------------------------------------- transmission


def check_transmission_curves(csv: TableLike, length_mm: float = 5.0, atol_mm: float = 1e-6) -> list[str]:
    """Fig. 4 CSV: curves equal eq. 3, start at 0, rise with input; output falls with
    alpha0 at every input (panel a) and the max-output curve falls with alpha0 (panel b)."""
    name = _name(csv)
    df = _table(csv)
    problems: list[str] = []
    a = df[df["panel"] == "a"]
    want = output_displacement_mm(a["input_um"].to_numpy(float) * UM_TO_MM, a["alpha0_deg"].to_numpy(float), length_mm)
    err = float(np.max(np.abs(want - a["output_mm"].to_numpy(float)))) if len(a) else np.inf
    if not err <= atol_mm:
        problems.append(f"{name}: panel a deviates from eq. 3 with L = {length_mm:g} mm by {err:.3g} mm")
    ends = []
    for a0, g in a.groupby("alpha0_deg"):
        g = g.sort_values("input_um")
        y = g["output_mm"].to_numpy(float)
        if abs(y[0]) > atol_mm:
            problems.append(f"{name}: alpha0 = {a0:g} deg: output at zero input is {y[0]:.3g} mm")
        if not np.all(np.diff(y) > 0):
            problems.append(f"{name}: alpha0 = {a0:g} deg: output not increasing with input")
        ends.append(y[-1])
    if len(ends) < 2 or not np.all(np.diff(ends) < 0):
        problems.append(f"{name}: maximum output does not fall with alpha0 in panel a")
    b = df[df["panel"] == "b"].sort_values("alpha0_deg")
    if len(b) < 2 or not np.all(np.diff(b["output_mm"].to_numpy(float)) < 0):
        problems.append(f"{name}: panel b max output not decreasing with alpha0")
    return problems


def check_bench(
    csv: TableLike,
    effective_length_ratio: float | None = None,
    length_mm: float = 5.0,
    alpha0_deg: float = 10.0,
    rel_tol: float = 0.05,
) -> list[str]:
    """Fig. 6 CSV: the measured output is closer (RMS) to the effective-length fit than
    to the rigid-link model, the fit swing is smaller than the rigid one, and (with
    ``effective_length_ratio``) the fit/rigid peak-to-peak ratio equals eq. 3's at the
    largest input within ``rel_tol``."""
    name = _name(csv)
    df = _table(csv)
    b = df[df["panel"] == "b"].pivot_table(index="time_s", columns="series", values="displacement_mm")
    problems: list[str] = []
    if any(c not in b.columns for c in ("measured", "rigid", "fit")):
        return [f"{name}: output panel lacks measured/rigid/fit series"]
    m, r, fi = (b[c].to_numpy(float) for c in ("measured", "rigid", "fit"))
    e_fit, e_rig = np.sqrt(np.nanmean((m - fi) ** 2)), np.sqrt(np.nanmean((m - r) ** 2))
    if not e_fit < e_rig:
        problems.append(f"{name}: measured output is not closer to the fit ({e_fit:.3g} mm RMS) than to the rigid model ({e_rig:.3g} mm)")
    ptp = lambda a: float(np.nanmax(a) - np.nanmin(a)) if np.isfinite(a).any() else float("nan")  # noqa: E731
    if not ptp(fi) < ptp(r):
        problems.append(f"{name}: effective-length fit swing {ptp(fi):.3g} mm not below rigid-link swing {ptp(r):.3g} mm")
    if effective_length_ratio is not None:
        li = df[(df["panel"] == "a")]["displacement_mm"].to_numpy(float)
        li_max = float(np.nanmax(li))
        want = output_displacement_mm(li_max, alpha0_deg, effective_length_ratio * length_mm) / output_displacement_mm(li_max, alpha0_deg, length_mm)
        got = ptp(fi) / ptp(r)
        if not np.isclose(got, want, rtol=rel_tol):
            problems.append(f"{name}: fit/rigid swing ratio {got:.3f} does not match L_eff/L = {effective_length_ratio:g} (eq. 3 gives {want:.3f})")
    return problems


def check_amplitude_sweep(
    csv: TableLike, summary: Mapping[str, Any] | None = None, max_rel_deviation: float = 0.2, rel_tol: float = 0.1
) -> list[str]:
    """Fig. 13 CSV: positive amplitudes per claw, max relative deviation from the claw's
    sweep mean within ``max_rel_deviation``, and (with ``summary``) the overall mean
    within ``rel_tol`` of ``transmission.output_amplitude_mm``."""
    name = _name(csv)
    df = _table(csv)
    if "series" in df.columns:  # the model's A line is not a measurement
        df = df[df["series"] == "measured"]
    problems: list[str] = []
    if df["claw"].nunique() < 2:
        problems.append(f"{name}: expected both claws, found {df['claw'].nunique()}")
    for c, g in df.groupby("claw"):
        a = g["amplitude_mm"].to_numpy(float)
        if not np.all(np.isfinite(a) & (a > 0)):
            problems.append(f"{name}: claw {c}: non-positive or missing amplitudes")
            continue
        dev = float(np.max(np.abs(a / a.mean() - 1)))
        if dev > max_rel_deviation:
            problems.append(f"{name}: claw {c}: amplitude varies by {100 * dev:.0f} % over the sweep (> {100 * max_rel_deviation:g} %)")
    want = _quantity(summary, "transmission.output_amplitude_mm")
    if want is not None and not np.isclose(float(df["amplitude_mm"].mean()), float(want), rtol=rel_tol):
        problems.append(f"{name}: mean amplitude {df['amplitude_mm'].mean():.3g} mm differs from summary {float(want):.3g} mm")
    return problems


# --------------------------------------------------------------------------- friction


def check_friction(
    csv: TableLike, summary: Mapping[str, Any] | None = None, rel_tol: float = 0.05, window: int = 1
) -> list[str]:
    """Friction panel CSV: every marked peak lies on the trace and is its maximum within
    ±``window`` samples, or, in a panel with ``window`` rows (start times of the drive
    periods the self-pull estimator took its maxima from), the maximum of its period with
    one peak per period; the stopping fit is non-decreasing, its deceleration segment has
    a constant second derivative (cruise and rest allowed before/after) and the data
    follow it; with ``summary``: mean peak
    forces equal ``friction.drag_peak_force_mN`` / ``friction.self_pull_peak_force_mN``
    and the fitted deceleration / g equals ``friction.mu_minus`` within ``rel_tol``."""
    name = _name(csv)
    df = _table(csv)
    problems: list[str] = []
    for panel, key in (("a", "friction.drag_peak_force_mN"), ("b", "friction.self_pull_peak_force_mN")):
        tr = df[(df["panel"] == panel) & (df["series"] == "trace")].sort_values("time_s")
        pk = df[(df["panel"] == panel) & (df["series"] == "peak")]
        t, y = tr["time_s"].to_numpy(float), tr["force_mN"].to_numpy(float)
        if len(pk) == 0 or t.size == 0:
            problems.append(f"{name}: panel {panel}: no trace or no peaks")
            continue
        idx = np.clip(np.searchsorted(t, pk["time_s"].to_numpy(float)), 0, t.size - 1)
        on = np.isclose(t[idx], pk["time_s"].to_numpy(float), atol=1e-9) & np.isclose(y[idx], pk["force_mN"].to_numpy(float), rtol=1e-6, atol=1e-9)
        wins = np.sort(df.loc[(df["panel"] == panel) & (df["series"] == "window"), "time_s"].to_numpy(float))
        if wins.size:  # per-period maxima: each peak is the maximum of its drive-period window
            k_pk = np.searchsorted(wins, pk["time_s"].to_numpy(float), side="right") - 1
            k_tr = np.searchsorted(wins, t, side="right") - 1
            wmax = pd.Series(y).groupby(k_tr).max()
            best = np.array([wmax.get(k, np.nan) for k in k_pk])
            top = (k_pk >= 0) & np.isclose(y[idx], best, rtol=0, atol=1e-9)
            bad = ~(on & top)
            one = np.bincount(k_pk[k_pk >= 0], minlength=wins.size)
            if bad.any():
                problems.append(f"{name}: panel {panel}: {int(bad.sum())} of {bad.size} marked peaks are not the maximum of their drive period")
            if np.any(one > 1):
                problems.append(f"{name}: panel {panel}: {int(np.sum(one > 1))} drive period(s) with more than one marked peak")
        else:
            win = np.lib.stride_tricks.sliding_window_view(np.pad(y, window, constant_values=-np.inf), 2 * window + 1)
            local_max = win[idx].max(axis=1) <= y[idx] + 1e-9
            bad = ~(on & local_max)
            if bad.any():
                problems.append(f"{name}: panel {panel}: {int(bad.sum())} of {bad.size} marked peaks are not local maxima of the trace")
        want = _quantity(summary, key)
        mrow = df[(df["panel"] == panel) & (df["series"] == "mean_peak")]
        shown = float(mrow["force_mN"].iloc[0]) if len(mrow) else float(pk["force_mN"].mean())
        if want is not None and not np.isclose(shown, float(want), rtol=rel_tol):
            problems.append(f"{name}: panel {panel}: mean peak {shown:.3g} mN differs from summary {key} = {float(want):.3g} mN")
    c = df[df["panel"] == "c"]
    d = c[c["series"] == "data"].sort_values("time_s")
    fit = c[c["series"] == "fit"].sort_values("time_s")
    if len(fit) < 5:
        return problems + [f"{name}: panel c: no stopping fit"]
    tf, xf = fit["time_s"].to_numpy(float), fit["position_mm"].to_numpy(float)
    if np.any(np.diff(xf) < -1e-9):
        problems.append(f"{name}: stopping fit moves backwards")
    acc = np.gradient(np.gradient(xf, tf), tf)
    scale = float(np.max(-acc)) if acc.size else 0.0
    dec = -acc > 0.05 * scale
    # interior of the deceleration segment: drop 4 samples at each corner (the double
    # gradient smears a corner over +-2 samples, and the corner falls between samples)
    inner = dec.copy()
    for k in range(1, 5):
        inner &= np.roll(dec, k) & np.roll(dec, -k)
    inner[:4] = inner[-4:] = False
    if not scale > 0 or inner.sum() < 3:
        problems.append(f"{name}: stopping fit has no deceleration segment")
    else:
        a = -acc[inner]
        decel = float(np.median(a))
        if np.ptp(a) > 0.05 * decel:
            problems.append(f"{name}: stopping fit deceleration is not constant ({a.min():.4g}-{a.max():.4g} mm/s^2)")
        if np.any(acc[4:-4] > 0.05 * scale):
            problems.append(f"{name}: stopping fit accelerates")
        mu = _quantity(summary, "friction.mu_minus")
        if mu is not None and not np.isclose(decel / G_MM_S2, float(mu), rtol=rel_tol):
            problems.append(f"{name}: stopping fit deceleration / g = {decel / G_MM_S2:.3g} differs from summary mu_minus = {float(mu):.3g}")
    if len(d):
        xd = np.interp(d["time_s"].to_numpy(float), tf, xf)
        rms = float(np.sqrt(np.mean((d["position_mm"].to_numpy(float) - xd) ** 2)))
        if rms > 0.05 * max(np.ptp(xf), 1e-12):
            problems.append(f"{name}: stopping data are {rms:.3g} mm RMS from the fit (> 5 % of travel)")
    return problems


# --------------------------------------------------------------------------- model


def check_model_sweeps(csv: TableLike, rel_tol: float = 1e-6) -> list[str]:
    """Fig. 10(d) CSV: speeds finite and non-negative; in the deterministic sweep the
    speed does not increase with gamma at any frequency (more resistance, slower)."""
    name = _name(csv)
    df = _table(csv)
    problems: list[str] = []
    sw = df[df["panel"].astype(str).str.startswith("d")]
    if len(sw) == 0:
        return [f"{name}: no model sweeps"]
    v = sw["mean_speed_mm_s"].to_numpy(float)
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        problems.append(f"{name}: sweep speeds non-finite or negative")
    det = sw[sw["panel"] == "d1"].pivot_table(index="frequency_hz", columns="gamma", values="mean_speed_mm_s").sort_index(axis=1)
    if det.shape[1] >= 2:
        dv = np.diff(det.to_numpy(float), axis=1)
        if np.any(dv > rel_tol * np.nanmax(np.abs(det.to_numpy(float)))):
            problems.append(f"{name}: deterministic speed increases with gamma at some frequency")
    for p in ("d2", "d3"):
        if not (sw["panel"] == p).any():
            problems.append(f"{name}: panel {p} empty")
    return problems
