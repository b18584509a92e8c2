"""Front-page blocks beside the headline table: the gap diagnosis verdict and the model fit.

Both are rendered from the stage outputs as they are, generically: the gap block shows
whatever ``status``, ``effects``, ``selected``, gap-closure and residual-location fields
``gap/report.json`` has (any status string, any subsystem, any observable under
``where``), so new statuses need no change here. The overlay block shows the fitted
parameters of ``model/overlay/params.json`` with their CIs and flags a parameter at its
bound; the bounds are read from that file (the fit defines them,
``threep_analysis.model.overlay.DEFAULT_BOUNDS``), never repeated here.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

from threep_analysis.io.errors import DataError
from threep_analysis.model.params import (
    PAPER_AMPLITUDE_MM,
    PAPER_FORCE_SCALE_HZ,
    a_plus_from_force_scale,
)

#: How each overlay parameter is named on the front page (symbol, meaning).
OVERLAY_LABELS: dict[str, tuple[str, str]] = {
    "a_plus_mm_s2": ("F+max/m", "maximum propulsive acceleration, A (2\u03c0 f_c)\u00b2"),
    "force_scale_hz": ("f_c", "force scale: F+max/m = A (2\u03c0 f_c)\u00b2"),
    "gamma": ("\u03b3", "braking bound |F\u2212max| / |F+max|"),
    "beta": ("\u03b2", "thrust left to a slipping claw, F+max,low / F+max,high"),
}
#: Paper values of the overlay parameters (section 4: F+max = A (2 pi f_c)^2 with the
#: paper's A and f_c, from :mod:`threep_analysis.model.params`; gamma is swept, beta = 0.3
#: in Fig. 10c).
OVERLAY_PAPER: dict[str, str] = {
    "a_plus_mm_s2": f"{a_plus_from_force_scale(PAPER_FORCE_SCALE_HZ, PAPER_AMPLITUDE_MM):.2g} "
                    f"(A = {PAPER_AMPLITUDE_MM:g} mm, f_c = {PAPER_FORCE_SCALE_HZ:g} Hz)",
    "force_scale_hz": f"{PAPER_FORCE_SCALE_HZ:g}", "gamma": "0 to 1 (swept)",
    "beta": "0.3 (Fig. 10c)"}


def _esc(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _f(x: Any) -> str:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(float(x)):
        return "\u2014"
    return f"{float(x):.4g}"


def _ci_text(ci: Any) -> str:
    if isinstance(ci, Sequence) and not isinstance(ci, str) and len(ci) == 2:
        if all(isinstance(v, int | float) and math.isfinite(float(v)) for v in ci):
            return f"[{_f(ci[0])}, {_f(ci[1])}]"
    return "\u2014"


def _pct(x: Any) -> str:
    return f"{100 * float(x):.0f} %" if isinstance(x, int | float) and math.isfinite(x) else "\u2014"


def _bands(bands: Any) -> str:
    """``[[20, 20], [40, 100]]`` -> ``20, 40-100 Hz``."""
    if not isinstance(bands, list) or not bands:
        return "none"
    parts = []
    for b in bands:
        if isinstance(b, list) and len(b) == 2:
            parts.append(_f(b[0]) if b[0] == b[1] else f"{_f(b[0])}\u2013{_f(b[1])}")
    return (", ".join(parts) + " Hz") if parts else "none"


def _status_class(status: str) -> str:
    return {"explained": "ok", "unexplained": "excl"}.get(status, "warn")


def _where_items(where: Mapping[str, Any]) -> list[str]:
    """One line per observable of ``where``: its significant frequency bands or phases."""
    out = []
    for name, obs in where.items():
        if not isinstance(obs, Mapping):
            continue
        bits = []
        if "bands_hz" in obs:
            bits.append(f"bands {_bands(obs['bands_hz'])}")
        for cond in obs.get("conditions") or []:
            if isinstance(cond, Mapping):
                label = f"{cond.get('setup', '?')} @ {_f(cond.get('amplitude'))}"
                bits.append(f"{label}: {_bands(cond.get('bands_hz'))}")
        for sub, val in obs.items():
            if isinstance(val, Mapping) and ("bands_hz" in val or "significant" in val):
                if "bands_hz" in val:
                    bits.append(f"{sub}: {_bands(val['bands_hz'])}")
                else:
                    bits.append(f"{sub}: {'significant' if val['significant'] else 'not significant'}")
        if "gait_phases_significant" in obs:
            ph = obs["gait_phases_significant"]
            bits.append("gait phases: " + (", ".join(_f(p) for p in ph) if ph else "none significant"))
        if "peak_frequency_hz" in obs:
            bits.append(f"peak {_f(obs['peak_frequency_hz'])} Hz")
        out.append(f"<li><code>{_esc(name)}</code>: {_esc('; '.join(bits) or 'see report.json')}</li>")
    return out


def _closure(gap: Mapping[str, Any]) -> str:
    units = f" {gap['units']}" if gap.get("units") else ""
    metric = str(gap.get("metric") or "held-out error").split(",")[0]
    text = (f"{metric}: {_f(gap.get('before'))} \u2192 {_f(gap.get('after'))}{units}, "
            f"closed {_pct(gap.get('closed_fraction'))}")
    ci = gap.get("closed_fraction_ci95")
    if isinstance(ci, list) and len(ci) == 2:
        text += f" (95 % CI {_pct(ci[0])}\u2013{_pct(ci[1])})"
    nc = gap.get("noise_corrected")
    if isinstance(nc, Mapping) and "closed_fraction" in nc:
        text += f"; {_pct(nc['closed_fraction'])} after removing trial noise"
    return text


def _residual_item(name: str, r: Mapping[str, Any]) -> str:
    """One subsystem's residual: significance, how much (noise-corrected, CI) and where."""
    sig = r.get("significant")
    bits = [("significant" if sig else "not significant" if sig is not None else "significance unknown")
            + f" (absolute test p = {_f(r.get('absolute_test_p'))})"]
    if "noise_corrected_rmse_mm_s" in r:
        bits.append(f"noise-corrected held-out RMSE {_f(r.get('noise_corrected_rmse_mm_s'))} mm/s "
                    f"(95 % CI {_ci_text(r.get('noise_corrected_rmse_mm_s_ci95'))})")
    if "bench_rmse_mm" in r:
        bits.append(f"held-out bench RMSE {_f(r.get('bench_rmse_mm_before_effects'))} \u2192 "
                    f"{_f(r.get('bench_rmse_mm'))} mm")
    if r.get("fraction_of_gap_remaining") is not None:
        ci = r.get("fraction_of_gap_remaining_ci95")
        ci_t = (f" (95 % CI {_pct(ci[0])}\u2013{_pct(ci[1])})"
                if isinstance(ci, list) and len(ci) == 2 and None not in ci else "")
        bits.append(f"{_pct(r['fraction_of_gap_remaining'])} of the gap remains{ci_t}")
    where = r.get("where") if isinstance(r.get("where"), Mapping) else {}
    for cond in where.get("speed_vs_frequency") or []:
        if isinstance(cond, Mapping) and cond.get("bands_hz"):
            bits.append(f"speed {cond.get('setup', '?')} @ {_f(cond.get('amplitude'))}: "
                        f"{_bands(cond['bands_hz'])}")
    for obs, o in (where.get("other_observables") or {}).items():
        if isinstance(o, Mapping):
            loc = (_bands(o["bands_hz"]) if "bands_hz" in o else
                   "gait phases " + ", ".join(_f(p[0]) for p in o.get("gait_phases_significant") or []))
            by = o.get("modelled_by")
            bits.append(f"{obs}: {loc} ({'modelled by ' + str(by) if by else 'modelled by no named effect'})")
    for sub, val in where.items():
        if isinstance(val, Mapping) and "bands_hz" in val and val["bands_hz"]:
            bits.append(f"{sub}: {_bands(val['bands_hz'])}")
        elif isinstance(val, Mapping) and val.get("significant") is True:
            bits.append(f"{sub}: significant")
    return f"<li>{_esc(name)}: {_esc('; '.join(bits))}</li>"


