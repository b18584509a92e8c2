# Shared setup: config validation, dataset location, trial table, helpers for inputs.
import sys
from pathlib import Path

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


_INTEGER_KEYS = ("n_resamples", "seed", "n")  # integer-typed in the config schema


def _coerce_cli_numbers(cfg):
    """`--config key=value` delivers strings (or YAML-parsed ints): turn them into the
    schema's number types: integers for the integer keys, floats otherwise (so 35 and 35.0
    are the same threshold and do not re-run jobs); non-finite numbers are refused."""
    import math

    for key, val in list(cfg.items()):
        if isinstance(val, dict):
            _coerce_cli_numbers(val)
            continue
        if key in ("dataset", "raw_dir", "results_dir", "truth_dir", "dir", "trials"):
            continue
        if isinstance(val, str):
            try:
                val = float(val)
            except ValueError:
                continue  # left for the schema to report
        if isinstance(val, bool) or not isinstance(val, int | float):
            continue
        if not math.isfinite(val):
            raise WorkflowError(f"config {key}: must be a finite number, got {val}")
        cfg[key] = int(val) if key in _INTEGER_KEYS and float(val).is_integer() else \
            (val if key in _INTEGER_KEYS else float(val))


_coerce_cli_numbers(config)
validate(config, schema="../schemas/config.schema.yaml")

PY = sys.executable
DATASET = config["dataset"]
RAW = Path(config["raw_dir"]) / DATASET
RES = Path(config["results_dir"]) / DATASET
STAGE = f"{PY} -m threep_analysis.pipeline"
ENV = "../envs/threep.yaml"
_vt = config["viewer"]["trials"]
VIEWER_TRIALS = _vt if isinstance(_vt, str) else ",".join(_vt)


def _load_trials():
    """Read trials.csv with the validator's own reader (cells stripped, BOM and blank lines
    handled) and schema-check it row by row; full checks run in the ingest jobs. Any
    problem is reported as `threep validate` reports it (file, spreadsheet row, column)."""
    path = RAW / "trials.csv"
    if not path.is_file():
        return None  # reported by all_outputs(), so --lint and --help still work
    import re

    from threep_analysis.io.validate import format_report, read_trials_raw, validate_dataset

    df, issues = read_trials_raw(path)
    try:
        if df is None:
            raise ValueError("; ".join(f"{i.location}: {i.message}" for i in issues))
        validate(df, schema="../schemas/trials.schema.yaml")
    except Exception as exc:  # unreadable or off-schema: show the full validation report
        problems = validate_dataset(RAW)
        if problems:
            raise WorkflowError(format_report(problems, RAW)) from None
        text = str(exc)
        m = re.search(r"row (\d+) of data frame", text)
        where = f"row {int(m.group(1)) + 2}" if m else "file"  # header = row 1
        col = re.search(r"On instance\['([^']+)'\]", text)
        where += f", column {col.group(1)}" if col else ""
        why = re.search(r"ValidationError: (.*)", text)
        raise WorkflowError(f"{path}, {where}: {why.group(1) if why else text}") from None
    return df


TRIALS = _load_trials()


def _plan():
    from threep_analysis.io.plan import plan_products

    plan = plan_products(TRIALS)
    for what, why in plan.reasons.items():
        print(f"dataset '{DATASET}': not building {what}: {why}", file=sys.stderr)
    return plan


PLAN = None if TRIALS is None else _plan()
EXPERIMENTS = [] if TRIALS is None else PLAN.experiments
TRACKED = [e for e in ("locomotion", "stopping", "transmission_bench", "transmission_sweep")
           if e in EXPERIMENTS]


def _camera_calibrations():
    """Calibration files the dataset names: dataset.yaml's cameras and trials.csv's
    optional per-trial `calibration` column (outside calibration/ too)."""
    from threep_analysis.io.validate import load_yaml

    files = set()
    meta, _ = load_yaml(RAW / "dataset.yaml")  # the project's safe loader; problems: ingest
    cams = ((meta.get("instruments") or {}).get("cameras") or {}) if isinstance(meta, dict) else {}
    cal = cams.get("calibration") if isinstance(cams, dict) else None
    if isinstance(cal, str) and cal.strip():
        files.add(RAW / cal.strip())
    if TRIALS is not None and "calibration" in TRIALS.columns:
        files |= {RAW / c for c in TRIALS["calibration"] if c}
    return {f for f in files if f.is_file()}


def meta_files():
    """Dataset-level files every stage depends on: dataset.yaml, trials.csv and the
    calibration files they name (not everything in calibration/: a .DS_Store or a
    spreadsheet there must not re-run the whole workflow)."""
    files = {RAW / "dataset.yaml", RAW / "trials.csv"} | _camera_calibrations()
    return sorted(str(f) for f in files)


def trial_files(experiment):
    """Raw data files of one experiment type (plus DLTdv siblings when present)."""
    out = []
    if TRIALS is None:
        return out
    for rel in TRIALS.loc[TRIALS["experiment"] == experiment, "file"]:
        p = RAW / rel
        out.append(str(p))
        for kind in ("xypts", "xyzpts", "xyzres"):
            for k2 in ("xypts", "xyzpts"):
                if p.name.endswith(f"{k2}.csv"):
                    sib = p.with_name(p.name[: -len(f"{k2}.csv")] + f"{kind}.csv")
                    if sib != p and sib.exists():
                        out.append(str(sib))
    return sorted(set(out))


