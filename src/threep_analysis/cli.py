"""The ``threep`` command line: draft and validate data, run the virtual lab, sweep models,
view trials.

Subcommands import their implementation lazily so ``threep --help`` is instant.

Errors have one form, ``threep <command>: error: <what is wrong and what to do>`` on stderr,
never a traceback:

- exit :data:`EXIT_USAGE` (2): the command line is wrong (an unknown option, a number out
  of its range, ``lab generate`` into an existing dataset or ``init`` over an existing
  dataset.yaml / trials.csv without ``--force``); one line.
- exit :data:`EXIT_BAD_DATA` (1): the data or the files named are wrong (a
  :class:`~threep_analysis.io.errors.DataError`, a dataset that fails validation, missing
  results, a file that cannot be written); the first line says what, the report follows.
- exit 130 after Ctrl-C, 143 after SIGTERM and 129 after SIGHUP: all three stop the
  command the same way (its cleanups run; ``lab generate`` leaves nothing), one line
  ``threep <command>: interrupted [(SIGTERM)]``.

Every numeric option is parsed by a :class:`Number` (or the ``--freqs`` / ``--effect``
parsers built on it): it refuses non-numbers, NaN/inf and values outside the option's
physical range, naming the option and the accepted range; the help of every numeric
option states its range and default. Long work (``lab generate``, ``gap benchmark``)
reports progress on stderr (:mod:`threep_analysis.progress`) and ends with the paths written.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

EXIT_BAD_DATA = 1
"""Exit code when the data or the files the command names are wrong."""
EXIT_USAGE = 2
"""Exit code when the command line is wrong (argparse's own code for usage errors)."""
EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C (128 + SIGINT)."""
EXIT_TERMINATED = 143
"""Exit code after SIGTERM (128 + SIGTERM), handled like Ctrl-C (cleanups run); after
SIGHUP (the terminal closed), handled the same way, 129."""

GAMMA_RANGE = (0.0, 1.0)
"""γ = |F-max| / |F+max| (eq. 15): 0 = no braking, 1 = isotropic claws; the claws of a
push-pull anchor grip at least as hard forward as backward (docs/model.md)."""
BETA_RANGE = (0.0, 1.0)
"""β = F+max,low / F+max,high (eq. 19): a slipping claw pushes at most as hard as a
gripping one; 1 = slipping changes nothing (docs/model.md)."""
SWEEP_FREQUENCY_MIN_HZ = 1.0
"""Lowest frequency of ``model sweep``: a tenth of the paper's lowest drive frequency
(10 Hz). Below it the models only repeat their quasi-static limit (speed proportional to
f), and near 0 their period 1/f overflows (1e-300 Hz divided by zero)."""
SWEEP_FREQUENCY_MAX_HZ = 1000.0
"""Highest frequency of ``model sweep``: four times the paper's highest drive frequency
(250 Hz, up to which it found the transmission rigid, as the model assumes)."""
SWEEP_MAX_FREQUENCIES = 1000
"""Most frequencies one ``model sweep`` solves."""
SWEEP_MAX_SEEDS = 1000
"""Most Monte Carlo seeds of one stochastic ``model sweep``."""
SEED_MAX = 2**32 - 1
"""Largest random seed accepted (seeds are non-negative integers)."""
BENCHMARK_MAX_N = 999
"""Most datasets of one ``gap benchmark``: dataset ``i`` has the lab seed
``1000 seed + i + 1`` (gap/benchmark.py), so with n <= 999 benchmarks of different seeds
never share a dataset."""
BENCHMARK_MAX_BOOT_TEST = 9999
"""Most parametric-bootstrap replicates of the benchmark's absolute test."""
PORT_RANGE = (1024, 65535)
"""TCP ports ``view --web`` may serve on (unprivileged ports)."""
CLAW_THRESHOLD_RANGE_MM_S = (0.0, 10000.0)
"""``view --threshold``: 0 < t <= 10000 mm/s, the range of ``claw_threshold_mm_s`` in
workflow/schemas/config.schema.yaml (a test keeps the two equal)."""
INIT_MAX_NOTES = 20
"""Notes (files skipped, offsets files, ...) ``init`` prints; the rest are counted."""
DEFAULT_GAMMA = 1.0
DEFAULT_BETA = 0.3
DEFAULT_FREQS = "10:250:10"


class UsageError(Exception):
    """The command line is wrong (exit :data:`EXIT_USAGE`); the message says what to change."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``<prog>: error: <message>``, exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


# --- numbers with a range ----------------------------------------------------------------


@dataclass(frozen=True)
class Number:
    """argparse ``type=`` for a number in a range: ``lo``/``hi`` (None = unbounded),
    ``lo_open``/``hi_open`` for strict bounds, ``integer`` for whole numbers, ``unit`` and
    ``symbol`` for the messages (``0 <= G <= 1``). NaN and inf are always refused."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    unit: str = ""
    symbol: str = "x"

    @property
    def __name__(self) -> str:  # argparse names the type in some messages
        return "integer" if self.integer else "number"

    def describe(self) -> str:
        """The accepted range as text, e.g. ``0 <= G <= 1`` or ``integer N >= 1``."""
        def fmt(v: float) -> str:
            return f"{int(v)}" if self.integer else f"{v:g}"

        parts = []
        if self.lo is not None:
            parts.append(f"{fmt(self.lo)} {'<' if self.lo_open else '<='} ")
        parts.append(self.symbol)
        if self.hi is not None:
            parts.append(f" {'<' if self.hi_open else '<='} {fmt(self.hi)}")
        text = "".join(parts)
        if self.unit:
            text += f" {self.unit}"
        return ("integer " if self.integer else "") + text

    def check(self, value: float) -> bool:
        """True when ``value`` is finite and inside the range."""
        if not math.isfinite(value):
            return False
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return False
        return not (self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi)))

    def __call__(self, text: str) -> float | int:
        s = str(text).strip()
        try:
            value: float | int = int(s) if self.integer else float(s)
        except ValueError:
            kind = "an integer" if self.integer else "a number"
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {kind}; accepted: {self.describe()}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a finite number; accepted: {self.describe()}")
        if not self.check(value):
            raise argparse.ArgumentTypeError(
                f"{text} is out of range; accepted: {self.describe()}")
        return value


