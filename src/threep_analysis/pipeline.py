"""Entry points of the Snakemake rules: one function per stage, one CLI verb per function.

Rules call ``python -m threep_analysis.pipeline STAGE ...`` (a ``shell:`` job costs one
interpreter start; ``run:`` jobs would re-parse the whole workflow in a subprocess). Each
verb parses its arguments, calls exactly one package function and turns a
:class:`~threep_analysis.io.errors.DataError` into a readable report and exit code 2.
Stages are batched per experiment type so a run has a handful of jobs, not one per trial.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from threep_analysis.io.errors import DataError
from threep_analysis.units import UM_TO_MM

EXIT_BAD_INPUT = 2


def ingest(dataset_dir: Path, experiment: str, out_path: Path) -> None:
    """Validate the dataset, then write the tidy 3-D tracks of one experiment type.

    Validation covers the whole dataset (fail fast: a bad file anywhere stops the run
    before any result is written). Output: ``tracks/<experiment>.parquet`` with the
    columns documented in docs/contributing.md.
    """
    from threep_analysis.atomic import atomic_path
    from threep_analysis.io.dataset import load_dataset, load_tracks

    ds = load_dataset(dataset_dir, validate=True, experiments=[experiment])
    ids = ds.trials.loc[ds.trials["experiment"] == experiment, "trial"].tolist()
    df = load_tracks(ds, ids)
    with atomic_path(out_path) as tmp:
        df.to_parquet(tmp, index=False)


def _summary_value(summary: dict, key: str, source: Path):
    entry = summary.get("quantities", {}).get(key)
    if entry is None or entry.get("value") is None:
        raise DataError(f"{source}: {key} is missing; the model overlay needs it")
    return entry["value"]


def model_overlay(dataset_dir: Path, conditions_csv: Path, summary_json: Path,
                  out_dir: Path, seed: int = 0) -> None:
    """Fit the stochastic two-anchor model to the full-amplitude tunnel runs and predict the
    other conditions (Fig. 8a dashed lines); writes ``model/`` tables and params.

    Inputs are measured only: condition means (locomotion stage), the claw-state fit and
    the transmission's output amplitude / effective length (summary.json), and the robot
    constants of dataset.yaml.
    """
    import json

    import pandas as pd

    from threep_analysis.io.dataset import load_dataset
    from threep_analysis.model.overlay import fit_overlay, write_overlay

    ds = load_dataset(dataset_dir, validate=False)
    robot = ds.meta["robot"]
    summary = json.loads(Path(summary_json).read_text(encoding="utf-8"))
    cond = pd.read_csv(conditions_csv).rename(
        columns={"speed_mean_mm_s": "mean_speed_mm_s", "speed_sd_mm_s": "sd_mm_s"})
    claw_fit = {"p_forward": _summary_value(summary, "claws.p_forward", summary_json),
                "p_stick": _summary_value(summary, "claws.p_stick", summary_json)}
    amp = _summary_value(summary, "transmission.output_amplitude_mm", summary_json)
    ratio = _summary_value(summary, "transmission.effective_length_ratio", summary_json)
    result = fit_overlay(
        cond[["setup", "amplitude", "frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n"]],
        claw_fit, float(amp), effective_length_ratio=float(ratio),
        link_length_mm=float(robot["link_length_mm"]), alpha0_deg=float(robot["alpha0_deg"]),
        input_amplitude_mm=float(robot["input_amplitude_um"]) * UM_TO_MM, seed=seed,
        source=str(conditions_csv))
    write_overlay(result, out_dir)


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

    s = sub.add_parser("transmission")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--bench", default="")
    s.add_argument("--sweep", default="")
    s.add_argument("--out", required=True, type=Path)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_transmission(
        a.dataset, _opt(a.bench), _opt(a.sweep), a.out, n_boot=a.n_boot, seed=a.seed))

    s = sub.add_parser("friction")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--stopping", default="")
    s.add_argument("--out", required=True, type=Path)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_friction(
        a.dataset, _opt(a.stopping), a.out, n_boot=a.n_boot, seed=a.seed))

    s = sub.add_parser("locomotion")
    s.add_argument("--dataset", required=True, type=Path)
    s.add_argument("--tracks", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--threshold", type=float, default=35.0)
    boot(s)
    s.set_defaults(func=lambda a: _stages().run_locomotion(
        a.dataset, a.tracks, a.out, threshold_mm_s=a.threshold, n_boot=a.n_boot, seed=a.seed))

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
    s.add_argument("--summary", required=True, type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=lambda a: model_overlay(a.dataset, a.conditions, a.summary, a.out,
                                                seed=a.seed))

    s = sub.add_parser("fig10-data")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--seeds", type=int, default=5)
    s.set_defaults(func=lambda a: _fig10().write_fig10(a.out, seeds=a.seeds))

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
    """Run one stage; exit code 2 with a report on bad input."""
    args = _parser().parse_args(argv)
    try:
        args.func(args)
    except DataError as exc:
        print(f"[{args.stage}] bad input:\n{exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
