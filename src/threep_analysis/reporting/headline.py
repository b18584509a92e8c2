"""Headline table: each number the paper reports beside the pipeline's estimate and 95 % CI.

For virtual-lab datasets the truth (the lab's noise-free value, ``quantities`` of the truth
file, same keys as ``summary.json``) is put beside them. The truth is only displayed and
compared here; no estimate is ever computed from it. An estimate whose CI excludes the
paper's value or the truth is marked. Also lists the excluded trials with their reasons
and the stages' notes.

Paper values are from the text of Zhou & Gravish (2020), sections 2-3 (see ``PAPER``).

Command line (the workflow's ``headline`` rule)::

    python -m threep_analysis.reporting --summary results/demo/summary.json \\
        --stages results/demo/*/*.json --truth data/truth/demo.json \\
        --html results/demo/report/headline.html --csv results/demo/report/headline.csv
"""

from __future__ import annotations

import argparse
import html
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import pandas as pd

from threep_analysis.atomic import write_csv, write_text
from threep_analysis.io.errors import DataError
from threep_analysis.reporting.frontpage import render_gap_html, render_overlay_html

CheckKind = Literal["equal", "positive", "contains"]


@dataclass(frozen=True)
class PaperCheck:
    """One comparison against a paper value.

    ``equal``: the estimate's CI must contain ``value``; ``positive``: the paper claims an
    increase, the CI must not lie entirely at or below 0; ``contains``: the estimated list
    (e.g. dip frequencies) must contain ``value`` within ``tol``.
    """

    kind: CheckKind
    value: float
    label: str
    tol: float = 0.5


@dataclass(frozen=True)
class PaperRow:
    """A reported number of the paper and where the pipeline's estimate lives.

    ``component`` selects inside a summary entry: ``None`` for a scalar value, an ``int``
    index into a list value (its CI is the same index of ``ci95``), a ``str`` key of a
    dict value (its CI is ``ci95[key]``), or ``"*"`` for a list shown whole (no CI).
    """

    section: str
    quantity: str
    key: str
    component: str | int | None
    units: str
    paper: str
    checks: tuple[PaperCheck, ...]


def _eq(value: float, label: str | None = None) -> tuple[PaperCheck, ...]:
    return (PaperCheck("equal", value, label or f"{value:g}"),)


#: The paper's reported numbers, in the order of the paper (sections 2.2, 3.1-3.5).
PAPER: tuple[PaperRow, ...] = (
    PaperRow("Transmission", "effective length ratio L_eff/L", "transmission.effective_length_ratio",
             None, "1", "0.6", _eq(0.6)),
    PaperRow("Transmission", "output amplitude slope vs frequency",
             "transmission.amplitude_flatness", None, "1/(100 Hz)", "flat from 10 to 250 Hz (0)",
             _eq(0.0, "0 (flat)")),
    PaperRow("Friction", "drag peak force", "friction.drag_peak_force_mN", None, "mN",
             "21.1 \u00b1 3.4", _eq(21.1)),
    PaperRow("Friction", "self-pull peak force", "friction.self_pull_peak_force_mN", None, "mN",
             "47 \u00b1 18", _eq(47.0)),
    PaperRow("Friction", "\u00b5+ (propulsive friction coefficient)", "friction.mu_plus", None,
             "1", "9.6", _eq(9.6)),
    PaperRow("Friction", "\u00b5\u2212 (resistive friction coefficient)", "friction.mu_minus",
             None, "1", "0.33", _eq(0.33)),
    PaperRow("Friction", "resistive force \u00b5\u2212 m g", "friction.resistive_force_mN", None,
             "mN", "1.62", _eq(1.62)),
    PaperRow("Friction", "force ratio \u00b5+/\u00b5\u2212", "friction.force_asymmetry_ratio",
             None, "1", "\u2248 40 (text); 9.6/0.33 \u2248 29",
             (PaperCheck("equal", 40.0, "40"), PaperCheck("equal", 9.6 / 0.33, "29.1"))),
    PaperRow("Locomotion", "first speed breakpoint", "locomotion.breakpoints_hz", 0, "Hz",
             "\u2248 100", _eq(100.0)),
    PaperRow("Locomotion", "second speed breakpoint", "locomotion.breakpoints_hz", 1, "Hz",
             "\u2248 170", _eq(170.0)),
    PaperRow("Locomotion", "maximum speed", "locomotion.max_speed_mm_s", None, "mm/s",
             "434 (free run, 250 Hz)", _eq(434.0)),
    PaperRow("Locomotion", "narrow-band speed dip", "locomotion.dip_frequencies_hz", "*", "Hz",
             "50 (body resonance)", (PaperCheck("contains", 50.0, "50 Hz"),)),
    PaperRow("Locomotion", "vertical sd vs frequency (slope)",
             "locomotion.vertical_sd_slope_mm_per_hz", None, "mm/Hz", "increases linearly (> 0)",
             (PaperCheck("positive", 0.0, "> 0"),)),
    PaperRow("Claws", "P_forward", "claws.p_forward", None, "1", "0.559", _eq(0.559)),
    # P_backward = 1 - P_forward - P_stick shares a and b with P_stick: shown once
    PaperRow("Claws", "P_stick a = P_backward a (shared)", "claws.p_stick", "a", "1", "0.388",
             _eq(0.388)),
    PaperRow("Claws", "P_stick b = P_backward b (shared)", "claws.p_stick", "b_per_hz", "1/Hz",
             "0.015", _eq(0.015)),
    PaperRow("Claws", "P_stick c (a e^(\u2212b f) + c)", "claws.p_stick", "c", "1", "0.024",
             _eq(0.024)),
    PaperRow("Claws", "P_backward c (\u2212a e^(\u2212b f) + c)", "claws.p_backward", "c", "1",
             "0.417", _eq(0.417)),
)