def _add_number(parser: argparse.ArgumentParser, flag: str, number: Number, default: Any,
                text: str, shown: str | None = None, **kw: Any) -> None:
    """Add a numeric option whose help says what it is, its range and its default
    (``shown`` describes the default when it is not a number, e.g. "from the results")."""
    shown = shown if shown is not None else default
    parser.add_argument(flag, type=number, default=default, metavar=number.symbol,
                        help=f"{text}; {number.describe()} (default: {shown})", **kw)


class Frequencies:
    """argparse ``type=`` of ``--freqs``: ``START:STOP:STEP`` (inclusive), ``START:STOP``
    (10 Hz step), ``a,b,c`` (no empty item) or one number; every frequency
    :data:`SWEEP_FREQUENCY_MIN_HZ` <= f <= :data:`SWEEP_FREQUENCY_MAX_HZ`, at most
    :data:`SWEEP_MAX_FREQUENCIES` of them."""

    __name__ = "frequency list"
    number = Number(lo=SWEEP_FREQUENCY_MIN_HZ, hi=SWEEP_FREQUENCY_MAX_HZ, unit="Hz", symbol="f")

    def describe(self) -> str:
        return (f"START:STOP:STEP (inclusive STOP >= START, STEP > 0), START:STOP or a,b,c; "
                f"each {self.number.describe()}, at most {SWEEP_MAX_FREQUENCIES} frequencies")

    def __call__(self, text: str) -> Any:
        import numpy as np

        from threep_analysis.model.sweep import parse_freqs

        try:
            freqs = parse_freqs(text, max_count=SWEEP_MAX_FREQUENCIES)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{exc}; accepted: {self.describe()}") from None
        bad = [f for f in freqs if not self.number.check(float(f))]
        if bad:
            raise argparse.ArgumentTypeError(
                f"{text!r}: {float(bad[0]):g} Hz is out of range; accepted: {self.describe()}")
        if freqs.size > SWEEP_MAX_FREQUENCIES:
            raise argparse.ArgumentTypeError(
                f"{text!r} gives {freqs.size} frequencies; accepted: {self.describe()}")
        return np.asarray(freqs, dtype=float)