def _shift_table(shift: Mapping[str, Any]) -> str:
    """How far recalibration moved the sim's parameters (paper -> recalibrated -> final)."""
    rows = []
    for k, v in shift["parameters"].items():
        if isinstance(v, Mapping):
            sym = OVERLAY_LABELS.get(k, (k, ""))[0]
            rows.append(f"<tr><td>{_esc(sym)}</td><td>{_f(v.get('paper'))}</td>"
                        f"<td>{_f(v.get('recalibrated'))}</td><td>{_f(v.get('final'))}</td>"
                        f"<td>\u00d7{_f(v.get('ratio_recalibrated_to_paper'))}</td></tr>")
    checks = shift.get("independent_checks") if isinstance(shift.get("independent_checks"), Mapping) else {}
    br = checks.get("braking_vs_stopping")
    if isinstance(br, Mapping):
        rows.append(f"<tr><td>\u03b3 F+max/m (braking, mm/s\u00b2)</td><td>{_f(br.get('paper_mm_s2'))}</td>"
                    f"<td>{_f(br.get('recalibrated_mm_s2'))}</td><td>{_f(br.get('final_mm_s2'))}</td>"
                    f"<td>stopping tests: {_f(br.get('measured_mm_s2'))} \u00b1 "
                    f"{_f(br.get('measured_se_mm_s2'))}</td></tr>")
    head = ("Recalibration of the sim's own parameters"
            + (" \u2014 the only explanation found" if shift.get("only_explanation") else "")
            + f": held-out RMSE {_f(shift.get('heldout_rmse_mm_s_paper_default'))} mm/s with the "
            f"paper's parameters, {_f(shift.get('heldout_rmse_mm_s_recalibrated'))} mm/s recalibrated"
            + (" (significant)" if shift.get("significant") else " (not significant)") + ".")
    return (f"<p>{_esc(head)}</p><table class=\"gap\"><thead><tr><th>parameter</th><th>paper</th>"
            "<th>recalibrated</th><th>final (with effects)</th><th>recalibrated / paper</th>"
            "</tr></thead><tbody>" + "".join(rows) + "</tbody></table>")


