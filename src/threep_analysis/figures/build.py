"""Build (and check) every paper figure from a dataset's stage outputs.

One call the workflow can make after the measure/model stages::

    python -m threep_analysis.figures.build DATASET_DIR RESULTS_DIR [--out DIR]
        [--overlay-curves CSV] [--fig10-dir DIR] [--only fig8 fig9 ...] [--check]

Stage outputs read (paths relative to ``RESULTS_DIR``, as written by
``threep_analysis.measure.stages``): ``transmission/{bench,sweep}.csv`` and
``transmission.json``; ``friction/peaks.csv`` and ``friction.json`` (+ the raw force
traces and ``tracks/stopping.parquet``); ``locomotion/{kinematics.parquet,trials.csv,
conditions.csv,locomotion.json}``; ``claws/{fractions.csv,claws.json}``. Quantities are
taken from ``summary.json`` when present, else from the stage JSONs. Model overlays
(``model.overlay.write_overlay`` ``curves.csv``) and Fig. 10 tables
(``model.fig10.write_fig10``) are optional inputs; Fig. 10 is skipped without them.
A figure whose inputs are missing or unusable is skipped with its reason, never faked;
the workflow writes a "not drawn: reason" placeholder for it (:func:`write_not_drawn`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from threep_analysis.figures import adapters as A
from threep_analysis.figures import checks as C
from threep_analysis.figures._common import FigureResult, write_placeholder
from threep_analysis.figures.claws import fig9
from threep_analysis.figures.friction import friction_figure
from threep_analysis.figures.locomotion import fig7, fig8
from threep_analysis.figures.models import fig10
from threep_analysis.figures.transmission import fig4, fig6, fig13
from threep_analysis.io.errors import DataError
from threep_analysis.measure.summary import claw_threshold_mm_s
from threep_analysis.tables import read_result_csv

FIGURES: tuple[str, ...] = ("fig4", "fig6", "fig7", "fig8", "fig9", "fig10", "fig13", "friction")

REQUIRED_TEXT: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fig4": (("Input displacement", "Output displacement", "α0"), ("α0 = 10°",)),
    "fig6": (("Time (s)", "Output", "Input"), ("Measured output", "Rigid-link", "Effective-length fit")),
    "fig7": (("Position (mm)", "Velocity (mm/s)", "Time"), ("Raw derivative", "Kalman")),
    "fig8": (("Drive frequency (Hz)", "Mean speed (mm/s)"), ("Full amplitude",)),
    "fig9": (("Claw velocity (mm/s)", "Drive frequency (Hz)", "Fraction"),
             ("mm/s threshold", "Stick", "Forward slip", "Backward slip", "Fits")),
    "fig10": (("v/(Aω)", "t/T", "Mean speed (mm/s)"), ("No-slip reference", "Body", "γ = 0")),
    "fig13": (("Output amplitude (mm)", "Drive frequency (Hz)"), ("Measured", "Sweep mean")),
    "friction": (("Force (mN)", "Position (mm)"), ("Detected peaks", "Mean peak", "Fit")),
}
"""Axis-label and legend substrings each figure must carry (for check_figure_files)."""

GAP_REQUIRED_TEXT: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "residual_map": (("Drive frequency (Hz)", "z (sd units)"), ()),
    "overlay_heldout": (("Drive frequency (Hz)", "Mean speed (mm/s)"), ("Held-out", "sim (recalibrated)", "sim + effects")),
    "candidate_ranking": (("√T",), ("baseline sim", "sim + candidate", "forward selection")),
}
"""The same for the gap figures (``gap/<name>.png``, written by ``gap.figures.write_figures``)."""

CAPTIONS_DIR: Path = Path(__file__).resolve().parents[3] / "workflow" / "report"
"""The figure captions (reStructuredText shown in the reports): ``<name>.rst`` for a paper
figure, ``gap_<name>.rst`` for a gap figure."""


def load_quantities(results_dir: str | Path) -> dict[str, Any]:
    """``quantities`` of ``summary.json``, else merged from the stage JSONs."""
    r = Path(results_dir)
    if (r / "summary.json").is_file():
        return dict(json.loads((r / "summary.json").read_text())["quantities"])
    q: dict[str, Any] = {}
    for f in ("transmission/transmission.json", "friction/friction.json", "friction/stopping.json",
              "locomotion/locomotion.json", "claws/claws.json"):
        if (r / f).is_file():
            q.update(json.loads((r / f).read_text()).get("quantities", {}))
    return q


def _value(q: Mapping[str, Any], key: str) -> Any:
    v = q.get(key)
    return v.get("value") if isinstance(v, Mapping) else v


def _stopping_example(results_dir: Path, trial: str) -> pd.DataFrame | None:
    from threep_analysis.measure.friction import fit_stopping

    tr = pd.read_parquet(results_dir / "tracks" / "stopping.parquet")
    g = tr[tr["trial"].astype(str) == trial].sort_values("time_s")
    xy = g[["body_x_mm", "body_y_mm"]].to_numpy(float)
    ok = np.isfinite(xy).all(axis=1)
    if ok.sum() < 6:
        return None
    c = xy[ok] - xy[ok].mean(axis=0)
    s = c @ np.linalg.svd(c, full_matrices=False)[2][0]
    if s[-1] < s[0]:
        s = -s
    t = g["time_s"].to_numpy(float)[ok]
    return A.stopping_for_friction(t, s, fit_stopping(t, s))


def build_figures(
    dataset_dir: str | Path,
    results_dir: str | Path,
    out_dir: str | Path | None = None,
    overlay_curves_csv: str | Path | None = None,
    fig10_dir: str | Path | None = None,
    only: Sequence[str] | None = None,
) -> tuple[dict[str, FigureResult], dict[str, str]]:
    """Build the figures into ``out_dir`` (default ``RESULTS_DIR/figures``).

    Returns ``(results, skipped)``: the :class:`FigureResult` of every figure built and,
    for every figure not built, the reason: a missing input, or stage outputs too thin to
    draw it (no locomotion trial used, no claw fit, no stopping trial fitted, ...: a
    :class:`~threep_analysis.io.errors.DataError` raised while drawing one figure skips
    that figure only). :func:`write_not_drawn` turns the skipped ones into placeholders.
    """
    r = Path(results_dir)
    out = Path(out_dir) if out_dir is not None else r / "figures"
    want = list(FIGURES if only is None else only)
    q = load_quantities(r)
    res: dict[str, FigureResult] = {}
    skipped: dict[str, str] = {}

    def need(name: str, *paths: Path) -> bool:
        missing = [str(p) for p in paths if not p.exists()]
        if missing:
            skipped[name] = "missing " + ", ".join(missing)
        return not missing

    def draw(name: str, make: Callable[[], FigureResult | str]) -> None:
        """Draw one figure; a data problem (DataError) or a reason string skips it only."""
        try:
            got = make()
        except DataError as exc:
            got = str(exc)
        if isinstance(got, str):
            skipped[name] = got
        else:
            res[name] = got

    if "fig4" in want:
        draw("fig4", lambda: fig4(out / "fig4"))
    ratio = _value(q, "transmission.effective_length_ratio")
    if "fig6" in want and need("fig6", r / "transmission/bench.csv"):
        if ratio is None:
            skipped["fig6"] = "no transmission.effective_length_ratio"
        else:
            def _fig6() -> FigureResult:
                link_mm, alpha0 = _link_geometry(dataset_dir)  # the dataset's robot, as the fit
                bench = A.bench_for_fig6(read_result_csv(r / "transmission/bench.csv"), float(ratio),
                                         length_mm=link_mm, alpha0_deg=alpha0)
                return fig6(bench, out / "fig6", float(ratio), length_mm=link_mm, alpha0_deg=alpha0)
            draw("fig6", _fig6)
    if "fig13" in want and need("fig13", r / "transmission/sweep.csv"):
        draw("fig13", lambda: fig13(A.amplitude_for_fig13(read_result_csv(r / "transmission/sweep.csv")), out / "fig13",
                                    model_amplitude_mm=_overlay_value(overlay_curves_csv, "amplitude_mm_full")))
    kin_p, trials_p = r / "locomotion/kinematics.parquet", r / "locomotion/trials.csv"
    kin = trials = None
    if {"fig7", "fig8", "fig9"} & set(want) and kin_p.exists() and trials_p.exists():
        kin, trials = pd.read_parquet(kin_p), read_result_csv(trials_p)
        no_loco = _no_used_locomotion(trials)
        for name in ("fig7", "fig8", "fig9"):
            if name in want and no_loco is not None:
                skipped[name] = no_loco
    if "fig7" in want and "fig7" not in skipped and need("fig7", kin_p, trials_p):
        draw("fig7", lambda: fig7(kin, A.example_trials(trials), out / "fig7"))
    if "fig8" in want and "fig8" not in skipped and need("fig8", r / "locomotion/conditions.csv"):
        model = _overlay_curves(overlay_curves_csv)
        draw("fig8", lambda: fig8(A.conditions_for_fig8(read_result_csv(r / "locomotion/conditions.csv")), model,
                                  _value(q, "locomotion.breakpoints_hz"), out / "fig8",
                                  fit_condition=_overlay_fit_condition(overlay_curves_csv) if model is not None else None))
    if "fig9" in want and "fig9" not in skipped and need("fig9", kin_p, trials_p, r / "claws/fractions.csv"):
        if _value(q, "claws.p_forward") is None:
            skipped["fig9"] = "no claws.* fit in the summary" + _stage_reason(r / "claws/claws.json")
        else:
            draw("fig9", lambda: fig9(A.claw_phase_table(kin, trials), A.fractions_for_fig9(read_result_csv(r / "claws/fractions.csv")),
                                      {"quantities": q}, out / "fig9",
                                      threshold_mm_s=claw_threshold_mm_s(r),  # the one the states used
                                      constancy=q.get("claws.p_forward_constancy")))
    if "fig10" in want:
        d = Path(fig10_dir) if fig10_dir is not None else None
        if d is None or not need("fig10", d / "fig10b_traces.csv", d / "fig10c_traces.csv", d / "fig10d_curves.csv"):
            skipped.setdefault("fig10", "no Fig. 10 model tables given")
        else:
            def _fig10() -> FigureResult:
                ts = pd.concat([read_result_csv(d / "fig10b_traces.csv"), read_result_csv(d / "fig10c_traces.csv")], ignore_index=True)
                return fig10(ts, read_result_csv(d / "fig10d_curves.csv"), out / "fig10")
            draw("fig10", _fig10)
    if "friction" in want and need("friction", r / "friction/peaks.csv", r / "tracks/stopping.parquet"):
        draw("friction", lambda: _friction(Path(dataset_dir), r, out, q))
    return res, skipped


def _no_used_locomotion(trials: pd.DataFrame) -> str | None:
    """Why the locomotion figures cannot be drawn when the locomotion stage used none of
    the trials (None when it used one): each trial's exclusion reason, from trials.csv."""
    if "used" not in trials.columns or trials["used"].astype(str).str.lower().isin(("true", "1")).any():
        return None
    why = "; ".join(f"{t}: {w}" for t, w in zip(trials.get("trial", []), trials.get("reason", []), strict=False))
    return (f"the locomotion stage used none of the {len(trials)} locomotion trial(s)"
            + (f" ({why})" if why else ""))


