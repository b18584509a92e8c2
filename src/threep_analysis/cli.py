"""The ``threep`` command line: validate data, run the virtual lab, sweep models, view trials.

Subcommands import their implementation lazily so ``threep --help`` is instant. Bad input
(a :class:`~threep_analysis.io.errors.DataError`) becomes a readable report on stderr and
exit code 2 — never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

EXIT_BAD_INPUT = 2


def _cmd_validate(args: argparse.Namespace) -> int:
    from threep_analysis.io.validate import errors, format_report, validate_dataset

    problems = validate_dataset(Path(args.dataset))
    report = format_report(problems, Path(args.dataset))
    if args.report:
        from threep_analysis.atomic import write_text

        write_text(args.report, report + "\n")
    if errors(problems):  # warnings alone: valid, printed on stdout
        print(report, file=sys.stderr)
        return EXIT_BAD_INPUT
    print(report)
    return 0


def _parse_effects(items: Sequence[str]) -> dict[str, float]:
    effects: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise SystemExit(f"threep: --effect wants NAME=STRENGTH, got {item!r}")
        try:
            effects[name.strip()] = float(value)
        except ValueError:
            raise SystemExit(f"threep: --effect {name}: strength {value!r} is not a number") from None
    return effects


def _cmd_lab_generate(args: argparse.Namespace) -> int:
    from threep_analysis.lab.generate import EFFECTS, generate_dataset

    effects = _parse_effects(args.effect or [])
    unknown = sorted(set(effects) - set(EFFECTS))
    if unknown:
        print(
            f"threep lab generate: unknown effect(s) {', '.join(unknown)}; "
            f"known: {', '.join(sorted(EFFECTS))}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    generate_dataset(
        Path(args.out),
        Path(args.truth),
        seed=args.seed,
        preset=args.preset,
        effects=effects,
        randomize=args.randomize,
    )
    print(f"wrote {args.out} (truth: {args.truth})")
    return 0


def _cmd_model_sweep(args: argparse.Namespace) -> int:
    from threep_analysis.atomic import write_csv
    from threep_analysis.model.sweep import parse_freqs, sweep

    try:
        freqs = parse_freqs(args.freqs)
    except ValueError as exc:
        print(f"threep model sweep: --freqs {args.freqs!r}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    df = sweep(args.model, gamma=args.gamma, beta=args.beta, freqs_hz=freqs, seeds=args.seeds)
    write_csv(args.out, df)
    print(f"wrote {args.out} ({len(df)} frequencies)")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from threep_analysis.viewer.open import ViewerError, open_trial

    res = Path(args.results) / args.dataset
    rrd = Path(args.rrd) if args.rrd else res / "viewer" / f"{args.trial}.rrd"
    if args.save or not rrd.exists():
        if args.rrd:
            print(f"threep view: no recording {rrd}", file=sys.stderr)
            return EXIT_BAD_INPUT
        tables = [res / "tracks" / "locomotion.parquet", res / "locomotion" / "kinematics.parquet",
                  res / "locomotion" / "trials.csv"]
        missing = [str(t) for t in tables if not t.exists()]
        if missing:
            print(f"threep view: {', '.join(missing)} not found; run "
                  f"`snakemake --cores all all --config dataset={args.dataset}` first"
                  + ("" if args.dataset != "demo" else
                     " (or pass --dataset NAME for another dataset)"), file=sys.stderr)
            return EXIT_BAD_INPUT
        from threep_analysis.measure.summary import claw_threshold_mm_s
        from threep_analysis.pipeline import viewer_options
        from threep_analysis.viewer.batch import write_trial

        out = Path(args.save) if args.save else rrd
        thr = args.threshold if args.threshold is not None else claw_threshold_mm_s(res)
        write_trial(*tables, args.trial, out, dataset=args.dataset, threshold_mm_s=thr,
                    **viewer_options(res / "summary.json", res / "model" / "overlay" / "params.json"))
        print(f"wrote {out}")
        if args.save:
            return 0
    try:
        return open_trial(rrd, web=args.web, port=args.port)
    except ViewerError as exc:
        print(f"threep view: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _cmd_gap_diagnose(args: argparse.Namespace) -> int:
    from threep_analysis.gap.diagnose import diagnose_cli

    return diagnose_cli(args)


def _cmd_gap_benchmark(args: argparse.Namespace) -> int:
    from threep_analysis.gap.benchmark import benchmark_cli

    return benchmark_cli(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``threep`` (exposed for tests and docs)."""
    from threep_analysis.lab.params import PRESETS

    presets = sorted(PRESETS)
    p = argparse.ArgumentParser(
        prog="threep",
        description="Analysis pipeline for the 3P push-pull crawling robot (Zhou & Gravish 2020).",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    v = sub.add_parser("validate", help="check a raw dataset against the data contract")
    v.add_argument("dataset", help="dataset folder, e.g. data/raw/demo")
    v.add_argument("--report", help="also write the report to this file")
    v.set_defaults(func=_cmd_validate)

    lab = sub.add_parser("lab", help="the virtual lab (digital twin) that writes raw datasets")
    labsub = lab.add_subparsers(dest="lab_command", metavar="LAB_COMMAND", required=True)
    g = labsub.add_parser("generate", help="generate a raw dataset and its truth file")
    g.add_argument("--out", required=True, help="dataset folder to write (data/raw/NAME)")
    g.add_argument("--truth", required=True, help="truth JSON, outside the dataset folder")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--preset", default="paper", choices=presets)
    g.add_argument("--effect", action="append", metavar="NAME=STRENGTH",
                   help="switch/scale a physical effect (0 = off); repeatable")
    g.add_argument("--randomize", action="store_true",
                   help="draw every physical constant from its plausible range")
    g.set_defaults(func=_cmd_lab_generate)

    m = sub.add_parser("model", help="two-anchor locomotion models")
    msub = m.add_subparsers(dest="model_command", metavar="MODEL_COMMAND", required=True)
    s = msub.add_parser("sweep", help="mean speed vs frequency of a model")
    s.add_argument("--model", required=True, choices=["deterministic", "stochastic"])
    s.add_argument("--gamma", type=float, default=1.0, help="force asymmetry |F-max|/|F+max|")
    s.add_argument("--beta", type=float, default=0.3, help="slipping/sticking thrust ratio")
    s.add_argument("--freqs", default="10:250:10", help="START:STOP:STEP in Hz (inclusive)")
    s.add_argument("--seeds", type=int, default=1, help="Monte Carlo seeds (stochastic)")
    s.add_argument("--out", required=True, help="output CSV")
    s.set_defaults(func=_cmd_model_sweep)

    gp = sub.add_parser("gap", help="sim-to-real gap diagnosis")
    gsub = gp.add_subparsers(dest="gap_command", metavar="GAP_COMMAND", required=True)
    d = gsub.add_parser("diagnose", help="diagnose the model-vs-experiment gap of a dataset")
    d.add_argument("dataset", help="dataset name under results/ (or a dataset folder)")
    d.add_argument("--results", default="results")
    d.add_argument("--raw-dir", default="data/raw",
                   help="folder of the raw datasets when DATASET is a name (default data/raw)")
    d.add_argument("--out", help="output folder (default results/<dataset>/gap)")
    d.set_defaults(func=_cmd_gap_diagnose)
    b = gsub.add_parser("benchmark", help="blind benchmark of the diagnosis on virtual-lab data")
    b.add_argument("--n", type=int, default=40)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--out", default="results/benchmark")
    b.add_argument("--preset", default=None, choices=presets,
                   help="lab preset of the generated datasets (default gap_protocol: 3 trials "
                        "per condition, 13 frequencies)")
    b.add_argument("--n-boot-test", type=int, default=None,
                   help="parametric-bootstrap replicates of the absolute test (default 19; "
                        "p resolution 1/(B+1))")
    b.set_defaults(func=_cmd_gap_benchmark)

    vw = sub.add_parser("view", help="open a trial's rerun recording")
    vw.add_argument("trial", help="trial id")
    vw.add_argument("--dataset", default="demo")
    vw.add_argument("--results", default="results")
    vw.add_argument("--rrd", help="open this .rrd instead of results/<dataset>/viewer/<trial>.rrd")
    vw.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1")
    vw.add_argument("--port", type=int, default=9090)
    vw.add_argument("--save", metavar="FILE", help="write the recording to FILE, don't open")
    vw.add_argument("--threshold", type=float, metavar="MM_S",
                    help="claw-state threshold drawn in the recording (default: the one the "
                    "claw states were classified with, from locomotion/locomotion.json)")
    vw.set_defaults(func=_cmd_view)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``threep``; returns the process exit code."""
    from threep_analysis.io.errors import DataError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DataError as exc:
        print(f"threep {args.command}: bad input\n{exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