@dataclass(frozen=True)
class PracticalTolerance:
    """How large a difference must be to matter physically, in the row's units.

    A CI that excludes a value but lies within ``value +- tol`` is a statistically clear
    and physically negligible difference; ``why`` says where the tolerance comes from.
    """

    tol: float
    why: str


#: Practical tolerances, per summary key (``key`` or ``key:component``). The one place
#: where they are defined; only quantities whose paper value is itself approximate or a
#: qualitative claim ("flat", "0.6", "~100 Hz") have one; the others are judged by their
#: CI alone.
PRACTICAL_TOLERANCE: dict[str, PracticalTolerance] = {
    "transmission.amplitude_flatness": PracticalTolerance(
        0.01, "1 % amplitude change per 100 Hz: at most 2.4 % over 10-250 Hz, below the "
        "trial-to-trial speed sd; the paper's claim is 'flat'"),
    "transmission.effective_length_ratio": PracticalTolerance(
        0.05, "the paper gives L_eff/L = 0.6 to one digit"),
    "locomotion.breakpoints_hz:0": PracticalTolerance(
        10.0, "the paper's 10 Hz frequency step; it gives the breakpoint as approximate"),
    "locomotion.breakpoints_hz:1": PracticalTolerance(
        10.0, "the paper's 10 Hz frequency step; it gives the breakpoint as approximate"),
}


def practical_tolerance(spec: PaperRow) -> PracticalTolerance | None:
    """The practical tolerance of a row (``PRACTICAL_TOLERANCE``), or ``None``."""
    if spec.component is not None and spec.component != "*":
        hit = PRACTICAL_TOLERANCE.get(f"{spec.key}:{spec.component}")
        if hit is not None:
            return hit
    return PRACTICAL_TOLERANCE.get(spec.key)


def practical_verdict(lo: float, hi: float, value: float, tol: float) -> str:
    """``negligible`` when the CI lies within ``value +- tol``, ``relevant`` when it lies
    entirely outside, ``undecided`` otherwise; empty without a CI or value."""
    if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(value)):
        return ""
    if value - tol <= lo and hi <= value + tol:
        return "negligible"
    if hi < value - tol or lo > value + tol:
        return "relevant"
    return "undecided"


COLUMNS = ["section", "quantity", "key", "component", "units", "paper", "estimate",
           "estimate_text", "ci95_low", "ci95_high", "sd", "n_trials", "truth", "truth_text",
           "vs_paper", "paper_excluded", "vs_truth", "truth_excluded", "practical_tol",
           "paper_practical", "truth_practical", "truth_minus_paper"]