def _stage_reason(stage_json: Path) -> str:
    """`` (the stage's reasons: ...)`` from a stage JSON's ``notes``/``excluded_trials``
    ('' when it gives none), so a figure not drawn says what the stage found."""
    if not stage_json.is_file():
        return ""
    d = json.loads(stage_json.read_text())
    parts = [str(n) for n in d.get("notes", []) if n]
    parts += [f"{e.get('trial')}: {e.get('reason')}" for e in d.get("excluded_trials", [])]
    return f" ({'; '.join(parts)})" if parts else ""


def _overlay_curves(curves_csv: str | Path | None) -> pd.DataFrame | None:
    """The overlay's ``curves.csv`` (None when absent or when the overlay job fitted no
    model: ``params.json`` status ``not_fitted``, header-only curves)."""
    if curves_csv is None or not Path(curves_csv).exists():
        return None
    p = Path(curves_csv).with_name("params.json")
    if p.is_file() and json.loads(p.read_text()).get("status") == "not_fitted":
        return None
    curves = read_result_csv(curves_csv)
    return None if curves.empty else curves


NOT_DRAWN_COLUMNS: tuple[str, str] = ("figure", "not_drawn")
"""Columns of a placeholder figure's CSV: the figure name and why it was not drawn."""
SKIPPED_JSON: str = "skipped.json"
"""``figures/skipped.json``: ``{"not_drawn": {figure: reason}}`` for the requested figures
the stage outputs could not support (empty when every figure was drawn)."""


