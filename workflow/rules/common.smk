# Shared setup: config validation, dataset location, trial table, helpers for inputs.
import sys
from pathlib import Path

import pandas as pd
from snakemake.utils import min_version, validate

min_version("9.0")


configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


def _coerce_cli_numbers(cfg):
    """`--config key=value` delivers strings; turn numeric-looking ones into numbers."""
    for key, val in list(cfg.items()):
        if isinstance(val, dict):
            _coerce_cli_numbers(val)
        elif isinstance(val, str) and key not in ("dataset", "raw_dir", "results_dir",
                                                  "truth_dir", "dir", "trials"):
            try:
                cfg[key] = int(val)
            except ValueError:
                try:
                    cfg[key] = float(val)
                except ValueError:
                    pass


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
    """Read and schema-check trials.csv row by row; full checks run in the ingest jobs."""
    path = RAW / "trials.csv"
    if not path.is_file():
        return None  # reported by all_outputs(), so --lint and --help still work
    from threep_analysis.io.validate import format_report, validate_dataset

    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
        validate(df, schema="../schemas/trials.schema.yaml")
    except Exception as exc:  # unreadable or off-schema: show the full validation report
        problems = validate_dataset(RAW)
        raise WorkflowError(format_report(problems, RAW) if problems else str(exc)) from None
    return df


TRIALS = _load_trials()
EXPERIMENTS = [] if TRIALS is None else sorted(set(TRIALS["experiment"]))
TRACKED = [e for e in ("locomotion", "stopping", "transmission_bench", "transmission_sweep")
           if e in EXPERIMENTS]


def meta_files():
    """Dataset-level files every stage depends on."""
    files = [RAW / "dataset.yaml", RAW / "trials.csv"]
    files += sorted((RAW / "calibration").glob("*")) if (RAW / "calibration").is_dir() else []
    return [str(f) for f in files]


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


def _figures():
    """Figures whose inputs the dataset has (a figure is never drawn from nothing)."""
    exp = set(EXPERIMENTS)
    names = ["fig4", "fig10"]
    if "transmission_bench" in exp:
        names.append("fig6")
    if "transmission_sweep" in exp:
        names.append("fig13")
    if "locomotion" in exp:
        names += ["fig7", "fig8", "fig9"]
    if {"claw_drag", "claw_self_pull", "stopping"} <= exp:
        names.append("friction")
    return sorted(names, key=lambda n: (len(n), n))


FIGURES = _figures()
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
    exp = set(EXPERIMENTS)
    if "locomotion" in exp and {"transmission_bench", "transmission_sweep"} & exp:
        return str(RES / "model" / "overlay" / "curves.csv")
    return []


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
    has_transmission = bool({"transmission_bench", "transmission_sweep"} & set(EXPERIMENTS))
    if "locomotion" in EXPERIMENTS and has_transmission:
        # the overlay and the viewer's reference velocity need the measured claw amplitude
        targets.append(RES / "model" / "overlay" / "params.json")
        targets.append(RES / "viewer" / "index.json")
    if "locomotion" in EXPERIMENTS:
        targets.append(RES / "gap" / "report.json")
    return [str(t) for t in targets]