class Effect:
    """argparse ``type=`` of ``--effect NAME=STRENGTH``: a known effect of the virtual lab
    and a strength in ``[0, EFFECT_STRENGTH_MAX[NAME]]`` (lab/params.py)."""

    __name__ = "effect"

    def __call__(self, text: str) -> tuple[str, float]:
        from threep_analysis.lab.params import EFFECT_STRENGTH_MAX, EFFECTS

        name, sep, value = str(text).partition("=")
        name = name.strip()
        if not sep or not name:
            raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=STRENGTH, e.g. claw_slip=0.5")
        if name not in EFFECTS:
            raise argparse.ArgumentTypeError(
                f"{name!r} is not an effect of the virtual lab; known: {', '.join(sorted(EFFECTS))}")
        number = Number(lo=0.0, hi=EFFECT_STRENGTH_MAX[name], symbol="STRENGTH")
        try:
            strength = number(value)
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{name}: strength {exc}") from None
        return name, float(strength)


def plain_name(text: str) -> str:
    """argparse ``type=`` of a dataset name or trial id that becomes part of a path: no
    path separator, not ``.``/``..``, not empty, no control characters (so that
    ``results/<dataset>/viewer/<trial>.rrd`` stays inside the results folder)."""
    s = str(text)
    if (not s.strip() or s in (".", "..") or "/" in s or "\\" in s
            or any(ord(ch) < 32 for ch in s)):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a plain name (no '/' or '\\' and no control characters; "
            "not empty, '.' or '..')")
    return s


def dataset_folder(text: str) -> str:
    """argparse ``type=`` of a dataset folder path whose last part names the dataset (the
    name under ``--results``, the lab dataset's name): that part must be a
    :func:`plain_name` (so ``../..`` or ``.`` never becomes ``results/..``)."""
    s = str(text)
    last = Path(s).name if s.strip() and s not in (".", "..") else s
    try:
        plain_name(last or s)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: its last part {last or s!r} is not a plain name (no '/' or '\\' and "
            "no control characters; not empty, '.' or '..'); name the dataset folder "
            "itself") from None
    return s


# --- subcommands -------------------------------------------------------------------------


def _cmd_validate(args: argparse.Namespace) -> int:
    from threep_analysis.io.validate import errors_of, format_report, validate_dataset

    problems = validate_dataset(Path(args.dataset))
    report = format_report(problems, Path(args.dataset))
    if args.report:
        from threep_analysis.atomic import write_text

        _write(write_text, args.report, report + "\n")
    if errors_of(problems):
        print(f"{args.prog}: error: {report}", end="", file=sys.stderr)
        return EXIT_BAD_DATA
    print(report, end="")
    return 0


def _write(writer: Callable[[Any, Any], Any], path: str, content: Any) -> None:
    """``writer(path, content)``; an OSError becomes a bad-data error naming ``path``."""
    try:
        writer(path, content)
    except OSError as exc:
        why = _os_message(exc)
        why = why.removeprefix(f"{path}: ")  # the path is named once
        raise _BadData(f"cannot write {path}: {why}") from None


def _existing_outputs(out: Path, truth: Path) -> list[str]:
    """What ``lab generate`` would overwrite: a non-empty ``out`` folder, the truth file."""
    found = []
    if out.is_dir() and any(out.iterdir()):
        found.append(f"{out} exists and is not empty")
    if truth.exists():
        found.append(f"{truth} exists")
    return found


def _cmd_lab_generate(args: argparse.Namespace) -> int:
    from threep_analysis.lab.generate import generate_dataset
    from threep_analysis.progress import Progress

    out, truth = Path(args.out), Path(args.truth)
    if truth.resolve().is_relative_to(out.resolve()):
        raise UsageError(f"--truth {truth} is inside the dataset folder {out}; write the truth "
                         "file outside it (the analysis must never see it)")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder; choose another --out")
    if truth.is_dir():
        raise UsageError(f"--truth {truth} is a folder; give a file name, e.g. {truth / 'truth.json'}")
    existing = _existing_outputs(out, truth)
    if existing and not args.force:
        raise UsageError(f"{'; '.join(existing)}: refusing to overwrite; pass --force to "
                         "replace it, or choose another --out / --truth")
    effects = dict(args.effect or [])
    with Progress(args.prog, "steps") as progress:
        generate_dataset(out, truth, seed=args.seed, preset=args.preset, effects=effects,
                         randomize=args.randomize, progress=progress)
    print(f"wrote dataset {out} (dataset.yaml, trials.csv and its data files) and truth {truth}")
    return 0