def write_not_drawn(out_dir: str | Path, skipped: Mapping[str, str]) -> Path:
    """For each skipped figure write ``<name>.png/.pdf`` (a placeholder that says "not
    drawn" and why) and ``<name>.csv`` (:data:`NOT_DRAWN_COLUMNS`, one row); then
    ``skipped.json`` listing them all (written also when nothing was skipped, so the file
    always describes the last figures run). Returns the path of ``skipped.json``."""
    from threep_analysis.atomic import write_json

    out = Path(out_dir)
    for name, why in skipped.items():
        write_placeholder(out / name, name, why, NOT_DRAWN_COLUMNS)
    path = out / SKIPPED_JSON
    write_json(path, {"not_drawn": {k: skipped[k] for k in sorted(skipped)}})
    return path


def not_drawn(figures_dir: str | Path) -> dict[str, str]:
    """``{figure: reason}`` of ``figures/skipped.json`` (empty when absent)."""
    p = Path(figures_dir) / SKIPPED_JSON
    return dict(json.loads(p.read_text()).get("not_drawn", {})) if p.is_file() else {}


def _overlay_value(curves_csv: str | Path | None, key: str) -> float | None:
    """``values[key]`` of the overlay's ``params.json`` beside ``curves_csv`` (None when absent)."""
    if curves_csv is None or not Path(curves_csv).with_name("params.json").is_file():
        return None
    v = json.loads(Path(curves_csv).with_name("params.json").read_text()).get("values", {}).get(key)
    return None if v is None else float(v)


