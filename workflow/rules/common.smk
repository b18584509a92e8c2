# Shared setup: config validation, dataset location, trial table, helpers for inputs.
import sys
from pathlib import Path

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


_KIND = {"integer": "an integer (a whole number)", "number": "a number", "string": "a text",
         "object": "a mapping", "array": "a list", "boolean": "true or false"}


def _value_text(v):
    """A config value as a user would name it: `the string 'x'`, `the number 3`, ..."""
    kind = ("true/false" if isinstance(v, bool) else "number" if isinstance(v, (int, float))
            else "string" if isinstance(v, str) else "list" if isinstance(v, list)
            else "mapping" if isinstance(v, dict) else "value")
    text = repr(v)
    text = text if len(text) <= 80 else f"{text[:77]}..."
    return "nothing (an empty value)" if v is None else f"the {kind} {text}"


def _allowed_text(sub):
    """What one branch of a oneOf/anyOf allows, for a message: its enum values, its
    `description`, else its type."""
    if "enum" in sub:
        return ", ".join(repr(x) for x in sub["enum"])
    if "const" in sub:
        return repr(sub["const"])
    if "description" in sub:
        return sub["description"]
    t = sub.get("type")
    return _KIND.get(t, str(t)) if isinstance(t, str) else "a value of its schema"


def _type_matches(value, t):
    import jsonschema

    return isinstance(t, str) and jsonschema.Draft202012Validator.TYPE_CHECKER.is_type(value, t)


def _schema_messages(cfg, schema):
    """Config schema errors as `key: must be ..., got ...` lines (one per key): a wrong type
    names the type wanted; a oneOf/anyOf names every allowed form (enum values, each branch's
    `description`), or, when the value is a list or mapping of the one branch of that type,
    that branch's own problem; other errors keep jsonschema's text plus the key's `description`."""
    import jsonschema

    out, seen = [], set()

    def add(e, hint=None):
        key = ".".join(str(x) for x in e.absolute_path) or "top level"
        if key in seen:  # one message per key (a wrong type makes the rest noise)
            return
        if e.validator in ("oneOf", "anyOf"):
            branches = e.validator_value
            fit = [i for i, b in enumerate(branches) if _type_matches(e.instance, b.get("type"))]
            if len(fit) == 1 and branches[fit[0]].get("type") in ("array", "object"):
                inner = [c for c in e.context if c.schema_path and c.schema_path[0] == fit[0]]
                if inner:
                    for c in sorted(inner, key=lambda c: -len(c.absolute_path)):
                        add(c, _allowed_text(branches[fit[0]]))
                    return
            parts = [_allowed_text(b) for b in branches]
            allowed = f"{', '.join(parts[:-1])} or {parts[-1]}" if len(parts) > 1 else parts[0]
            msg = f"{key}: must be {allowed}, got {_value_text(e.instance)}"
        elif e.validator == "type" and e.validator_value in _KIND:
            got = "nothing (an empty value)" if e.instance is None else repr(e.instance)
            msg = f"{key}: must be {_KIND[e.validator_value]}, got {got}"
        elif e.validator == "enum":
            allowed = ", ".join(repr(x) for x in e.validator_value)
            msg = f"{key}: must be one of {allowed}, got {_value_text(e.instance)}"
        else:
            if e.validator in ("not", "pattern"):  # jsonschema quotes the regex
                msg = f"{key}: {_value_text(e.instance)} is not allowed"
            else:
                msg = f"{key}: {e.message}"
            what = _describe_key(schema, e.absolute_path) or hint
            msg += f" ({what})" if what else ""
        seen.add(key)
        out.append(msg)

    errors = sorted(jsonschema.Draft202012Validator(schema).iter_errors(cfg),
                    key=lambda e: (e.validator != "type", list(map(str, e.absolute_path))))
    for e in errors:
        add(e)
    return out


def _describe_key(schema, path):
    """The `description` of the schema property at `path` (None when it has none)."""
    node = schema
    for part in path:
        if not isinstance(node, dict):
            return None
        if isinstance(part, int):
            node = node.get("items")
        else:
            node = (node.get("properties") or {}).get(part)
    return node.get("description") if isinstance(node, dict) else None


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
        problems = _schema_messages(cfg, schema)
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


BENCH = Path(config["gap_benchmark"]["dir"])


def _inside_raw_data(out, overlap=True):
    """Why the output folder ``out`` (resolved) would put files into raw data, or None: it
    is raw_dir itself, it overlaps the configured dataset folder (``overlap``), or it lies
    inside a dataset folder (one with a dataset.yaml or trials.csv under raw_dir; one with
    both anywhere else)."""
    raw_root, raw = Path(config["raw_dir"]).resolve(), RAW.resolve()
    if out == raw_root:
        return f"it is raw_dir={config['raw_dir']!r}"
    if overlap and (out.is_relative_to(raw) or raw.is_relative_to(out)):
        return f"it overlaps the dataset folder {RAW}"
    for d in (out, *out.parents):
        marks = [(d / n).exists() for n in ("dataset.yaml", "trials.csv")]
        if any(marks) if d.is_relative_to(raw_root) and d != raw_root else all(marks):
            return f"it is inside the dataset folder {d}"
    return None