def _cmd_init(args: argparse.Namespace) -> int:
    from threep_analysis.io.draft import draft_dataset, existing_outputs, write_draft

    root = Path(args.dir)
    if not root.exists():
        raise UsageError(f"{root}: no such folder; give the folder that holds the DLTdv or "
                         "Argus exports, the calibration and the force traces")
    if not root.is_dir():
        raise UsageError(f"{root} is a file, not a folder; give the folder that holds it")
    existing = existing_outputs(root)
    if existing and not args.force:
        raise UsageError(f"{'; '.join(existing)}: refusing to overwrite; pass --force to "
                         "replace dataset.yaml and trials.csv with a new draft")
    draft = draft_dataset(root, name=args.name)
    for note in draft.notes[:INIT_MAX_NOTES]:
        print(f"{args.prog}: note: {note}", file=sys.stderr)
    if len(draft.notes) > INIT_MAX_NOTES:
        print(f"{args.prog}: note: ... and {len(draft.notes) - INIT_MAX_NOTES} more notes",
              file=sys.stderr)
    written = write_draft(root, draft)
    print(f"{draft.summary()}; {draft.n_todo} TODO{'s' if draft.n_todo != 1 else ''} to "
          f"fill (and guesses to check), then run `threep validate {root}`")
    print(f"wrote {written[0]} and {written[1]}")
    return 0


def _cmd_model_sweep(args: argparse.Namespace) -> int:
    from threep_analysis.atomic import write_csv
    from threep_analysis.model.sweep import sweep

    beta = DEFAULT_BETA if args.beta is None else args.beta
    if args.model == "deterministic" and args.beta is not None:
        print(f"{args.prog}: note: --beta is ignored by the deterministic model "
              "(only the stochastic model has a slipping thrust)", file=sys.stderr)
    if args.model == "deterministic" and args.seeds != 1:
        print(f"{args.prog}: note: --seeds is ignored by the deterministic model "
              "(it has no randomness)", file=sys.stderr)
    df = _finite(f"the {args.model} model", sweep, args.model, gamma=args.gamma, beta=beta,
                 freqs_hz=args.freqs, seeds=args.seeds)
    _write(write_csv, args.out, df)
    print(f"wrote {args.out} ({len(df)} frequencies)")
    return 0


def _finite(what: str, func: Callable[..., Any], *a: Any, **kw: Any) -> Any:
    """``func(*a, **kw)`` with numpy's floating-point errors (overflow, division by zero,
    invalid operations) and RuntimeWarnings raised, and reported as a bad-data error that
    names ``what`` (never a warning with a source line on the user's terminal)."""
    import warnings

    import numpy as np

    with np.errstate(divide="raise", over="raise", invalid="raise"), \
            warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            return func(*a, **kw)
        except (FloatingPointError, RuntimeWarning) as exc:
            raise _BadData(f"{what} is not finite for these parameters ({exc}); nothing "
                           "written") from None


def _cmd_view(args: argparse.Namespace) -> int:
    from threep_analysis.viewer.open import ViewerError, open_trial

    res = Path(args.results) / args.dataset
    rrd = Path(args.rrd) if args.rrd else res / "viewer" / f"{args.trial}.rrd"
    if args.save or not rrd.exists():
        if args.rrd:
            raise FileNotFoundError(f"{rrd}: no such recording (check --rrd)")
        tables = [res / "tracks" / "locomotion.parquet", res / "locomotion" / "kinematics.parquet",
                  res / "locomotion" / "trials.csv"]
        missing = [str(t.relative_to(res)) for t in tables if not t.exists()]
        if missing:
            raise FileNotFoundError(
                f"no results of dataset {args.dataset!r} in {res.resolve()} (missing "
                f"{', '.join(missing)}). Point to the results folder that holds "
                f"{args.dataset}/ with --results DIR (now {args.results!r}) and pick the "
                f"dataset with --dataset NAME, or build it from the repository with "
                f"`snakemake --cores all all --config dataset={args.dataset}`")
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
        raise _BadData(str(exc)) from None