def _overlay_fit_condition(curves_csv: str | Path | None) -> dict[str, Any] | None:
    """``fit_condition`` ({"setup", "amplitude"}) of the overlay whose ``curves.csv`` is
    given, from the ``params.json`` beside it (``model.overlay.write_overlay``); None when
    absent (the curves are then labelled without saying which runs were fitted)."""
    if curves_csv is None:
        return None
    p = Path(curves_csv).with_name("params.json")
    if not p.is_file():
        return None
    fc = json.loads(p.read_text()).get("fit_condition")
    return dict(fc) if isinstance(fc, Mapping) and "setup" in fc else None


def _link_geometry(dataset_dir: str | Path) -> tuple[float, float]:
    """Design link length (mm) and rest angle alpha0 (deg) from the dataset's dataset.yaml
    (the constants the transmission stage fitted eq. 3 with)."""
    from threep_analysis.io.dataset import load_dataset

    robot = load_dataset(dataset_dir, validate=False).meta["robot"]
    return float(robot["link_length_mm"]), float(robot["alpha0_deg"])


def _friction(dataset_dir: Path, r: Path, out: Path, q: Mapping[str, Any]) -> FigureResult | str:
    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.io.forces import load_force

    ds = load_dataset(dataset_dir)
    tt = ds.trials
    peaks = read_result_csv(r / "friction/peaks.csv")
    ids = {e: tt.loc[tt["experiment"] == e, "trial"].astype(str).tolist() for e in ("claw_drag", "claw_self_pull", "stopping")}
    if not all(ids.values()):
        return "dataset lacks a claw_drag, claw_self_pull or stopping trial"
    fitted = r / "friction" / "stopping.csv"
    if fitted.is_file():  # the example is a trial the stopping stage fitted (not refused)
        ok = set(read_result_csv(fitted)["trial"])
        ids["stopping"] = [t for t in ids["stopping"] if t in ok]
        if not ids["stopping"]:
            return ("no stopping trial was fitted by the stopping stage"
                    + _stage_reason(r / "friction" / "stopping.json"))
    drag_id, sp_id, stop_id = ids["claw_drag"][0], ids["claw_self_pull"][0], ids["stopping"][0]
    drag = load_force(ds, drag_id)[["time_s", "force_mN"]]
    sp = load_force(ds, sp_id)[["time_s", "force_mN"]]
    f_sp = float(tt.set_index("trial").loc[sp_id, "frequency_hz"])
    stopping = _stopping_example(r, stop_id)
    if stopping is None:
        return f"stopping trial {stop_id} has too few tracked samples"
    mu = _value(q, "friction.mu_minus")
    means = {}
    for panel, key in (("a", "friction.drag_peak_force_mN"), ("b", "friction.self_pull_peak_force_mN")):
        e = q.get(key) or {}
        if isinstance(e, Mapping) and e.get("value") is not None:
            means[panel] = (float(e["value"]), int(e.get("n_peaks") or e.get("n_cycles") or 0))
    sp_peaks = peaks[peaks["trial"].astype(str) == sp_id][["time_s", "force_mN"]]
    if sp_peaks.empty:  # older results without self-pull peak times
        sp_peaks = A.cycle_peaks_for_figure(sp, f_sp)
    windows = _self_pull_windows(sp, f_sp, sp_peaks)
    return friction_figure(drag, peaks[peaks["trial"].astype(str) == drag_id][["time_s", "force_mN"]],
                           sp, sp_peaks, stopping, out / "friction",
                           mu_minus=None if mu is None else float(mu), self_pull_frequency_hz=f_sp,
                           mean_peaks_mN=means or None, self_pull_windows_s=windows)


