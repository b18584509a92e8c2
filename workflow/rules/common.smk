# Shared setup: config validation, dataset location, trial table, helpers for inputs.
import sys
from pathlib import Path

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


def _check_config(cfg):
    """Check the config before anything is planned, from its schema (one place for every
    key): strings from `--config key=value` become the schema's numbers (integral floats
    the integer; non-finite numbers refused), unknown keys are refused with a did-you-mean
    hint, then Snakemake's validation (types, ranges, defaults)."""
    import yaml

    from threep_analysis.io.schema_walk import coerce_numbers, unknown_keys

    schema_path = Path(workflow.basedir) / "workflow" / "schemas" / "config.schema.yaml"
    schema = yaml.safe_load(schema_path.read_text(encoding="utf-8"))
    problems = coerce_numbers(cfg, schema)
    for where, key, allowed, hint in unknown_keys(cfg, schema):
        full = f"{where}.{key}" if where else key
        level = f"in {where}" if where else "at the top level"
        problems.append(f"{full}: unknown key {key!r} (allowed {level}: "
                        f"{', '.join(allowed)}){hint}")
    if not problems:  # types and ranges, named by key (Snakemake's message is a dump)
        import jsonschema

        for e in jsonschema.Draft202012Validator(schema).iter_errors(cfg):
            key = ".".join(str(x) for x in e.absolute_path) or "top level"
            what = {"integer": "an integer (a whole number)", "number": "a number",
                    "string": "a text", "object": "a mapping"}
            if e.validator == "type" and e.validator_value in what:
                problems.append(f"{key}: must be {what[e.validator_value]}, got {e.instance!r}")
            else:
                problems.append(f"{key}: {e.message}")
    if problems:
        lines = "\n".join(f"config: {p}" for p in problems)
        raise WorkflowError(f"Error validating config (config/config.yaml and --config):\n"
                            f"{lines}\n(see config/config.yaml for every key)")
    validate(cfg, schema="../schemas/config.schema.yaml")


_check_config(config)

PY = sys.executable
DATASET = config["dataset"]
RAW = Path(config["raw_dir"]) / DATASET
RES = Path(config["results_dir"]) / DATASET
# shell commands take these as lists, each item quoted with `:q` (the interpreter path
# may contain spaces); tests/test_reliability_workflow.py checks every placeholder
STAGE = [PY, "-m", "threep_analysis.pipeline"]
ENV = "../envs/threep.yaml"
_vt = config["viewer"]["trials"]
VIEWER_TRIALS = _vt if isinstance(_vt, str) else ",".join(_vt)


def _check_results_dir():
    """Outputs never go into raw data: refuse a results folder that is raw_dir itself, that
    overlaps the dataset folder, or that lies inside any dataset folder under raw_dir (one
    with a dataset.yaml or trials.csv)."""
    raw_root = Path(config["raw_dir"]).resolve()
    res_dir = Path(config["results_dir"]).resolve()
    res, raw = RES.resolve(), RAW.resolve()
    bad = res_dir == raw_root or res.is_relative_to(raw) or raw.is_relative_to(res)
    if not bad and res_dir.is_relative_to(raw_root):
        for d in (res_dir, *res_dir.parents):
            if d == raw_root:
                break
            if (d / "dataset.yaml").exists() or (d / "trials.csv").exists():
                bad = True
                break
    if bad:
        raise WorkflowError(
            f"config results_dir={config['results_dir']!r}: the results of dataset "
            f"'{DATASET}' would be written to {RES}, into raw data under "
            f"raw_dir={config['raw_dir']!r}; raw data are read only: choose a results_dir "
            "outside the dataset folders (default: results)")


_check_results_dir()


def _load_trials():
    """Read trials.csv with the validator's own reader (cells stripped, BOM and blank lines
    handled) and schema-check it (per column; row by row to name a problem); full checks
    run in the ingest jobs. Any problem is reported as `threep validate` reports it (file,
    spreadsheet row, column)."""
    from threep_analysis.io.paths import dataset_file

    path, why = dataset_file(RAW, "trials.csv")  # the one resolver: no symlink out
    if why:
        raise WorkflowError(f"{RAW / 'trials.csv'}: {why}; not read")
    if not path.is_file():
        return None  # reported by all_outputs(), so --lint and --help still work
    import re

    from threep_analysis.io.validate import (errors_of, format_report, read_trials_raw,
                                             validate_dataset)

    df, issues = read_trials_raw(path)
    try:
        if df is None:
            raise ValueError("; ".join(f"{i.location}: {i.message}" for i in issues))
        import yaml

        from threep_analysis.io.schema_walk import table_matches

        schema = Path(workflow.basedir) / "workflow" / "schemas" / "trials.schema.yaml"
        if not table_matches(df, yaml.safe_load(schema.read_text(encoding="utf-8"))):
            # row by row only when something is off (Snakemake's is ~150 us per row)
            validate(df, schema="../schemas/trials.schema.yaml")
    except Exception as exc:  # unreadable or off-schema: show the full validation report
        problems = errors_of(validate_dataset(RAW))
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


def _check_viewer_trials():
    """Every trial named in viewer.trials must be a locomotion trial of the table: refused
    while planning, before any job runs (not after the run, with the old index deleted)."""
    if TRIALS is None or isinstance(_vt, str):
        return
    from threep_analysis.io.validate import _suggest

    loc = [t for t, e in zip(TRIALS["trial"], TRIALS["experiment"]) if e == "locomotion"]
    known = set(loc)
    bad = [t for t in _vt if t not in known]
    if bad:
        table = RAW / "trials.csv"
        lines = [f"config viewer.trials: {t!r} is not a locomotion trial of {table}"
                 f"{_suggest(t, loc)}" for t in bad]
        text = "\n".join(lines)
        raise WorkflowError(f"{text}\n({len(loc)} locomotion trials; or use "
                            "viewer.trials=default / all)")


_check_viewer_trials()


def _dataset_meta():
    """dataset.yaml parsed by the project's bounded safe loader (None when absent, refused
    by the resolver or not a mapping); a file over its size/depth/alias limits stops the
    planning here (other problems, and a refused path, are reported by the ingest jobs)."""
    from threep_analysis.io.paths import dataset_file
    from threep_analysis.io.validate import YamlLimitIssue, load_yaml

    yml, why = dataset_file(RAW, "dataset.yaml")  # the one resolver: a link out is not read
    meta, issues = load_yaml(yml) if yml is not None and not why and yml.is_file() \
        else (None, [])
    for i in issues:
        if isinstance(i, YamlLimitIssue):
            where = f", {i.location}" if i.location else ""
            raise WorkflowError(f"{RAW / 'dataset.yaml'}{where}: {i.message}")
    return meta if isinstance(meta, dict) else None


META = _dataset_meta()


def _plan():
    from threep_analysis.io.plan import claw_tracks, plan_products

    plan = plan_products(TRIALS, claws=META is None or claw_tracks(META))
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
    files = set()
    meta = META  # read once, while planning (_dataset_meta)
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


BOOT = ["--n-boot", config["bootstrap"]["n_resamples"], "--seed", config["bootstrap"]["seed"]]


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
    """The gap diagnosis report (the front page's verdict), when the plan has one."""
    return str(RES / "gap" / "report.json") if PLAN is not None and PLAN.gap else []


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
    targets += [gap_report()] if gap_report() else []
    return [str(t) for t in targets]