def _cmd_gap_diagnose(args: argparse.Namespace) -> int:
    from threep_analysis.gap.diagnose import diagnose
    from threep_analysis.io.errors import DataError

    ds = Path(args.dataset)
    if (ds / "dataset.yaml").is_file():
        raw, name = ds, ds.name
    elif "/" in args.dataset or "\\" in args.dataset:  # a folder path, not a name
        raise DataError(f"{ds}: raw dataset folder not found (no dataset.yaml there; give "
                        "the folder itself, or a plain name and its parent with --raw-dir)")
    else:
        raw, name = Path(args.raw_dir) / args.dataset, args.dataset
        if not raw.is_dir():
            raise DataError(f"{raw}: raw dataset folder not found (give the folder itself, "
                            "or its parent with --raw-dir)")
    res = Path(args.results) / name
    out = Path(args.out) if args.out else res / "gap"
    rep = diagnose(res, raw, out)
    v = rep["verdict"]
    if v.get("reason"):  # not diagnosed: the reason, where the workflow shows it
        print(f"{name}: gap {v['status']}: {v['reason']}", file=sys.stderr)
    print(f"{name}: {v['status']} {v['effects']} ({rep['timing_s']} s); wrote {out / 'report.json'}")
    return 0


def _cmd_gap_benchmark(args: argparse.Namespace) -> int:
    from threep_analysis.gap.benchmark import BENCH_PRESET, run_benchmark
    from threep_analysis.gap.stats import DEFAULT_N_BOOT_TEST
    from threep_analysis.progress import Progress

    out = Path(args.out)
    with Progress(args.prog, "stages") as progress:
        agg = run_benchmark(args.n, args.seed, out, preset=args.preset or BENCH_PRESET,
                            n_boot_test=args.n_boot_test or DEFAULT_N_BOOT_TEST,
                            progress=progress)
    sel = agg["selection_accuracy"]
    bl = agg["band_localization"]["residual"]
    edge = bl["edge_abs_error_hz_median"]
    print(f"benchmark n={agg['n']}: accuracy {agg['accuracy']:.2f}, false attribution on "
          f"no-effect {agg['false_attribution_rate_no_effect']}; selection accuracy "
          f"{'n/a' if sel is None else f'{sel:.2f}'} "
          f"({agg['n_unexplained_with_right_selection']} unexplained with the right selection); "
          f"band edges of the sim's residual: median error "
          f"{'n/a' if edge is None else f'{edge:g} Hz'} over {bl['n_with_true_band']} true "
          f"bands, {bl['n_missed']} missed, {bl['n_spurious']} spurious")
    print(f"wrote {out / 'benchmark.json'}, {out / 'benchmark.png'} and the datasets, results "
          f"and hidden causes under {out / 'work'}")
    return 0


class _BadData(Exception):
    """A problem with the data or the environment that is not a DataError (exit 1)."""


# --- parser ------------------------------------------------------------------------------


