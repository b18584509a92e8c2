"""Blind benchmark of the gap diagnosis on virtual-lab datasets (orchestration only).

This is the one gap module allowed to import the virtual lab. Each dataset is an
independent job: :func:`run_one` draws a hidden cause (no effect, one library effect, or
two, at random strengths, with randomized physical constants), generates the raw data,
runs the measurement stages and :func:`threep_analysis.gap.diagnose.diagnose` on the
results folder only (the truth is written outside the dataset and read back here, after
the diagnosis, for scoring); :func:`aggregate` scores all of them.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from threep_analysis.atomic import write_json
from threep_analysis.gap.effects import (
    LIBRARY,
    LOCOMOTION_EFFECTS,
    TOLERANCE_REL,
    TRANSMISSION_EFFECTS,
)
from threep_analysis.gap.stats import DEFAULT_N_BOOT_TEST
from threep_analysis.progress import ProgressCallback

PathLike = str | os.PathLike

BENCH_PRESET = "gap_protocol"
"""Lab preset of the benchmark's datasets (``lab/params.py`` PRESETS): the paper's protocol
of >= 3 trials per condition on 13 frequencies. ``gap_bench`` (2 trials, minimal friction
and transmission tests) is the harder, lower-power design of earlier runs."""
TINY_PRESET = "gap_tiny"
"""Lab preset of the default-test benchmark (3 datasets in well under a minute; ``lab/params.py``)."""
STRENGTH_RANGE: tuple[float, float] = (0.6, 1.5)
"""Strengths of the hidden effects (uniform)."""
EFFECT_NAMES: tuple[str, ...] = tuple(sorted(LIBRARY))
BAND_THRESHOLD_REL: float = 2 * TOLERANCE_REL
RUN_STAGES: tuple[str, ...] = ("generated", "measured", "diagnosed")
"""The steps of :func:`run_one` reported to a progress callback."""
"""Relative size that puts a design frequency in a true band: of the sim's misfit to the
lab's expected speed (:func:`residual_bands`), or of the change that switching a hidden
effect off makes to the expected speed or sweep amplitude (:func:`true_bands`). Twice the
diagnosis's declared tolerance: about the smallest misfit its |z| > 1.96 band rule can
name when the sampling noise is small."""
BAND_ENSEMBLE_REL_SE: float = 0.01
"""Target relative s.e. of the truth-only expected-speed ensembles behind the true bands."""
BAND_ENSEMBLE_STEPS_FACTOR: float = 4.0
"""Their step budget, as a multiple of the preset's (``lab.generate.expected_speeds``)."""


def draw_cause(index: int, seed: int) -> dict[str, float]:
    """Hidden cause of dataset ``index``: {} (p 1/3), one effect (1/3) or two (1/3), each
    at a strength drawn from :data:`STRENGTH_RANGE`. Every other effect is off."""
    rng = np.random.default_rng([int(seed), int(index), 7])
    k = int(rng.integers(0, 3))
    names = sorted(rng.choice(EFFECT_NAMES, size=k, replace=False).tolist()) if k else []
    return {n: float(rng.uniform(*STRENGTH_RANGE)) for n in names}


def _measure(raw: Path, res: Path) -> None:
    from threep_analysis.measure import stages
    from threep_analysis.pipeline import ingest

    for e in ("locomotion", "stopping", "transmission_bench", "transmission_sweep"):
        ingest(raw, e, res / "tracks" / f"{e}.parquet")
    try:  # stopping tests are independent evidence only; the stage may be mid-development
        stages.run_stopping(raw, res / "tracks/stopping.parquet", res / "friction", n_boot=100)
        stages.run_friction(raw, res / "friction/stopping.csv", res / "friction", n_boot=100)
    except Exception as exc:  # noqa: BLE001 - diagnosis proceeds without friction evidence
        import warnings

        warnings.warn(f"friction stage failed on {raw}: {exc}", stacklevel=1)
    stages.run_transmission(raw, res / "tracks/transmission_bench.parquet",
                            res / "tracks/transmission_sweep.parquet", res / "transmission", n_boot=100)
    stages.run_locomotion(raw, res / "tracks/locomotion.parquet", res / "locomotion", n_boot=100)
    stages.run_claws(res / "locomotion/kinematics.parquet", res / "locomotion/trials.csv",
                     res / "claws", n_boot=100)


