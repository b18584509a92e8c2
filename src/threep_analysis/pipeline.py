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

    s = sub.add_parser("summary")
    s.add_argument("parts", nargs="+", type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.set_defaults(func=lambda a: _summary().write_summary(a.parts, a.out))
    return p


def _stages():
    from threep_analysis.measure import stages

    return stages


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
