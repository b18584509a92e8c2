"""Entry points of the Snakemake rules: one function per stage, one CLI verb per function.

Rules call ``python -m threep_analysis.pipeline STAGE ...`` (a ``shell:`` job costs one
interpreter start; ``run:`` jobs would re-parse the whole workflow in a subprocess). Each
verb parses its arguments, calls exactly one package function and turns a
:class:`~threep_analysis.io.errors.DataError` into a readable report and exit code 2, and
an output that cannot be written (disk full, read-only folder: an ``OSError``, raised by
:func:`threep_analysis.atomic.atomic_path` as ``WriteError`` naming the output) into a
report and exit code 3, never a traceback.
Stages are batched per experiment type so a run has a handful of jobs, not one per trial.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from threep_analysis.atomic import EXIT_CANNOT_WRITE
from threep_analysis.io.errors import DataError
from threep_analysis.units import UM_TO_MM

EXIT_BAD_INPUT = 2


def ingest(dataset_dir: Path, experiment: str, out_path: Path) -> None:
    """Validate the dataset, then write the tidy 3-D tracks of one experiment type.

    Validation covers dataset.yaml, trials.csv, the calibrations and every data file of
    this experiment type (so an edit to one experiment's files re-runs only its jobs); a
    problem stops this job before it writes anything, and Snakemake then stops the run.
    Another experiment's tracks may already be complete by then. Output:
    ``tracks/<experiment>.parquet`` with the columns documented in docs/contributing.md.
    """
    from threep_analysis.atomic import atomic_path
    from threep_analysis.io.dataset import load_dataset, load_tracks
    from threep_analysis.io.plan import claw_tracks

    ds = load_dataset(dataset_dir, validate=True, experiments=[experiment])
    ids = ds.trials.loc[ds.trials["experiment"] == experiment, "trial"].tolist()
    df = load_tracks(ds, ids)
    if experiment == "locomotion" and not claw_tracks(ds.meta):
        # without claw tracks (dataset.yaml names no claw points) the table keeps its claw
        # columns, untracked (NaN): every reader sees "claws not tracked", not a new layout
        for role in ("claw_front", "claw_rear"):
            for c in ("x_mm", "y_mm", "z_mm", "res_px"):
                df[f"{role}_{c}"] = float("nan")
    with atomic_path(out_path) as tmp:
        df.to_parquet(tmp, index=False)


def ingest_forces(dataset_dir: Path, out_path: Path) -> None:
    """Validate the dataset's force traces and write them as one tidy table.

    Like :func:`ingest` for the tracked experiments: dataset.yaml, trials.csv and every
    force file are checked first (a problem stops the job before it writes anything), so a
    bad force file stops the run at the start instead of in the friction stage, which
    waits for the stopping fits. Output ``tracks/forces.parquet``: ``trial, experiment,
    time_s, force_mN, stage_mm`` (NaN where a trace has no stage column)."""
    import numpy as np
    import pandas as pd

    from threep_analysis.atomic import atomic_path
    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.io.forces import load_force
    from threep_analysis.io.validate import FORCE

    ds = load_dataset(dataset_dir, validate=True, experiments=sorted(FORCE))
    rows = ds.trials[ds.trials["experiment"].isin(FORCE)]
    parts = []
    for tid, exp in zip(rows["trial"], rows["experiment"], strict=True):
        f = load_force(ds, tid)
        parts.append(pd.DataFrame({
            "trial": tid, "experiment": exp, "time_s": f["time_s"].to_numpy(float),
            "force_mN": f["force_mN"].to_numpy(float),
            "stage_mm": f["stage_mm"].to_numpy(float) if "stage_mm" in f else np.nan}))
    cols = ["trial", "experiment", "time_s", "force_mN", "stage_mm"]
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    with atomic_path(out_path) as tmp:
        df[cols].to_parquet(tmp, index=False)


def _quantities(paths: Sequence[Path | str]) -> dict:
    """Merged ``quantities`` of stage JSON files (or summary.json); missing files skipped."""
    import json

    q: dict = {}
    for p in paths:
        if p and Path(p).is_file():
            q.update(json.loads(Path(p).read_text(encoding="utf-8")).get("quantities", {}))
    return q


def _summary_value(q: dict, key: str, sources: Sequence[Path]):
    entry = q.get(key)
    if entry is None or entry.get("value") is None:
        names = ", ".join(str(s) for s in sources)
        from threep_analysis.model.overlay import OverlayNotFitted

        raise OverlayNotFitted(f"{names}: {key} is missing; the model overlay needs it")
    return entry["value"]


def full_drive_claw_amplitude_mm(tracks_parquet: Path, trials_csv: Path) -> float:
    """Median measured claw amplitude (mm) of the used full-drive locomotion trials."""
    import numpy as np
    import pandas as pd

    from threep_analysis.measure.stroke import claw_amplitudes
    from threep_analysis.tables import read_result_csv

    trials = read_result_csv(trials_csv)
    used = trials["used"].astype(str).str.lower().isin(("true", "1"))
    full = trials[used & np.isclose(trials["amplitude"].astype(float), 1.0)]
    if full.empty:
        from threep_analysis.model.overlay import OverlayNotFitted

        raise OverlayNotFitted(f"{trials_csv}: no used full-amplitude locomotion trial to "
                               "measure the claw amplitude from")
    cols = ["trial", "time_s"] + [f"{r}_{x}_mm" for r in ("body", "claw_front", "claw_rear")
                                  for x in "xy"]
    try:
        tracks = pd.read_parquet(tracks_parquet, columns=cols)
    except Exception as exc:  # noqa: BLE001 - any unreadable/claw-less table is bad input
        raise DataError(f"{tracks_parquet}: cannot read claw tracks ({exc})") from None
    tracks = tracks[tracks["trial"].isin(set(full["trial"]))]
    amps = claw_amplitudes(tracks, dict(zip(full["trial"].astype(str),
                                            full["frequency_hz"].astype(float), strict=True)))
    amps = amps[np.isfinite(amps)]
    if amps.empty:
        from threep_analysis.model.overlay import OverlayNotFitted

        raise OverlayNotFitted(f"{tracks_parquet}: claw amplitude could not be measured (claws "
                               "not tracked for 3 drive periods in any full-amplitude trial)")
    return float(np.median(amps))


def model_overlay(dataset_dir: Path, conditions_csv: Path, stage_jsons: Sequence[Path],
                  out_dir: Path, seed: int = 0, tracks_parquet: Path | None = None,
                  trials_csv: Path | None = None) -> None:
    """Fit the stochastic two-anchor model to the full-amplitude tunnel runs and predict the
    other conditions (Fig. 8a dashed lines); writes ``model/`` tables and params.

    Inputs are measured only: condition means (locomotion stage), the claw-state fit and
    the transmission's effective length (stage JSONs), the claw amplitude measured from the
    locomotion claw tracks (the bench output when no tracks are given), and the robot
    constants of dataset.yaml.
    """

    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.model.overlay import (
        OverlayNotFitted,
        write_not_fitted,
        write_overlay,
    )

    ds = load_dataset(dataset_dir, validate=False)
    robot = ds.meta["robot"]
    summary = _quantities(stage_jsons)
    try:
        result = _fit_overlay(ds, robot, summary, conditions_csv, stage_jsons, seed,
                              tracks_parquet, trials_csv)
    except OverlayNotFitted as exc:  # valid tables, too thin for the fit: say why, no model
        write_not_fitted(out_dir, str(exc))
        print(f"model overlay not fitted: {exc}", file=sys.stderr)
        return
    write_overlay(result, out_dir)


def _fit_overlay(ds, robot, summary, conditions_csv, stage_jsons, seed, tracks_parquet,
                 trials_csv):
    from threep_analysis.model.overlay import fit_overlay
    from threep_analysis.tables import read_result_csv

    cond = read_result_csv(conditions_csv).rename(
        columns={"speed_mean_mm_s": "mean_speed_mm_s", "speed_sd_mm_s": "sd_mm_s"})
    claw_fit = {"p_forward": _summary_value(summary, "claws.p_forward", stage_jsons),
                "p_stick": _summary_value(summary, "claws.p_stick", stage_jsons)}
    if tracks_parquet is not None and trials_csv is not None:
        amp = full_drive_claw_amplitude_mm(tracks_parquet, trials_csv)  # measured claw stroke
    else:
        amp = _summary_value(summary, "transmission.output_amplitude_mm", stage_jsons)
    ratio = _summary_value(summary, "transmission.effective_length_ratio", stage_jsons)
    result = fit_overlay(
        cond[["setup", "amplitude", "frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n"]],
        claw_fit, float(amp), effective_length_ratio=float(ratio),
        link_length_mm=float(robot["link_length_mm"]), alpha0_deg=float(robot["alpha0_deg"]),
        input_amplitude_mm=float(robot["input_amplitude_um"]) * UM_TO_MM, seed=seed,
        source=str(conditions_csv))
    return result


def viewer_options(summary_json: Path | Sequence[Path] | None,
                   overlay_params_json: Path | None) -> dict:
    """Keyword options for the viewer from measured results: the full-drive claw amplitude
    (reference velocity A w |sin wt|) and the fitted model's velocity for a trial.

    Missing inputs (or an overlay the job could not fit) just leave the corresponding
    series out of the recording.
    """
    import json

    opts: dict = {}
    paths = [summary_json] if isinstance(summary_json, str | Path) else list(summary_json or [])
    q = _quantities(paths)
    if q:
        amp = (q.get("transmission.output_amplitude_mm") or {}).get("value")
        if amp is not None:
            opts["amplitude_mm"] = float(amp)
    if overlay_params_json and Path(overlay_params_json).is_file():
        params = json.loads(Path(overlay_params_json).read_text(encoding="utf-8"))
    else:
        params = None
    if params is not None and params.get("status") != "not_fitted":  # not fitted: no model
        opts["model_velocity"] = _model_velocity_fn(params)
        full = params.get("values", {}).get("amplitude_mm_full", opts.get("amplitude_mm"))
        ratios = {float(k): float(r) for k, r in params.get("amplitude_ratio", {}).items()}
        if full is not None and ratios:  # eq. 3 is nonlinear: half drive is not half stroke
            opts["amplitude_mm"] = lambda meta: full * ratios.get(
                float(meta.get("amplitude") or 1.0), float(meta.get("amplitude") or 1.0))
    return opts


def _model_velocity_fn(params: dict):
    """``f(meta, time_s) -> vel_mm_s``: the fitted stochastic model's body velocity."""
    import numpy as np

    from threep_analysis.model.params import ClawSlipModel, TwoAnchorParams
    from threep_analysis.model.two_anchor import velocity_trace

    v = params["values"]
    ratios = {float(k): float(r) for k, r in params.get("amplitude_ratio", {}).items()}
    slip = ClawSlipModel.from_claw_fit(params["claw_fit"])

    def model_velocity(meta, time_s):
        f = float(meta["frequency_hz"])
        amp = float(meta.get("amplitude") or 1.0)
        ratio = ratios.get(amp, amp)
        tp = TwoAnchorParams(amplitude_mm=float(v["amplitude_mm_full"]) * ratio,
                             a_plus_mm_s2=float(v["a_plus_mm_s2"]), gamma=float(v["gamma"]),
                             beta=float(v["beta"]), slip=slip)
        t = np.asarray(time_s, float)
        n_cycles = max(1, int(np.ceil((t[-1] - t[0]) * f)) + 1)
        tr = velocity_trace(tp, f, n_cycles=n_cycles, samples_per_cycle=200, seed=0)
        return np.interp(t - t[0], tr["time_s"].to_numpy(), tr["speed_mm_s"].to_numpy())

    return model_velocity


def viewer(results_dir: Path, out_dir: Path, trials, dataset: str,
           threshold_mm_s: float = 35.0) -> None:
    """Write the rerun recordings of the chosen locomotion trials and ``index.json``."""
    from threep_analysis.viewer.batch import write_recordings

    res = Path(results_dir)
    opts = viewer_options(res / "transmission" / "transmission.json",
                          res / "model" / "overlay" / "params.json")
    write_recordings(res / "tracks" / "locomotion.parquet",
                     res / "locomotion" / "kinematics.parquet", res / "locomotion" / "trials.csv",
                     out_dir, trials, dataset=dataset, threshold_mm_s=threshold_mm_s, **opts)


def figures(dataset_dir: Path, results_dir: Path, fig10_dir: Path | None,
            overlay_curves: Path | None, only: Sequence[str] | None) -> None:
    """Build the requested figures. One the stage outputs cannot support (no locomotion
    trial used, no claw fit, no stopping trial fitted, ...: decided here, at job time,
    because usability is known only after the stages) is written as a "not drawn"
    placeholder, listed with its reason in ``figures/skipped.json`` and printed as a
    ``not drawn: NAME: REASON`` line on stderr (the workflow shows it)."""
    from threep_analysis.figures.build import build_figures, write_not_drawn

    built, skipped = build_figures(dataset_dir, results_dir, None, overlay_curves, fig10_dir,
                                   only)
    for name, r in built.items():
        print(f"built {name}: {r.png}")
    listing = write_not_drawn(Path(results_dir) / "figures", skipped)
    for name, why in skipped.items():
        print(f"not drawn: {name}: {why} (placeholder; listed in {listing})", file=sys.stderr)


def gap_benchmark_one(index: int, seed: int, work_dir: Path, out_json: Path) -> None:
    """One blind-benchmark dataset: generate (hidden cause), measure, diagnose, score."""
    from threep_analysis.atomic import write_json
    from threep_analysis.gap.benchmark import run_one

    write_json(out_json, run_one(index, seed, work_dir))


def gap_benchmark_aggregate(parts: Sequence[Path], out_dir: Path) -> None:
    """Score all benchmark datasets: benchmark.json and the confusion-matrix figure."""
    import json

    from threep_analysis.atomic import write_json
    from threep_analysis.gap.benchmark import _figure, aggregate

    results = [json.loads(Path(p).read_text(encoding="utf-8")) for p in parts]
    agg = aggregate(sorted(results, key=lambda r: r["index"]))
    write_json(Path(out_dir) / "benchmark.json", agg)
    _figure(agg, Path(out_dir) / "benchmark.png")


def _opt(path: str | None) -> Path | None:
    return Path(path) if path else None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m threep_analysis.pipeline")
    sub = p.add_subparsers(dest="stage", required=True)

    s = sub.add_parser("ingest")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--experiment", required=True)
    s.add_argument("--out", required=True, type=Path)
    s.set_defaults(func=lambda a: ingest(a.dataset, a.experiment, a.out))

    def boot(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--n-boot", type=int, default=2000)
        sp.add_argument("--seed", type=int, default=0)

    s = sub.add_parser("ingest-forces")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.set_defaults(func=lambda a: ingest_forces(a.dataset, a.out))

    s = sub.add_parser("transmission")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--bench", default="")
    s.add_argument("--sweep", default="")
    s.add_argument("--out", required=True, type=Path)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_transmission(
        a.dataset, _opt(a.bench), _opt(a.sweep), a.out, n_boot=a.n_boot, seed=a.seed))

    s = sub.add_parser("stopping")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--tracks", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_stopping(
        a.dataset, a.tracks, a.out, n_boot=a.n_boot, seed=a.seed))

    s = sub.add_parser("friction")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--stopping", default="")
    s.add_argument("--forces", default="", help="tracks/forces.parquet of ingest-forces "
                   "(default: read and check the raw force files)")
    s.add_argument("--out", required=True, type=Path)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_friction(
        a.dataset, _opt(a.stopping), a.out, n_boot=a.n_boot, seed=a.seed,
        forces_parquet=_opt(a.forces)))

    s = sub.add_parser("locomotion")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--tracks", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--threshold", type=float, default=35.0)
    s.add_argument("--dip-min-rel-depth", type=float, default=0.05)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_locomotion(
        a.dataset, a.tracks, a.out, threshold_mm_s=a.threshold, n_boot=a.n_boot, seed=a.seed,
        dip_min_rel_depth=a.dip_min_rel_depth))

    s = sub.add_parser("claws")
    s.add_argument("--kinematics", required=True, type=Path)
    s.add_argument("--trials", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_claws(
        a.kinematics, a.trials, a.out, n_boot=a.n_boot, seed=a.seed))

    s = sub.add_parser("model-overlay")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--conditions", required=True, type=Path)
    s.add_argument("--quantities", required=True, type=Path, nargs="+",
                   help="stage JSON files with the claw fit and transmission amplitude")
    s.add_argument("--tracks", type=Path, help="tracks/locomotion.parquet (claw amplitude)")
    s.add_argument("--trials", type=Path, help="locomotion/trials.csv")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=lambda a: model_overlay(a.dataset, a.conditions, a.quantities, a.out,
                                                seed=a.seed, tracks_parquet=a.tracks,
                                                trials_csv=a.trials))

    s = sub.add_parser("fig10-data")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--seeds", type=int, default=5)
    s.set_defaults(func=lambda a: _fig10().write_fig10(a.out, seeds=a.seeds))

    s = sub.add_parser("viewer")
    s.add_argument("--results", required=True, type=Path, help="results/<dataset>")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--dataset", required=True)
    s.add_argument("--trials", default="default", help="default, all, or comma-separated ids")
    s.add_argument("--threshold", type=float, default=35.0)
    s.set_defaults(func=lambda a: viewer(
        a.results, a.out, a.trials if a.trials in ("default", "all") else a.trials.split(","),
        a.dataset, a.threshold))

    s = sub.add_parser("figures")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--results", required=True, type=Path)
    s.add_argument("--fig10-dir", type=Path)
    s.add_argument("--overlay-curves", type=Path)
    s.add_argument("--only", nargs="+")
    s.set_defaults(func=lambda a: figures(a.dataset, a.results, a.fig10_dir, a.overlay_curves,
                                          a.only))

    s = sub.add_parser("gap-bench-one")
    s.add_argument("--index", required=True, type=int)
    s.add_argument("--seed", required=True, type=int)
    s.add_argument("--work", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.set_defaults(func=lambda a: gap_benchmark_one(a.index, a.seed, a.work, a.out))

    s = sub.add_parser("gap-bench-aggregate")
    s.add_argument("parts", nargs="+", type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.set_defaults(func=lambda a: gap_benchmark_aggregate(a.parts, a.out))

    s = sub.add_parser("summary")
    s.add_argument("parts", nargs="+", type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.set_defaults(func=lambda a: _summary().write_summary(a.parts, a.out))
    return p


def _stages():
    from threep_analysis.measure import stages

    return stages


def _fig10():
    from threep_analysis.model import fig10

    return fig10


def _summary():
    from threep_analysis.measure import summary

    return summary


def main(argv: Sequence[str] | None = None) -> int:
    """Run one stage; exit code 2 with a report on bad input, 3 when an output cannot be
    written (the report names it; its temporary was removed, nothing partial is left)."""
    from threep_analysis.atomic import WriteError

    args = _parser().parse_args(argv)
    try:
        args.func(args)
    except DataError as exc:
        print(f"[{args.stage}] bad input:\n{exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WriteError as exc:
        print(f"[{args.stage}] cannot write an output:\n{exc}", file=sys.stderr)
        return EXIT_CANNOT_WRITE
    except OSError as exc:  # outside the atomic writer: a file or folder it could not use
        where = f"{os.fsdecode(exc.filename)}: " if exc.filename is not None else ""
        print(f"[{args.stage}] file system error:\n{where}{exc.strerror or exc}; outputs are "
              "written atomically, so no file under a final name is partial", file=sys.stderr)
        return EXIT_CANNOT_WRITE
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