def run_one(index: int, seed: int, work_dir: PathLike, n_boot_test: int = DEFAULT_N_BOOT_TEST,
            preset: str = BENCH_PRESET, cause: dict[str, float] | None = None,
            on_stage: Callable[[str], None] | None = None) -> dict:
    """Generate, measure and diagnose dataset ``index``; score it against its hidden cause.

    ``cause`` (effect -> strength) overrides the random draw of :func:`draw_cause` (a
    designed check, e.g. the default tests). Layout under ``work_dir``: ``raw/bNNN``
    (dataset), ``hidden/bNNN.json`` (kept apart, read only after the diagnosis),
    ``results/bNNN`` (measured tables and ``gap/``). ``on_stage(name)``, if given, is
    called after each of ``generated``, ``measured`` and ``diagnosed`` (progress only)."""
    from threep_analysis.gap.diagnose import diagnose
    from threep_analysis.lab import generate as lab_generate

    work = Path(work_dir)
    name = f"b{index:03d}"
    cause = draw_cause(index, seed) if cause is None else dict(cause)
    effects = {n: 0.0 for n in EFFECT_NAMES}
    effects.update(cause)
    raw, res, hidden = work / "raw" / name, work / "results" / name, work / "hidden" / f"{name}.json"
    t0 = time.perf_counter()
    lab_generate.generate_dataset(raw, hidden, seed=int(seed) * 1000 + index + 1, preset=preset,
                                  effects=effects, randomize=True)
    t_gen = time.perf_counter() - t0
    if on_stage is not None:
        on_stage("generated")
    _measure(raw, res)
    t_meas = time.perf_counter() - t0 - t_gen
    if on_stage is not None:
        on_stage("measured")
    rep = diagnose(res, raw, res / "gap", n_boot_test=n_boot_test, figures=False)
    t_diag = time.perf_counter() - t0 - t_gen - t_meas
    v = rep["verdict"]
    true_set = sorted(e for e in cause if e in LIBRARY)
    outside = sorted(e for e in cause if e not in LIBRARY)
    pred_set = sorted(v["effects"])
    correct = score_verdict(v, cause)
    loc_err = None
    import json

    truth = json.loads(hidden.read_text(encoding="utf-8"))
    if "body_resonance" in cause:
        ev = rep["subsystems"]["locomotion"]["candidates"]["body_resonance"]["evidence"]
        if ev.get("frequency_hz") is not None:
            loc_err = abs(ev["frequency_hz"] - float(truth["parameters"]["vertical_mode_hz"]))
    t_band = time.perf_counter()
    bands = band_scores(rep, residual_bands(rep, truth)
                        + true_bands(int(seed) * 1000 + index + 1, preset, effects, cause))
    no_effect_bands = None if cause else _named_speed_bands(rep)
    t_band = time.perf_counter() - t_band
    if on_stage is not None:
        on_stage("diagnosed")
    return {"index": index, "dataset": name, "cause": cause, "true_effects": true_set,
            "true_out_of_library": outside,
            "status": v["status"], "predicted_effects": pred_set,
            "residual_significant": bool((v.get("residual") or {}).get("significant")),
            "selected": {k: s["selected"] for k, s in rep["subsystems"].items()},
            "correct": bool(correct), "resonance_f0_error_hz": loc_err,
            "bands": bands, "no_effect_speed_bands": no_effect_bands,
            "closed_fraction": rep["gap"]["closed_fraction"],
            "timing_s": {"generate": round(t_gen, 1), "measure": round(t_meas, 1),
                         "diagnose": round(t_diag, 1), "band_truth": round(t_band, 1)}}