def _num(x: Any) -> float:
    """A finite float, or NaN for anything else (None, lists, strings, inf)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return math.nan
    x = float(x)
    return x if math.isfinite(x) else math.nan


def fmt(x: float) -> str:
    """Four significant digits; an em dash for NaN."""
    if not math.isfinite(x):
        return "\u2014"
    return f"{x:.4g}"


def _pick(value: Any, component: str | int | None) -> Any:
    if component is None or component == "*":
        return value
    if isinstance(component, int):
        return value[component] if isinstance(value, list) and len(value) > component else None
    return value.get(component) if isinstance(value, dict) else None


def _ci(entry: dict, component: str | int | None) -> tuple[float, float]:
    ci = _pick(entry.get("ci95"), component) if component != "*" else None
    if isinstance(ci, list) and len(ci) == 2:
        lo, hi = _num(ci[0]), _num(ci[1])
        if math.isfinite(lo) and math.isfinite(hi):
            return min(lo, hi), max(lo, hi)
    return math.nan, math.nan


def _list_text(values: Any) -> str:
    vals = [fmt(_num(v)) for v in values] if isinstance(values, list) else []
    return ", ".join(vals) if vals else "none"


def _check_paper(check: PaperCheck, est: float, lo: float, hi: float, listed: Any) -> tuple[str, bool]:
    """(text, excluded) of one paper comparison."""
    if check.kind == "contains":
        vals = [_num(v) for v in listed] if isinstance(listed, list) else []
        if any(abs(v - check.value) <= check.tol for v in vals):
            return f"found {check.label}", False
        return f"MISSING {check.label}", True
    if not math.isfinite(lo):
        return "no CI", False
    if check.kind == "positive":
        if hi <= 0:
            return "EXCLUDES (CI \u2264 0)", True
        return ("consistent (CI > 0)", False) if lo > 0 else ("CI includes 0", False)
    if lo <= check.value <= hi:
        return "consistent", False
    return "EXCLUDES", True


def _row(spec: PaperRow, summary_q: dict, truth_q: dict | None) -> dict:
    entry = summary_q.get(spec.key)
    out: dict[str, Any] = {
        "section": spec.section, "quantity": spec.quantity, "key": spec.key,
        "component": "" if spec.component is None else str(spec.component),
        "units": spec.units, "paper": spec.paper, "estimate": math.nan,
        "estimate_text": "not estimated", "ci95_low": math.nan, "ci95_high": math.nan,
        "sd": math.nan, "n_trials": math.nan, "truth": math.nan, "truth_text": "",
        "vs_paper": "not estimated", "paper_excluded": False, "vs_truth": "",
        "truth_excluded": False, "practical_tol": math.nan, "paper_practical": "",
        "truth_practical": "", "truth_minus_paper": math.nan,
    }
    tol = practical_tolerance(spec)
    if tol is not None:
        out["practical_tol"] = tol.tol
    equal = [c for c in spec.checks if c.kind == "equal"]
    listed = None
    if isinstance(entry, dict) and _pick(entry.get("value"), spec.component) is not None:
        raw = _pick(entry.get("value"), spec.component)
        if spec.component == "*":
            listed = raw
            out["estimate_text"] = _list_text(raw)
        else:
            out["estimate"] = _num(raw)
            out["estimate_text"] = fmt(out["estimate"])
        out["ci95_low"], out["ci95_high"] = _ci(entry, spec.component)
        if spec.component is None:
            out["sd"] = _num(entry.get("sd"))
        out["n_trials"] = _num(entry.get("n_trials"))
        results = [_check_paper(c, out["estimate"], out["ci95_low"], out["ci95_high"], listed)
                   for c in spec.checks]
        if len(results) == 1:
            out["vs_paper"] = results[0][0]
        elif len({t for t, _ in results}) == 1:
            out["vs_paper"] = f"{results[0][0]}: " + ", ".join(c.label for c in spec.checks)
        else:
            out["vs_paper"] = "; ".join(f"{t} {c.label}" for (t, _), c in zip(results, spec.checks, strict=True))
        out["paper_excluded"] = any(x for _, x in results)
        if tol is not None and len(equal) == 1:
            out["paper_practical"] = practical_verdict(out["ci95_low"], out["ci95_high"],
                                                       equal[0].value, tol.tol)
    if truth_q is not None and spec.key in truth_q:
        traw = _pick(truth_q[spec.key], spec.component)
        if spec.component == "*":
            out["truth_text"] = _list_text(traw)
            if listed is not None:
                same = sorted(_num(v) for v in listed) == sorted(_num(v) for v in traw or [])
                out["vs_truth"] = "same" if same else "DIFFERS"
                out["truth_excluded"] = not same
        else:
            out["truth"] = _num(traw)
            out["truth_text"] = fmt(out["truth"]) if math.isfinite(out["truth"]) else "undefined"
            lo, hi = out["ci95_low"], out["ci95_high"]
            if not math.isfinite(out["truth"]) or entry is None:
                out["vs_truth"] = ""
            elif not math.isfinite(lo):
                out["vs_truth"] = "no CI"
            elif lo <= out["truth"] <= hi:
                out["vs_truth"] = "consistent"
            else:
                out["vs_truth"] = "EXCLUDES"
                out["truth_excluded"] = True
            if tol is not None:
                out["truth_practical"] = practical_verdict(lo, hi, out["truth"], tol.tol)
            if equal and math.isfinite(out["truth"]):
                out["truth_minus_paper"] = out["truth"] - equal[0].value
    return out


def build_headline(summary: dict, truth: dict | None = None,
                   rows: Sequence[PaperRow] = PAPER) -> pd.DataFrame:
    """The headline table, one row per reported paper number (columns ``COLUMNS``).

    ``summary`` is the parsed ``summary.json`` (``quantities`` {key: {value, ci95, ...}});
    ``truth`` the parsed virtual-lab truth file (its ``quantities`` use the same keys with
    the noise-free value) or ``None`` for real data. Values keep the summary's units (see
    each row's ``units``). A quantity missing from the summary is ``not estimated``; a
    CI that does not contain the paper value (or the truth) sets ``paper_excluded``
    (``truth_excluded``). Estimates without a CI are never marked, they say ``no CI``.
    """
    q = summary.get("quantities")
    if not isinstance(q, dict):
        raise DataError("summary: 'quantities' missing or not an object")
    tq = None
    if truth is not None:
        tq = truth.get("quantities")
        if not isinstance(tq, dict):
            raise DataError("truth: 'quantities' missing or not an object")
    return pd.DataFrame([_row(r, q, tq) for r in rows], columns=COLUMNS)


_CSS = """
.threep-headline{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;color:#111;
  background:#fff;padding:.5rem;max-width:72rem;box-sizing:border-box}
.threep-headline h2{font-size:1.15rem;margin:.2rem 0 .4rem}
.threep-headline h3{font-size:1rem;margin:.8rem 0 .3rem}
.threep-headline p,.threep-headline li{font-size:.85rem;margin:.2rem 0}
.threep-headline table{border-collapse:collapse;font-size:.8rem;margin:.3rem 0;width:100%;
  max-width:100%}
.threep-headline th,.threep-headline td{border:1px solid #bbb;padding:.15rem .35rem;
  text-align:left;vertical-align:top;overflow-wrap:break-word}
.threep-headline th{background:#e8e8e8}
.threep-headline td.num{text-align:right;font-variant-numeric:tabular-nums}
.threep-headline tr.sec td{background:#f3f3f3;font-weight:600}
.threep-headline .excl{background:#fdb863;font-weight:700}
.threep-headline .nil{background:#fff3c4}
.threep-headline .warn{background:#fff3c4;font-weight:700}
.threep-headline .ok{color:#1b5e20}
.threep-headline .sub{display:block;font-weight:400;font-size:.72rem;color:#333}
.threep-headline td.q .sub,.threep-headline .block td .sub{display:inline}
.threep-headline .badge{padding:0 .35rem;border-radius:.2rem}
.threep-headline .block{border:1px solid #ccc;border-radius:.3rem;padding:.2rem .6rem;
  margin:.4rem 0}
.threep-headline p.src{font-size:.75rem;color:#444}
.threep-headline code::before,.threep-headline code::after{content:none}
.prose:has(.threep-headline){max-width:72rem}
.h-screen.overflow-auto:has(.threep-headline){align-items:flex-start;justify-content:flex-start}
"""


def _esc(s: str) -> str:
    return html.escape(s, quote=True)


def _status_cell(text: str, excluded: bool, sub: str = "", nil: bool = False) -> str:
    """A comparison cell; ``sub`` is a second, explaining line; ``nil`` marks a difference
    that is statistically clear but within the practical tolerance."""
    extra = f'<span class="sub">{_esc(sub)}</span>' if sub else ""
    if not text:
        return f'<td class="st">\u2014{extra}</td>'
    if excluded:
        cls = "st nil" if nil else "st excl"
        return f'<td class="{cls}">\u2717 {_esc(text)}{extra}</td>'
    if text.startswith(("consistent", "found", "same")):
        return f'<td class="st ok">\u2713 {_esc(text)}{extra}</td>'
    return f'<td class="st">{_esc(text)}{extra}</td>'


def _practical_sub(verdict: str, tol: float, units: str) -> str:
    if not verdict:
        return ""
    u = "" if units == "1" else f" {units}"
    what = {"negligible": "physically negligible", "relevant": "physically relevant",
            "undecided": "practically undecided"}.get(verdict, verdict)
    return f"practical \u00b1{fmt(tol)}{u}: {what}"


def _diff_text(d: float, paper: float) -> str:
    if not math.isfinite(d):
        return "\u2014"
    rel = f" ({100 * d / paper:+.1f} %)" if paper else ""
    return f"{d:+.4g}{rel}"


def render_headline_html(table: pd.DataFrame, dataset: str, truth_source: str | None = None,
                         excluded_trials: Sequence[dict] = (), notes: Sequence[str] = (),
                         blocks: Sequence[str] = ()) -> str:
    """A standalone HTML page (also embeddable as a fragment) of the headline table.

    Styles are scoped to ``.threep-headline`` so the page can be inserted into the
    Snakemake report's front page; two rules act only there (``:has(.threep-headline)``):
    they widen the description column and top-align its scroll container, whose centring
    would otherwise hide the top of a page taller than the window. Tables take the
    container's width and wrap their cells, so they never force a horizontal scroll. The
    text is pure ASCII (non-ASCII as character references) so any reader decodes it the
    same way. ``truth_source`` names the truth file; ``None`` drops the truth columns.
    ``blocks`` are HTML fragments shown above the table (:mod:`.frontpage`).
    """
    has_truth = truth_source is not None
    head = ["quantity", "units", "paper", "estimate", "95 % CI", "n", "vs paper"]
    if has_truth:
        head += ["truth", "truth \u2212 paper", "vs truth"]
    lines = ["<!DOCTYPE html>", '<meta charset="utf-8">',
             f"<title>Headline numbers: {_esc(dataset)}</title>", f"<style>{_CSS}</style>",
             '<section class="threep-headline" id="threep-headline">']
    lines += list(blocks)
    lines.append(f"<h2>Headline numbers: paper vs pipeline, dataset <code>{_esc(dataset)}"
                 "</code></h2>")
    n_paper = int(table["paper_excluded"].sum())
    n_truth = int(table["truth_excluded"].sum())
    n_est = int((table["estimate_text"] != "not estimated").sum())
    nil = table["paper_excluded"] & (table["paper_practical"] == "negligible")
    summary_line = (f"{n_est} of {len(table)} reported numbers estimated (parameters shared "
                    f"between curves counted once); the 95 % CI excludes the paper value for "
                    f"{n_paper}")
    if int(nil.sum()):
        summary_line += f" ({int(nil.sum())} of them by a physically negligible difference)"
    if has_truth:
        lab = table["paper_excluded"] & ~table["truth_excluded"] & table["truth"].notna()
        summary_line += (f" and the truth for {n_truth}. For {int(lab.sum())} of the {n_paper}, "
                         "the CI contains the virtual lab's own truth, which itself differs "
                         "from the paper (column truth \u2212 paper): the lab, not the "
                         "estimate, departs from the paper there")
        lines.append(f"<p>Truth (virtual lab, noise-free value): <code>{_esc(truth_source)}"
                     "</code>. Marked \u2717: CI excludes the value compared with; pale: the "
                     "difference is within the quantity's practical tolerance.</p>")
    else:
        lines.append("<p>No truth file for this dataset (real data). Marked \u2717: CI excludes "
                     "the paper value; pale: the difference is within the quantity's practical "
                     "tolerance.</p>")
    lines.append(f"<p>{_esc(summary_line)}.</p>")
    lines.append('<table class="headline"><thead><tr>'
                 + "".join(f"<th>{_esc(h)}</th>" for h in head) + "</tr></thead><tbody>")
    section = None
    for r in table.itertuples(index=False):
        if r.section != section:
            section = r.section
            lines.append(f'<tr class="sec"><td colspan="{len(head)}">{_esc(section)}</td></tr>')
        ci = (f"[{fmt(r.ci95_low)}, {fmt(r.ci95_high)}]" if math.isfinite(r.ci95_low)
              else "\u2014")
        est = r.estimate_text + (f" (sd {fmt(r.sd)})" if math.isfinite(r.sd) else "")
        n = str(int(r.n_trials)) if math.isfinite(r.n_trials) else "\u2014"
        truth_ok = has_truth and math.isfinite(r.truth) and not r.truth_excluded \
            and r.vs_truth == "consistent"
        sub = (_practical_sub(r.paper_practical, r.practical_tol, r.units)
               if r.paper_excluded else "")
        if r.paper_excluded and truth_ok:
            sub = "; ".join(x for x in (sub, "the CI contains the lab truth, which differs "
                                        "from the paper") if x)
        cells = [f'<td class="q" title="{_esc(r.key + ("." + r.component if r.component else ""))}">'
                 f"{_esc(r.quantity)}</td>", f"<td>{_esc(r.units)}</td>",
                 f"<td>{_esc(r.paper)}</td>", f'<td class="num">{_esc(est)}</td>',
                 f'<td class="num">{_esc(ci)}</td>', f'<td class="num">{n}</td>',
                 _status_cell(r.vs_paper, bool(r.paper_excluded), sub,
                              r.paper_practical == "negligible")]
        if has_truth:
            paper_v = (r.truth - r.truth_minus_paper) if math.isfinite(r.truth_minus_paper) \
                else math.nan
            cells += [f'<td class="num">{_esc(r.truth_text or chr(0x2014))}</td>',
                      f'<td class="num">{_esc(_diff_text(r.truth_minus_paper, paper_v))}</td>',
                      _status_cell(r.vs_truth, bool(r.truth_excluded),
                                   _practical_sub(r.truth_practical, r.practical_tol, r.units)
                                   if r.truth_excluded else "",
                                   r.truth_practical == "negligible")]
        lines.append("<tr>" + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    tols = [(r.quantity, r.practical_tol) for r in table.itertuples(index=False)
            if math.isfinite(r.practical_tol)]
    if tols:
        why = {practical_tolerance(spec).why for spec in PAPER if practical_tolerance(spec)}
        lines.append("<p>Practical tolerances (a CI inside paper \u00b1 tolerance is a "
                     "physically negligible difference, however clear statistically): "
                     + _esc("; ".join(f"{q} \u00b1{fmt(t)}" for q, t in tols)) + ". Why: "
                     + _esc("; ".join(sorted(why))) + ".</p>")
    lines.append("<p>P_backward = 1 \u2212 P_forward \u2212 P_stick: its a and b are P_stick's "
                 "(one parameter each, shown once); only c is its own.</p>")
    lines.append(f"<h3>Excluded trials ({len(excluded_trials)})</h3>")
    if excluded_trials:
        lines.append("<table><thead><tr><th>trial</th><th>stage</th><th>reason</th></tr></thead>"
                     "<tbody>")
        for e in excluded_trials:
            lines.append(f"<tr><td>{_esc(str(e.get('trial', '')))}</td>"
                         f"<td>{_esc(str(e.get('stage', '')))}</td>"
                         f"<td>{_esc(str(e.get('reason', '')))}</td></tr>")
        lines.append("</tbody></table>")
    else:
        lines.append("<p>None.</p>")
    lines.append(f"<h3>Notes ({len(notes)})</h3>")
    if notes:
        lines.append("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in notes) + "</ul>")
    else:
        lines.append("<p>None.</p>")
    lines.append("</section>")
    text = "\n".join(lines) + "\n"
    return text.encode("ascii", "xmlcharrefreplace").decode("ascii")


def _read_json(path: Path, what: str) -> dict:
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: line {exc.lineno}, column {exc.colno}: {what} is not JSON "
                        f"({exc.msg})") from None
    if not isinstance(obj, dict):
        raise DataError(f"{path}: {what} must be a JSON object")
    return obj


STAGE_OF_KEY: dict[str, str] = {"friction.mu_minus": "stopping",
                                 "friction.resistive_force_mN": "stopping"}
"""Stage that estimates a key, where it is not the key's prefix."""
STAGE_NEEDS: dict[str, str] = {
    "transmission": "transmission bench or sweep tests", "friction": "drag or self-pull tests",
    "stopping": "stopping tests", "locomotion": "locomotion trials",
    "claws": "locomotion trials"}
"""What a stage needs in trials.csv, for the reason of a quantity not estimated."""


def explain_missing(table: pd.DataFrame, stages: dict[str, list[str]]) -> pd.DataFrame:
    """Give every ``not estimated`` row its reason in ``vs_paper``: the dataset has no
    trials of that kind (its stage did not run: ``stages`` {stage: notes} lacks it), or the
    stage ran and its notes say why (listed under Notes)."""
    t = table.copy()
    for i, key in t["key"].items():
        if t.at[i, "estimate_text"] != "not estimated":
            continue
        stage = STAGE_OF_KEY.get(key, key.split(".")[0])
        if stage not in stages:
            why = f"no {STAGE_NEEDS.get(stage, stage)} in this dataset"
        elif stages[stage]:
            why = f"see the {stage} notes"
        else:
            why = f"the {stage} stage did not estimate it"
        t.at[i, "vs_paper"] = f"not estimated: {why}"
    return t


def write_headline(summary_path: str | Path, html_path: str | Path, csv_path: str | Path,
                   stage_paths: Sequence[str | Path] = (), truth_path: str | Path | None = None,
                   dataset: str | None = None, gap_path: str | Path | None = None,
                   overlay_path: str | Path | None = None) -> pd.DataFrame:
    """Write ``headline.html`` and ``headline.csv`` atomically; return the table.

    ``stage_paths`` are the stages' JSON files; their ``notes`` (prefixed by the stage)
    are listed, as are ``summary.json``'s ``excluded_trials``. ``truth_path`` is read only
    when given (the workflow passes it when ``<truth_dir>/<dataset>.json`` exists).
    ``dataset`` defaults to the name of the summary's folder. ``gap_path``
    (``gap/report.json``) and ``overlay_path`` (``model/overlay/params.json``) add the gap
    verdict and the model fit above the table when given (:mod:`.frontpage`).
    """
    summary_path = Path(summary_path)
    summary = _read_json(summary_path, "summary")
    truth = _read_json(Path(truth_path), "truth file") if truth_path else None
    try:
        table = build_headline(summary, truth)
    except DataError as exc:
        src = truth_path if truth is not None and "truth" in str(exc) else summary_path
        raise DataError(f"{src}: {exc}") from None
    notes = list(summary.get("notes") or [])
    stages: dict[str, list[str]] = {}
    for p in stage_paths:
        part = _read_json(Path(p), "stage output")
        stage = part.get("stage", Path(p).stem)
        stages[stage] = list(part.get("notes") or [])
        notes += [f"{stage}: {n}" for n in part.get("notes") or [] if f"{stage}: {n}" not in notes]
    if stage_paths:  # which stages ran is known only from their files
        table = explain_missing(table, stages)
    excluded = summary.get("excluded_trials") or []
    if not isinstance(excluded, list):
        raise DataError(f"{summary_path}: 'excluded_trials' must be a list")
    name = dataset or summary_path.parent.name
    blocks = []
    if gap_path:
        blocks.append(render_gap_html(_read_json(Path(gap_path), "gap report")))
    if overlay_path:
        try:
            blocks.append(render_overlay_html(_read_json(Path(overlay_path), "overlay params")))
        except DataError as exc:
            raise DataError(f"{overlay_path}: {exc}") from None
    write_text(html_path, render_headline_html(table, name, Path(truth_path).name if truth else None,
                                               excluded, notes, blocks))
    write_csv(csv_path, table)
    return table


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; exit code 2 with one line per problem on bad input, 3 when an output
    cannot be written."""
    from threep_analysis.atomic import EXIT_CANNOT_WRITE, WriteError

    ap = argparse.ArgumentParser(prog="python -m threep_analysis.reporting",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--summary", required=True, type=Path)
    ap.add_argument("--stages", nargs="*", default=[], type=Path)
    ap.add_argument("--truth", type=Path, default=None)
    ap.add_argument("--html", required=True, type=Path)
    ap.add_argument("--csv", required=True, type=Path)
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--gap", type=Path, default=None, help="gap/report.json (verdict block)")
    ap.add_argument("--overlay", type=Path, default=None,
                    help="model/overlay/params.json (model fit block)")
    a = ap.parse_args(argv)
    try:
        t = write_headline(a.summary, a.html, a.csv, a.stages, a.truth, a.dataset, a.gap,
                           a.overlay)
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except WriteError as exc:  # disk full, read-only folder: nothing partial was left
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CANNOT_WRITE
    print(f"headline: {len(t)} rows, {int(t['paper_excluded'].sum())} exclude the paper value, "
          f"{int(t['truth_excluded'].sum())} the truth -> {a.html}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