def _leaf(sub: Any, name: str, func: Callable[[argparse.Namespace], int],
          **kw: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(name, **kw)
    p.set_defaults(func=func, prog=p.prog, leaf_parser=p)
    return p


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``threep`` (exposed for tests and docs)."""
    from threep_analysis.lab.params import EFFECT_STRENGTH_MAX, PRESETS

    presets = sorted(PRESETS)
    seed = Number(lo=0, hi=SEED_MAX, integer=True, symbol="N")
    p = _Parser(
        prog="threep",
        description="Analysis pipeline for the 3P push-pull crawling robot (Zhou & Gravish 2020). "
                    "Errors: exit 2 for a wrong command line, 1 for wrong data.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    v = _leaf(sub, "validate", _cmd_validate, help="check a raw dataset against the data contract")
    v.add_argument("dataset", help="dataset folder, e.g. data/raw/demo")
    v.add_argument("--report", metavar="FILE", help="also write the report to FILE")

    it = _leaf(sub, "init", _cmd_init,
               help="draft dataset.yaml and trials.csv for a folder of DLTdv/Argus exports",
               description="Recognise the DLTdv / Argus track files, DLT calibrations and "
                           "force traces under DIR and write a draft DIR/dataset.yaml and "
                           "DIR/trials.csv: what the files cannot tell is marked TODO, what "
                           "is guessed from file names is marked as a guess. Fill the TODOs, "
                           "then run `threep validate DIR` (docs/data-format.md, \"Starting "
                           "a dataset: threep init\").")
    it.add_argument("dir", metavar="DIR", help="the dataset folder holding the exports")
    it.add_argument("--name", metavar="NAME", default=None, type=plain_name,
                    help="the dataset's name in dataset.yaml (default: the folder's name)")
    it.add_argument("--force", action="store_true",
                    help="overwrite an existing dataset.yaml and trials.csv in DIR (default: "
                         "refuse)")

    lab = sub.add_parser("lab", help="the virtual lab (digital twin) that writes raw datasets")
    labsub = lab.add_subparsers(dest="lab_command", metavar="LAB_COMMAND", required=True)
    g = _leaf(labsub, "generate", _cmd_lab_generate, help="generate a raw dataset and its truth file")
    g.add_argument("--out", required=True, metavar="DIR", type=dataset_folder,
                   help="dataset folder to write (data/raw/NAME, NAME a plain name: the "
                        "dataset's name); must be absent or empty unless --force")
    g.add_argument("--truth", required=True, metavar="FILE",
                   help="truth JSON, outside the dataset folder; must not exist unless --force")
    _add_number(g, "--seed", seed, 0, "random seed of the dataset")
    g.add_argument("--preset", default="paper", choices=presets,
                   help="experiment plan (default: paper, the demo's; quick is the test suite's "
                        "small dataset)")
    g.add_argument("--effect", action="append", metavar="NAME=STRENGTH", type=Effect(),
                   help="scale a physical effect, 0 = off, 1 = default; repeatable; STRENGTH in "
                        "[0, " + ", ".join(f"{k} {v:g}" for k, v in sorted(EFFECT_STRENGTH_MAX.items()))
                        + "] (default: each effect's default, docs/virtual-lab.md)")
    g.add_argument("--randomize", action="store_true",
                   help="draw every physical constant from its plausible range")
    g.add_argument("--force", action="store_true",
                   help="replace an existing dataset folder (as a whole: everything in it) "
                        "and truth file; the new dataset is written into a hidden sibling "
                        "folder and renamed into place at the end, so an interrupted run "
                        "(Ctrl-C, SIGTERM) leaves the old one untouched")

    m = sub.add_parser("model", help="two-anchor locomotion models")
    msub = m.add_subparsers(dest="model_command", metavar="MODEL_COMMAND", required=True)
    s = _leaf(msub, "sweep", _cmd_model_sweep, help="mean speed vs frequency of a model")
    s.add_argument("--model", required=True, choices=["deterministic", "stochastic"],
                   help="deterministic (eqs. 4-16) or stochastic claw slip (eqs. 17-19)")
    _add_number(s, "--gamma", Number(*GAMMA_RANGE, symbol="G"), DEFAULT_GAMMA,
                "force asymmetry |F-max|/|F+max| (eq. 15; 0 = no braking, 1 = isotropic claws)")
    _add_number(s, "--beta", Number(*BETA_RANGE, symbol="B"), None,
                "slipping/sticking thrust ratio F+max,low/F+max,high (eq. 19), stochastic model "
                "only", shown=f"{DEFAULT_BETA:g}")
    s.add_argument("--freqs", type=Frequencies(), default=DEFAULT_FREQS, metavar="START:STOP:STEP",
                   help=f"drive frequencies in Hz: {Frequencies().describe()} "
                        f"(default: {DEFAULT_FREQS})")
    _add_number(s, "--seeds", Number(lo=1, hi=SWEEP_MAX_SEEDS, integer=True, symbol="N"), 1,
                "Monte Carlo seeds (stochastic model)")
    s.add_argument("--out", required=True, metavar="FILE", help="output CSV")

    gp = sub.add_parser("gap", help="sim-to-real gap diagnosis")
    gsub = gp.add_subparsers(dest="gap_command", metavar="GAP_COMMAND", required=True)
    d = _leaf(gsub, "diagnose", _cmd_gap_diagnose,
              help="diagnose the model-vs-experiment gap of a dataset")
    d.add_argument("dataset", type=dataset_folder,
                   help="dataset name under --results and --raw-dir, or a raw dataset "
                        "folder (its last part is the name); a plain name, never '.' or '..'")
    d.add_argument("--results", default="results", metavar="DIR",
                   help="folder holding the results of DATASET as DIR/DATASET (default: results)")
    d.add_argument("--raw-dir", default="data/raw", metavar="DIR",
                   help="folder of the raw datasets when DATASET is a name (default: data/raw)")
    d.add_argument("--out", metavar="DIR", help="output folder (default: DIR/DATASET/gap)")
    b = _leaf(gsub, "benchmark", _cmd_gap_benchmark,
              help="blind benchmark of the diagnosis on virtual-lab data")
    _add_number(b, "--n", Number(lo=1, hi=BENCHMARK_MAX_N, integer=True, symbol="N"), 40,
                "number of generated datasets")
    _add_number(b, "--seed", seed, 0, "seed of the hidden causes and of the datasets")
    b.add_argument("--out", default="results/benchmark", metavar="DIR",
                   help="output folder (default: results/benchmark)")
    b.add_argument("--preset", default=None, choices=presets,
                   help="lab preset of the generated datasets (default: gap_protocol, 3 trials "
                        "per condition, 13 frequencies)")
    _add_number(b, "--n-boot-test", Number(lo=1, hi=BENCHMARK_MAX_BOOT_TEST, integer=True,
                                           symbol="B"), None,
                "parametric-bootstrap replicates of the absolute test, p resolution 1/(B+1)",
                shown="19 = gap.stats.DEFAULT_N_BOOT_TEST")

    vw = _leaf(sub, "view", _cmd_view, help="open a trial's rerun recording")
    vw.add_argument("trial", type=plain_name, help="trial id, e.g. loc_free_a100_f050_r1")
    vw.add_argument("--dataset", default="demo", metavar="NAME", type=plain_name,
                    help="dataset whose results hold the trial (default: demo)")
    vw.add_argument("--results", default="results", metavar="DIR",
                    help="folder holding the results as DIR/NAME (default: results, relative "
                         "to the current folder)")
    vw.add_argument("--rrd", metavar="FILE",
                    help="open this .rrd instead of DIR/NAME/viewer/TRIAL.rrd")
    vw.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1")
    _add_number(vw, "--port", Number(*PORT_RANGE, integer=True, symbol="PORT"), 9090,
                "TCP port of the web viewer (--web)")
    vw.add_argument("--save", metavar="FILE", help="write the recording to FILE, don't open")
    _add_number(vw, "--threshold", Number(*CLAW_THRESHOLD_RANGE_MM_S, lo_open=True, unit="mm/s",
                                          symbol="MM_S"), None,
                "claw-state threshold drawn in the recording",
                shown="the one the claw states were classified with, from "
                      "locomotion/locomotion.json")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``threep``; returns the process exit code (0, 1 bad data, 2 usage)."""
    from threep_analysis.io.errors import DataError

    try:
        args, extra = build_parser().parse_known_args(argv)
        if extra:  # reported by the subcommand's parser, so the message names the subcommand
            args.leaf_parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0) if isinstance(exc.code, int | None) else EXIT_USAGE
    prog = getattr(args, "prog", "threep")
    args.prog = prog
    previous = _terminate_like_ctrl_c()
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"{prog}: error: {exc} (see `{prog} --help`)", file=sys.stderr)
        return EXIT_USAGE
    except (DataError, _BadData) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_DATA
    except OSError as exc:
        print(f"{prog}: error: {_os_message(exc)}", file=sys.stderr)
        return EXIT_BAD_DATA
    except (KeyboardInterrupt, SystemError) as exc:
        stop = _interruption(exc)
        if stop is None:
            raise
        if isinstance(stop, _Terminated):
            print(f"{prog}: interrupted ({stop.signal_name})", file=sys.stderr)
            return 128 + stop.signum
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        _restore_sigterm(previous)