def score_verdict(verdict: dict, cause: dict[str, float]) -> bool:
    """Whether a verdict is right for a hidden cause (effect -> strength; names not in the
    library are out-of-library effects, which no candidate models).

    - no effect: ``no_gap`` and no effect named;
    - library effects only: ``explained`` or ``partially_explained`` (the effects were
      found; the candidates' forms may leave a significant residual) and ``effects`` is
      exactly the hidden set;
    - library + out-of-library: ``partially_explained``, ``effects`` exactly the hidden
      library effects, and a significant residual (``verdict.residual.significant``);
    - out-of-library only: ``unexplained``, nothing named, a significant residual."""
    lib = sorted(e for e in cause if e in LIBRARY)
    outside = [e for e in cause if e not in LIBRARY]
    status, effects = verdict["status"], sorted(verdict["effects"])
    located = bool((verdict.get("residual") or {}).get("significant"))
    if not cause:
        return status == "no_gap" and not effects
    if not outside:
        return status in ("explained", "partially_explained") and effects == lib
    if lib:
        return status == "partially_explained" and effects == lib and located
    return status == "unexplained" and not effects and located


def true_bands(dataset_seed: int, preset: str, effects: dict[str, float], cause: dict[str, float],
               threshold_rel: float = BAND_THRESHOLD_REL) -> list[dict]:
    """Where each hidden effect of ``cause`` acts, from the virtual lab (truth side only).

    For a locomotion effect, per full-amplitude setup: the design frequencies where the
    lab's expected speed (``lab.generate.expected_speeds``, randomized constants of
    ``dataset_seed``) with every drawn effect on differs from the same with that effect
    off by >= ``threshold_rel``; observable ``speed_vs_frequency``. For a transmission
    effect: the sweep frequencies where the noise-free output amplitude changes as much;
    observable ``sweep_amplitude``. Rows: ``kind = "effect", effect, observable, setup,
    grid_hz, true_hz`` (``true_hz`` may be empty: an effect too weak there, or not acting
    there at all, e.g. ``wall_contact`` in free runs, ``body_resonance`` without claw slip).

    Where the effect acts is not always where the recalibrated sim fails: an effect whose
    speed signature a parameter of the sim can mimic (``velocity_drag`` in a gait without
    slip, through the thrust and resistance scales) leaves no structural residual in
    speed, and is found through its own observable instead; :func:`residual_bands` scores
    the band rule itself."""
    from threep_analysis.lab import generate as lab
    from threep_analysis.lab.params import resolve_effects
    from threep_analysis.lab.transmission import output_amplitude_mm

    def speeds(eff: dict) -> dict:
        return lab.expected_speeds(dataset_seed, preset, eff, randomize=True,
                                   rel_se=BAND_ENSEMBLE_REL_SE,
                                   max_steps_factor=BAND_ENSEMBLE_STEPS_FACTOR)

    def band(grid: list[float], on: np.ndarray, off: np.ndarray) -> list[float]:
        rel = np.abs(on - off) / np.maximum(np.abs(off), 1e-12)
        return [float(f) for f, r in zip(grid, rel, strict=True) if r >= threshold_rel]

    rows: list[dict] = []
    loco = [e for e in sorted(cause) if e in LOCOMOTION_EFFECTS]
    if loco:
        on = speeds(effects)
        for e in loco:
            off = speeds({**effects, e: 0.0})
            for setup in sorted(on):
                grid = sorted(on[setup])
                rows.append({"kind": "effect", "effect": e, "observable": "speed_vs_frequency",
                             "setup": setup,
                             "grid_hz": grid, "true_hz": band(
                                 grid, np.array([on[setup][f][0] for f in grid]),
                                 np.array([off[setup][f][0] for f in grid]))})
    trans = [e for e in sorted(cause) if e in TRANSMISSION_EFFECTS]
    if trans:
        p, _ = lab.dataset_parameters(dataset_seed, randomize=True)
        grid = [float(f) for f in lab.PRESETS[preset]["sweep_frequencies_hz"]]
        full = resolve_effects(effects)
        on_a = np.array([output_amplitude_mm(f, 1.0, p, full) for f in grid])
        for e in trans:
            off_a = np.array([output_amplitude_mm(f, 1.0, p, {**full, e: 0.0}) for f in grid])
            rows.append({"kind": "effect", "effect": e, "observable": "sweep_amplitude",
                         "setup": None,
                         "grid_hz": grid, "true_hz": band(grid, on_a, off_a)})
    return rows