def _check_output_dirs():
    """Outputs never go into raw data nor the working directory's root: every configured
    output folder (results_dir, where `results_dir/<dataset>` is what is written, and
    gap_benchmark.dir) is refused when empty or inside raw data (:func:`_inside_raw_data`)."""
    outs = [("results_dir", config["results_dir"], RES),
            ("gap_benchmark.dir", config["gap_benchmark"]["dir"], BENCH)]
    problems = []
    for key, value, written in outs:
        if not value.strip():
            problems.append(f"config {key}={value!r}: empty; outputs would be written to "
                            "the working directory's root: name a folder")
            continue
        why = _inside_raw_data(written.resolve())
        if why is None and key == "results_dir":
            why = _inside_raw_data(Path(value).resolve(), overlap=False)
        if why:
            problems.append(
                f"config {key}={value!r}: outputs would be written to {written}, into raw "
                f"data under raw_dir={config['raw_dir']!r} ({why}); raw data are read only: "
                f"choose a {key} outside the dataset folders")
    if problems:
        raise WorkflowError("\n".join(problems))


_check_output_dirs()


def _needs_dataset():
    """Whether the requested targets read the dataset: every target except the gap
    benchmark's (rule names or files under gap_benchmark.dir). Snakemake parses this file
    before it hands the workflow its targets, so they are read from the command line with
    Snakemake's own argument parser; modes that plan no job (--lint, --list-rules,
    --unlock, ...) need nothing. Not a Snakemake command line (the API): needed."""
    try:
        from snakemake.cli import get_argument_parser

        args, _ = get_argument_parser().parse_known_args(sys.argv[1:])
    except (Exception, SystemExit):
        return True
    if any(getattr(args, k, None) for k in ("lint", "list_rules", "list_target_rules",
                                             "print_compilation", "unlock",
                                             "cleanup_metadata", "version")):
        return False
    bench_rules = {"gap_benchmark", "gap_benchmark_one"}
    jobs = {getattr(t, "rulename", str(t)) for t in (getattr(args, "target_jobs", None) or ())}
    targets = set(getattr(args, "targets", None) or ())
    if not targets and not jobs:
        return True  # the default target, all
    bench = BENCH.resolve()

    def is_bench(t):
        return t in bench_rules or Path(t).resolve().is_relative_to(bench)

    return not (all(is_bench(t) for t in targets) and jobs <= bench_rules)


NEEDS_DATASET = _needs_dataset()


def _refuse_dataset(extra=""):
    """Stop the planning with the validator's report of the dataset folder (cheap here: it
    is called only when the folder, or its trial table, is missing or has no trials)."""
    from threep_analysis.io.validate import errors_of, format_report, validate_dataset

    text = format_report(errors_of(validate_dataset(RAW)), RAW).rstrip("\n")
    raise WorkflowError(f"{text}{extra}\n(config dataset={DATASET!r}, "
                        f"raw_dir={config['raw_dir']!r}; `make demo` generates the demo "
                        "dataset)")


def _check_dataset_folder():
    """raw_dir must be a folder and the dataset a folder in it, before anything is read."""
    if not NEEDS_DATASET:
        return
    root = Path(config["raw_dir"])
    if not root.is_dir():
        from threep_analysis.io.validate import Problem, format_report

        what = "is not a folder" if root.exists() else "folder not found"
        text = format_report([Problem(str(root), "", f"raw_dir {what} (expected the "
                                        "folder that holds one folder per dataset)")], root)
        raise WorkflowError(f"{text.rstrip()}\n(config raw_dir={config['raw_dir']!r})")
    if not RAW.is_dir():
        from threep_analysis.io.validate import _suggest

        try:
            names = sorted(p.name for p in root.iterdir()
                           if p.is_dir() and not p.name.startswith("."))[:1000]
        except OSError:  # an unreadable raw_dir: no list, the report still names the folder
            names = []
        hint = _suggest(DATASET, names)
        _refuse_dataset(f"\n(dataset folders under {root}: {', '.join(names[:20]) or 'none'}"
                        f"{', ...' if len(names) > 20 else ''}){hint}")


_check_dataset_folder()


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
        return None  # refused below when the targets need the dataset (not for --lint)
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
if NEEDS_DATASET and (TRIALS is None or len(TRIALS) == 0):
    _refuse_dataset()  # trials.csv missing, not a file, or without rows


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
    targets += [gap_report()] if PLAN.gap else []
    return [str(t) for t in targets]