def _self_pull_windows(trace: pd.DataFrame, frequency_hz: float, peaks: pd.DataFrame) -> np.ndarray | None:
    """Start times (s) of the drive-period windows the friction stage took its self-pull
    peaks from (``measure.friction.cycle_peak_set(windows="drive")`` on the same trace),
    or None when those windows do not reproduce the stage's peaks (then no window is drawn
    rather than a wrong one)."""
    from threep_analysis.measure.friction import cycle_peak_set

    cp = cycle_peak_set(trace["time_s"].to_numpy(float), trace["force_mN"].to_numpy(float), frequency_hz, windows="drive")
    got = np.sort(peaks["time_s"].to_numpy(float))
    if cp.time_s.size != got.size or not np.allclose(np.sort(cp.time_s), got, atol=1e-9):
        return None
    return cp.start_s


def check_figures(
    figures_dir: str | Path, quantities: Mapping[str, Any], names: Sequence[str] = FIGURES,
    expect_plateau: tuple[float, float] | None = (100.0, 170.0), expect_dip_hz: float | None = 50.0,
    captions_dir: Path | None = CAPTIONS_DIR,
) -> dict[str, list[str]]:
    """File checks (labels, legend, image, text, layout), data checks of built figures and,
    with ``captions_dir``, the caption-symbol check against ``<captions_dir>/<name>.rst``.

    ``expect_plateau``/``expect_dip_hz`` are the paper's speed-curve features (pass None
    for a dataset whose frequency grid cannot show them, e.g. ``quick``).
    """
    d = Path(figures_dir)
    summary = {"quantities": dict(quantities)}
    out: dict[str, list[str]] = {}
    placeholders = not_drawn(d)
    for name in names:
        if not (d / f"{name}.png").exists() or name in placeholders:
            continue
        labels, legend = REQUIRED_TEXT[name]
        p = C.check_figure_files(d / name, labels, legend)
        if captions_dir is not None:
            p += C.check_caption_files(d / f"{name}.png", Path(captions_dir) / f"{name}.rst")
        csv = d / f"{name}.csv"
        if name == "fig4":
            p += C.check_transmission_curves(csv)
        elif name == "fig6":
            ratio = _value(quantities, "transmission.effective_length_ratio")
            p += C.check_bench(csv, None if ratio is None else float(ratio))
        elif name == "fig7":
            p += C.check_kinematics_examples(csv) + C.check_stop_start(csv)
        elif name == "fig8":
            p += C.check_fig8(csv, summary, expect_dip_hz=expect_dip_hz, expect_plateau=expect_plateau)
        elif name == "fig9":
            p += C.check_claw_fractions(csv, summary) + C.check_claw_velocity(csv)
        elif name == "fig10":
            p += C.check_model_sweeps(csv)
        elif name == "fig13":
            p += C.check_amplitude_sweep(csv, summary)
        elif name == "friction":
            p += C.check_friction(csv, summary)
        out[name] = p
    return out