def residual_bands(rep: dict, truth: dict, threshold_rel: float = BAND_THRESHOLD_REL) -> list[dict]:
    """Where the diagnosis's own recalibrated sim is truly wrong (truth side only): per
    full-amplitude setup, the frequencies where the lab's expected speed (the truth's
    ``ensemble_speed_mm_s``) differs from the sim's prediction in ``report.where`` by
    >= ``threshold_rel`` of the prediction -- the band rule's |z| > 1.96 with the declared
    tolerance and no sampling noise. Scores the ``where`` step itself, for every dataset
    (no-effect datasets too: the lab's always-on mechanisms the sim lacks). Rows as
    :func:`true_bands` with ``kind = "residual"``, ``effect = None``."""
    ens = truth.get("ensemble_speed_mm_s") or {}
    res = ((rep.get("where") or {}).get("speed_vs_frequency") or {}).get("residuals", [])
    rows = []
    for setup in sorted(ens):
        grid, true = [], []
        for x in sorted((x for x in res if x["setup"] == setup and float(x["amplitude"]) == 1.0),
                        key=lambda x: x["frequency_hz"]):
            e = ens[setup].get(f"{float(x['frequency_hz']):g}")
            if e is None:
                continue
            grid.append(float(x["frequency_hz"]))
            if abs(e["mean"] - x["pred"]) >= threshold_rel * abs(x["pred"]):
                true.append(float(x["frequency_hz"]))
        if grid:
            rows.append({"kind": "residual", "effect": None, "observable": "speed_vs_frequency",
                         "setup": setup, "grid_hz": grid, "true_hz": true})
    return rows


def _diagnosed_bands(rep: dict, observable: str, setup: str | None) -> list[list[float]] | None:
    """The diagnosis's named bands of ``observable`` (None when it has no such entry)."""
    where = rep.get("where") or {}
    if observable == "speed_vs_frequency":
        for c in (where.get("speed_vs_frequency") or {}).get("conditions", []):
            if c["setup"] == setup and float(c["amplitude"]) == 1.0:
                return c["bands_hz"]
        return None
    sweep = (where.get("transmission") or {}).get("sweep_amplitude")
    return None if sweep is None else sweep["bands_hz"]


def _named_speed_bands(rep: dict) -> bool:
    """Whether the diagnosis names any full-amplitude speed band (any setup)."""
    conds = ((rep.get("where") or {}).get("speed_vs_frequency") or {}).get("conditions", [])
    return any(c["bands_hz"] for c in conds if float(c["amplitude"]) == 1.0)


def band_scores(rep: dict, bands: list[dict]) -> list[dict]:
    """Score the diagnosis's named bands (``report.where``) against true-band rows of
    :func:`residual_bands` or :func:`true_bands`.

    Per row: the diagnosed frequencies (design frequencies inside a named band of the same
    observable and setup, full amplitude), ``edge_errors_hz`` = |lowest true - lowest
    diagnosed| and |highest true - highest diagnosed| (None unless both are non-empty),
    ``missed`` (a true band but nothing named), and the Jaccard overlap of the two
    frequency sets (1 when both are empty)."""
    out = []
    for b in bands:
        named = _diagnosed_bands(rep, b["observable"], b["setup"])
        diag = [f for f in b["grid_hz"] if any(lo <= f <= hi for lo, hi in (named or []))]
        t, d = set(b["true_hz"]), set(diag)
        union = t | d
        edges = ([abs(min(t) - min(d)), abs(max(t) - max(d))] if t and d else None)
        out.append({**{k: b.get(k) for k in ("kind", "effect", "observable", "setup", "true_hz")},
                    "diagnosed_hz": diag, "edge_errors_hz": edges,
                    "missed": bool(t) and not d,
                    "jaccard": len(t & d) / len(union) if union else 1.0})
    return out


def _band_summary(rows: list[dict]) -> dict:
    """Counts and medians of :func:`band_scores` rows: ``n_missed`` (a true band, nothing
    named), ``n_spurious`` (no true band, a band named: e.g. free runs of a tunnel-only
    effect, where the recalibrated sim's compromise between setups leaves a residual),
    edge errors (two per located band) and the Jaccard overlap of rows with a true band."""
    with_true = [r for r in rows if r["true_hz"]]
    edges = [e for r in with_true if r["edge_errors_hz"] for e in r["edge_errors_hz"]]
    jac = [r["jaccard"] for r in with_true]
    return {"n_with_true_band": len(with_true), "n_without_true_band": len(rows) - len(with_true),
            "n_missed": sum(r["missed"] for r in with_true),
            "n_spurious": sum(bool(r["diagnosed_hz"]) for r in rows if not r["true_hz"]),
            "edge_abs_error_hz_median": float(np.median(edges)) if edges else None,
            "edge_abs_error_hz_p90": float(np.percentile(edges, 90)) if edges else None,
            "jaccard_median": float(np.median(jac)) if jac else None}