class _Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where the program runs so that cleanups (``finally``) run
    as after Ctrl-C (the default action kills the process with its temporaries in place)."""

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signum)
        self.signum = signum
        self.signal_name = signal.Signals(signum).name


def _interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C / SIGTERM behind ``exc``: itself, or the cause of the SystemError a
    compiled (numba) function returns when the signal's exception is raised inside it."""
    seen: BaseException | None = exc
    for _ in range(10):
        if seen is None:
            return None
        if isinstance(seen, KeyboardInterrupt):
            return seen
        seen = seen.__cause__ or seen.__context__
    return None


def _terminate_like_ctrl_c() -> dict[int, Any]:
    """Install the SIGTERM and SIGHUP handlers that raise :class:`_Terminated` (main thread
    only); returns the previous handlers (empty when not installed)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum: int, frame: Any) -> None:
        raise _Terminated(signum)

    sigs = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    return {sig: signal.signal(sig, handler) for sig in sigs}


def _restore_sigterm(previous: dict[int, Any]) -> None:
    import signal

    for sig, handler in previous.items():
        signal.signal(sig, handler)


def _os_message(exc: OSError) -> str:
    from threep_analysis.atomic import WriteError

    if isinstance(exc, WriteError):  # the atomic writer's wrapper: report the OS's cause
        exc = exc.cause
    if isinstance(exc, FileNotFoundError) and exc.filename is None and exc.args:
        return str(exc.args[0])
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