def render_gap_html(report: Mapping[str, Any]) -> str:
    """The gap diagnosis verdict as an HTML fragment (see the module docstring)."""
    verdict = report.get("verdict") if isinstance(report.get("verdict"), Mapping) else {}
    status = str(verdict.get("status", "no verdict"))
    lines = ['<div class="block" id="threep-gap"><h3>Sim-to-real gap diagnosis</h3>',
             f'<p>Verdict: <span class="badge {_status_class(status)}">{_esc(status)}</span>']
    effects = verdict.get("effects")
    if isinstance(effects, list):
        lines.append(" &middot; effects named: "
                     + (_esc(", ".join(map(str, effects))) if effects else "none"))
    lines.append("</p>")
    if verdict.get("summary"):
        lines.append(f'<p class="summary">{_esc(verdict["summary"])}</p>')
    residual = verdict.get("residual") if isinstance(verdict.get("residual"), Mapping) else {}
    per_res = residual.get("per_subsystem") if isinstance(residual.get("per_subsystem"), Mapping) else {}
    if per_res:
        lines.append("<p>What remains after the named effects:</p><ul>"
                     + "".join(_residual_item(k, r) for k, r in per_res.items()
                               if isinstance(r, Mapping)) + "</ul>")
    shift = verdict.get("parameter_shift")
    if isinstance(shift, Mapping) and isinstance(shift.get("parameters"), Mapping):
        lines.append(_shift_table(shift))
    subs = report.get("subsystems") if isinstance(report.get("subsystems"), Mapping) else {}
    if subs:
        lines.append('<table class="gap"><thead><tr><th>subsystem</th><th>status</th>'
                     "<th>effects</th><th>selected (share of the statistic closed)</th>"
                     "<th>gap closure</th></tr></thead><tbody>")
        for name, sub in subs.items():
            if not isinstance(sub, Mapping):
                continue
            st = str(sub.get("status", "\u2014"))
            share = sub.get("share_of_statistic_closed") or {}
            sel = ", ".join(f"{c} ({_pct(share.get(c))})" if c in share else str(c)
                            for c in sub.get("selected") or []) or "none"
            eff = ", ".join(map(str, sub.get("effects") or [])) or "none"
            gap = sub.get("gap") if isinstance(sub.get("gap"), Mapping) else {}
            lines.append(f"<tr><td>{_esc(name)}</td><td class=\"{_status_class(st)}\">{_esc(st)}"
                         f"</td><td>{_esc(eff)}</td><td>{_esc(sel)}</td>"
                         f"<td>{_esc(_closure(gap)) if gap else chr(0x2014)}</td></tr>")
        lines.append("</tbody></table>")
    gap = report.get("gap")
    if isinstance(gap, Mapping) and gap and all(s.get("gap") != gap for s in subs.values()
                                               if isinstance(s, Mapping)):
        lines.append(f"<p>Overall ({_esc(gap.get('metric', 'held-out error'))}): "
                     f"{_esc(_closure(gap))}.</p>")
    where = report.get("where")
    if isinstance(where, Mapping) and where:
        lines.append("<p>Where the residual lies (calibrated baseline sim, significant "
                     "residuals):</p><ul>" + "".join(_where_items(where)) + "</ul>")
    notes = report.get("notes") or []
    if notes:
        lines.append("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in notes) + "</ul>")
    lines.append("<p class=\"src\">From <code>gap/report.json</code>; figures in the Gap "
                 "category.</p></div>")
    return "\n".join(lines)


def render_overlay_html(params: Mapping[str, Any]) -> str:
    """The Fig. 8a overlay fit: each fitted parameter with its CI, bound and paper value
    (or, for an overlay the data could not support, that it was not fitted and why)."""
    from threep_analysis.model.overlay import NOT_FITTED

    if params.get("status") == NOT_FITTED:
        return ('<div class="block" id="threep-overlay"><h3>Model fit (Fig. 8a overlay)</h3>'
                f"<p>Not fitted: {_esc(params.get('reason', 'no reason recorded'))}</p></div>")
    values = params.get("values")
    if not isinstance(values, Mapping):
        raise DataError("overlay params: 'values' missing or not an object")
    ci = params.get("ci95") if isinstance(params.get("ci95"), Mapping) else {}
    bounds = params.get("bounds") if isinstance(params.get("bounds"), Mapping) else {}
    at_bound = set(params.get("at_bound") or [])
    free = list(params.get("free") or [])
    names = (["a_plus_mm_s2"] if "a_plus_mm_s2" in values else []) + [
        k for k in ("force_scale_hz", "gamma", "beta") if k in values]
    units = params.get("units") if isinstance(params.get("units"), Mapping) else {}
    cond = params.get("fit_condition") if isinstance(params.get("fit_condition"), Mapping) else {}
    lines = ['<div class="block" id="threep-overlay"><h3>Model fit (Fig. 8a overlay)</h3>',
             f"<p>Stochastic two-anchor model fitted to {_esc(cond.get('setup', '?'))} runs at "
             f"drive amplitude {_f(cond.get('amplitude'))} (RMSE {_f(params.get('rmse_fit_mm_s'))}"
             " mm/s), the other conditions predicted"
             + "".join(f", {_esc(k)} RMSE {_f(v)} mm/s" for k, v in
                       (params.get("rmse_prediction_mm_s") or {}).items()) + ".</p>",
             '<table class="overlay"><thead><tr><th>parameter</th><th>units</th><th>fitted</th>'
             "<th>95 % CI</th><th>bounds</th><th>paper</th><th>note</th></tr></thead><tbody>"]
    for k in names:
        sym, what = OVERLAY_LABELS.get(k, (k, ""))
        b = bounds.get(k)
        btext = _ci_text(b) if b is not None else ("derived" if k == "a_plus_mm_s2" else "fixed")
        flag = ""
        if k in at_bound and isinstance(b, list) and len(b) == 2:
            side = "upper" if abs(values[k] - b[1]) <= abs(values[k] - b[0]) else "lower"
            flag = (f"AT ITS {side.upper()} BOUND {_f(b[1] if side == 'upper' else b[0])}: "
                    "the best fit lies on the edge of the allowed range; not a free minimum, "
                    "the CI is one-sided")
        elif k in at_bound:
            flag = "AT ITS BOUND"
        elif k not in free and k != "a_plus_mm_s2":
            flag = "held fixed"
        cls = ' class="excl"' if flag.startswith("AT ITS") else ""
        lines.append(f'<tr><td title="{_esc(what)}">{_esc(sym)} <span class="sub">{_esc(k)}</span>'
                     f"</td><td>{_esc(units.get(k, ''))}</td><td class=\"num\">{_f(values[k])}</td>"
                     f"<td class=\"num\">{_ci_text(ci.get(k))}</td><td class=\"num\">{btext}</td>"
                     f"<td>{_esc(OVERLAY_PAPER.get(k, ''))}</td><td{cls}>{_esc(flag)}</td></tr>")
    lines.append("</tbody></table>")
    if params.get("ci_method"):
        lines.append(f"<p class=\"src\">CI: {_esc(params['ci_method'])}.</p>")
    else:
        lines.append("<p class=\"src\">No CIs in this params.json (written before they were "
                     "computed): rerun the model_overlay rule.</p>")
    lines.append("<p class=\"src\">From <code>model/overlay/params.json</code>.</p></div>")
    return "\n".join(lines)