def aggregate(results: list[dict]) -> dict:
    """Attribution accuracy, confusion matrix (true effect -> predicted effects, per
    effect), false-attribution rate on no-effect datasets, localization error of band
    edges (``band_localization``: the named bands of ``report.where``, :func:`band_scores`,
    against where the recalibrated sim truly fails, ``residual`` (:func:`residual_bands`),
    and against where the hidden effects act, ``effect`` (:func:`true_bands`, also per
    effect); plus the rate of no-effect datasets with a named full-amplitude speed band)
    and of the resonance mode, held-out gap closure.

    Confusion: each dataset adds to the row of every hidden effect (``none`` when there is
    none) one count per diagnosed effect that is this hidden effect or is not hidden at
    all (``unexplained`` / ``none`` when nothing is diagnosed); the other hidden effect of
    a two-effect cause, when diagnosed, counts only in its own row, and a hidden effect
    missed while its co-effect was found counts as ``none``. A perfect benchmark is
    therefore diagonal, and every row sums to at least its number of datasets.

    ``accuracy`` scores the verdict (:func:`score_verdict`: status and effects, as the
    issue's target); ``n_correct_partially_explained`` counts the correct verdicts that
    are ``partially_explained`` and ``accuracy_explained_only`` the accuracy when a
    library-only cause must be ``explained`` (a residual left by a library effect's form
    then counts as a miss). Datasets with an out-of-library effect form their own
    confusion row ``out_of_library`` and are not no-effect datasets.
    ``selection_accuracy`` scores only which effects the selection chose over all
    subsystems (``selected``), whether or not the final model then passed the absolute
    test: it separates "the wrong mechanism" from "the right mechanism, whose candidate
    form does not fit" (an ``unexplained`` verdict with the right selection). Results
    without ``selected`` are left out of it (``n_selection``)."""
    n = len(results)
    acc = float(np.mean([r["correct"] for r in results])) if n else float("nan")
    with_sel = [r for r in results if r.get("selected") is not None]
    sel_ok = [sorted({e for v in r["selected"].values() for e in v}) == sorted(r["true_effects"])
              for r in with_sel]
    sel_acc = float(np.mean(sel_ok)) if sel_ok else None
    unexpl_right = sum(ok for r, ok in zip(with_sel, sel_ok, strict=True)
                       if r["status"] == "unexplained")
    def outside(r: dict) -> bool:
        return bool(r.get("true_out_of_library"))

    none = [r for r in results if not r["true_effects"] and not outside(r)]
    false_attr = float(np.mean([bool(r["predicted_effects"]) for r in none])) if none else None
    n_partial = sum(bool(r["correct"]) and r["status"] == "partially_explained" for r in results)
    strict = [bool(r["correct"]) and not (r["status"] == "partially_explained" and not outside(r))
              for r in results]
    labels = ["none", *EFFECT_NAMES] + (["out_of_library"] if any(map(outside, results)) else [])
    conf = {t: {p: 0 for p in [*labels, "unexplained"]} for t in labels}
    for r in results:
        ts = (r["true_effects"] + (["out_of_library"] if outside(r) else [])) or ["none"]
        ps = r["predicted_effects"] or (["unexplained"] if r["status"] == "unexplained" else ["none"])
        for t in ts:
            # a correctly diagnosed co-effect of a two-effect cause is not a confusion of t;
            # when only that co-effect was found, t itself was missed ("none")
            for p in [p for p in ps if p == t or p not in ts] or ["none"]:
                conf[t][p] += 1
    loc = [r["resonance_f0_error_hz"] for r in results if r["resonance_f0_error_hz"] is not None]
    brows = [b for r in results for b in r.get("bands") or []]
    eff_rows = [b for b in brows if b.get("kind", "effect") == "effect"]
    band_loc = {"threshold_rel": BAND_THRESHOLD_REL,
                "residual": _band_summary([b for b in brows if b.get("kind") == "residual"]),
                "effect": {**_band_summary(eff_rows), "per_effect": {
                    e: _band_summary([b for b in eff_rows if b["effect"] == e])
                    for e in EFFECT_NAMES if any(b["effect"] == e for b in eff_rows)}}}
    nb = [r["no_effect_speed_bands"] for r in none if r.get("no_effect_speed_bands") is not None]
    band_loc["no_effect_speed_band_rate"] = float(np.mean(nb)) if nb else None
    cl = [r["closed_fraction"] for r in results if r["true_effects"]]
    return {"n": n, "accuracy": acc, "n_correct_partially_explained": int(n_partial),
            "accuracy_explained_only": float(np.mean(strict)) if n else float("nan"),
            "false_attribution_rate_no_effect": false_attr,
            "n_no_effect": len(none), "confusion": conf,
            "selection_accuracy": sel_acc, "n_selection": len(with_sel),
            "n_unexplained_with_right_selection": int(unexpl_right),
            "resonance_f0_abs_error_hz_median": float(np.median(loc)) if loc else None,
            "band_localization": band_loc,
            "heldout_closed_fraction_median": float(np.median(cl)) if cl else None,
            "datasets": results}