def check_gap_figures(gap_dir: str | Path, captions_dir: Path | None = CAPTIONS_DIR) -> dict[str, list[str]]:
    """File checks (PNG/PDF/CSV, labels, legend, text, layout) and caption-symbol checks of
    the gap figures in ``gap_dir``; a gap figure that is absent is reported. The
    placeholders of a report that is ``not_diagnosed`` (``gap.diagnose.
    write_not_diagnosed``) are not checked: an empty list each."""
    d = Path(gap_dir)
    out: dict[str, list[str]] = {}
    rep = d / "report.json"
    if rep.is_file() and (json.loads(rep.read_text()).get("verdict") or {}).get("status") == "not_diagnosed":
        return {name: [] for name in GAP_REQUIRED_TEXT}
    for name, (labels, legend) in GAP_REQUIRED_TEXT.items():
        p = C.check_figure_files(d / name, labels, legend)
        if captions_dir is not None and (d / f"{name}.png").is_file():
            p += C.check_caption_files(d / f"{name}.png", Path(captions_dir) / f"gap_{name}.rst")
        out[name] = p
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: build the figures; with ``--check`` print problems and exit 1 if any."""
    ap = argparse.ArgumentParser(prog="python -m threep_analysis.figures.build", description=__doc__.splitlines()[0])
    ap.add_argument("dataset_dir")
    ap.add_argument("results_dir")
    ap.add_argument("--out")
    ap.add_argument("--overlay-curves")
    ap.add_argument("--fig10-dir")
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--no-shape", action="store_true", help="do not require the plateau and the 50 Hz dip (quick data)")
    a = ap.parse_args(argv)
    res, skipped = build_figures(a.dataset_dir, a.results_dir, a.out, a.overlay_curves, a.fig10_dir, a.only)
    for name, r in res.items():
        print(f"built {name}: {r.png}")
    for name, why in skipped.items():
        print(f"skipped {name}: {why}")
    if not a.check:
        return 0
    out = Path(a.out) if a.out else Path(a.results_dir) / "figures"
    kw = {"expect_plateau": None, "expect_dip_hz": None} if a.no_shape else {}
    probs = check_figures(out, load_quantities(a.results_dir), tuple(res), **kw)
    n = 0
    for name, ps in probs.items():
        for p in ps:
            print(f"{name}: {p}")
            n += 1
    return 1 if n else 0


if __name__ == "__main__":
    raise SystemExit(main())