BOOT = f"--n-boot {config['bootstrap']['n_resamples']} --seed {config['bootstrap']['seed']}"


def tracks_of(experiment):
    """The tracks table of an experiment, or nothing when the dataset has none."""
    return str(RES / "tracks" / f"{experiment}.parquet") if experiment in TRACKED else []


def stopping_fits():
    """The stopping fits table (mu- for the force ratio), or nothing without stopping tests."""
    return str(RES / "friction" / "stopping.csv") if "stopping" in EXPERIMENTS else []


def stage_jsons():
    """The per-stage JSON files that make up summary.json, for the experiments present."""
    parts = []
    if {"transmission_bench", "transmission_sweep"} & set(EXPERIMENTS):
        parts.append(RES / "transmission" / "transmission.json")
    if {"claw_drag", "claw_self_pull"} & set(EXPERIMENTS):
        parts.append(RES / "friction" / "friction.json")
    if "stopping" in EXPERIMENTS:
        parts.append(RES / "friction" / "stopping.json")
    if "locomotion" in EXPERIMENTS:
        parts += [RES / "locomotion" / "locomotion.json", RES / "claws" / "claws.json"]
    return [str(p) for p in parts]


# figures whose inputs the dataset has (a figure is never drawn from nothing; io.plan)
FIGURES = ["fig4", "fig10"] if PLAN is None else PLAN.figures
FIGURE_CATEGORY = {"fig4": "Transmission", "fig6": "Transmission", "fig13": "Transmission",
                   "fig7": "Locomotion", "fig8": "Locomotion", "fig9": "Claws",
                   "fig10": "Models", "friction": "Friction"}


def figure_tables():
    """Stage tables the figures read, for the experiments present."""
    exp = set(EXPERIMENTS)
    t = []
    if "transmission_bench" in exp or "transmission_sweep" in exp:
        t += [RES / "transmission" / "bench.csv", RES / "transmission" / "sweep.csv"]
    if {"claw_drag", "claw_self_pull"} & exp:
        t.append(RES / "friction" / "peaks.csv")
    if "stopping" in exp:
        t.append(RES / "friction" / "stopping.csv")
    if "locomotion" in exp:
        t += [RES / "locomotion" / "kinematics.parquet", RES / "locomotion" / "trials.csv",
              RES / "locomotion" / "conditions.csv", RES / "claws" / "fractions.csv"]
    if "stopping" in exp:
        t.append(RES / "tracks" / "stopping.parquet")
    return [str(x) for x in t]


def overlay_curves():
    """The model overlay curves for Fig. 8a when the dataset allows an overlay fit."""
    return str(RES / "model" / "overlay" / "curves.csv") if PLAN and PLAN.overlay else []


def overlay_params():
    """The overlay's fitted parameters (the viewer's model velocity), when planned."""
    return str(RES / "model" / "overlay" / "params.json") if PLAN and PLAN.overlay else []


def gap_report():
    """The gap diagnosis report (the front page's verdict), when the dataset has one."""
    return str(RES / "gap" / "report.json") if "locomotion" in EXPERIMENTS else []


def transmission_json():
    """The transmission stage JSON (the viewer's claw amplitude), when there is one."""
    has = bool({"transmission_bench", "transmission_sweep"} & set(EXPERIMENTS))
    return str(RES / "transmission" / "transmission.json") if has else []


def gap_inputs():
    """Measured tables the gap diagnosis reads (it never reads the raw tracks or any truth)."""
    exp = set(EXPERIMENTS)
    t = [RES / "locomotion" / "trials.csv", RES / "locomotion" / "kinematics.parquet",
         RES / "tracks" / "locomotion.parquet", RES / "claws" / "fractions.csv"]
    if {"transmission_bench", "transmission_sweep"} & exp:
        t += [RES / "transmission" / "bench.csv", RES / "transmission" / "sweep.csv"]
    if "stopping" in exp:
        t.append(RES / "friction" / "stopping.csv")
    return [str(x) for x in t]


def all_outputs(wildcards):
    """Everything `snakemake all` builds for the configured dataset."""
    if TRIALS is None:
        raise WorkflowError(
            f"dataset '{DATASET}': {RAW / 'trials.csv'} not found. Generate the demo with "
            f"`make demo`, or pass --config dataset=NAME for a folder under {config['raw_dir']}/."
        )
    targets = [RES / "summary.json", RES / "model" / "fig10" / "fig10d_curves.csv"]
    targets += [RES / "figures" / f"{name}.png" for name in FIGURES]
    targets.append(RES / "report" / "headline.html")
    if PLAN.overlay:
        targets.append(RES / "model" / "overlay" / "params.json")
    if "locomotion" in EXPERIMENTS:
        # the viewer draws the model velocity and the reference stroke when they exist
        targets.append(RES / "viewer" / "index.json")
        targets.append(gap_report())
    return [str(t) for t in targets]