def run_benchmark(n: int, seed: int, out_dir: PathLike, *, preset: str = BENCH_PRESET,
                  n_boot_test: int = DEFAULT_N_BOOT_TEST, causes: list[dict[str, float]] | None = None,
                  figure: bool = True, progress: ProgressCallback | None = None) -> dict:
    """Run :func:`run_one` for indices 0..n-1 serially, aggregate, write
    ``out_dir/benchmark.json`` (and ``out_dir/benchmark.png``).

    ``causes`` (one dict per index) replaces the random draws (designed checks);
    ``preset`` and ``n_boot_test`` trade fidelity for time (the default tests use
    :data:`TINY_PRESET` and few bootstrap replicates). ``progress(done, total, label)``,
    if given, is called before the first and after each dataset
    (:mod:`threep_analysis.progress`) after each of the :data:`RUN_STAGES` of each dataset;
    it changes nothing computed."""
    out = Path(out_dir)
    if causes is not None and len(causes) != int(n):
        raise ValueError(f"causes: need {n} entries, got {len(causes)}")
    res: list[dict] = []
    total = len(RUN_STAGES) * int(n)
    if progress is not None:
        progress(0, total, "")
    for i in range(int(n)):
        def stage(name: str, i: int = i) -> None:
            if progress is not None:
                progress(len(RUN_STAGES) * i + RUN_STAGES.index(name) + 1, total,
                         f"b{i:03d} {name}")

        res.append(run_one(i, seed, out / "work", n_boot_test=n_boot_test, preset=preset,
                           cause=None if causes is None else causes[i], on_stage=stage))
    agg = aggregate(res)
    agg.update({"preset": preset, "seed": int(seed), "n_boot_test": int(n_boot_test)})
    write_json(out / "benchmark.json", agg)
    if figure:
        _figure(agg, out / "benchmark.png")
    return agg


def _figure(agg: dict, path: Path) -> None:
    from threep_analysis.atomic import atomic_path
    from threep_analysis.figures._common import new_figure, style

    conf = agg["confusion"]
    rows = list(conf)
    cols = list(next(iter(conf.values())))
    m = np.array([[conf[r][c] for c in cols] for r in rows], float)
    with style():
        fig = new_figure(6.5, 3.8)
        ax = fig.add_subplot(111)
        ax.imshow(m, cmap="Greys")
        ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right", fontsize=6)
        ax.set_yticks(range(len(rows)), rows, fontsize=6)
        for i in range(len(rows)):
            for j in range(len(cols)):
                if m[i, j]:
                    ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", fontsize=6, color="tab:red")
        ax.set_xlabel("diagnosed")
        ax.set_ylabel("hidden cause")
        sel = agg.get("selection_accuracy")
        ax.set_title(f"verdict accuracy {agg['accuracy']:.2f}"
                     + ("" if sel is None else f", selection accuracy {sel:.2f}")
                     + f" (n = {agg['n']})", fontsize=8)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=150, metadata={"Software": None})
