"""Helpers for the reliability tests: break a copy of a dataset in one realistic way, run
the pipeline's stage verbs in workflow order (in-process, exactly as the Snakemake shell
jobs call them), and check outputs for silent NaNs and for byte-identity.

The stage runner calls :func:`threep_analysis.pipeline.main` verb by verb, so a
``DataError`` becomes exit code 2 with a report (as in the workflow) and any other
exception propagates as a traceback -- which the tests treat as a failure.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

TRACKED = ("locomotion", "stopping", "transmission_bench", "transmission_sweep")
FORCE = ("claw_drag", "claw_self_pull")

# --- editing a raw dataset ---------------------------------------------------------------


def copy_dataset(src: Path, dst: Path) -> Path:
    """Copy a raw dataset folder (one fresh copy per case)."""
    shutil.copytree(src, dst)
    return dst


def read_trials(raw: Path) -> pd.DataFrame:
    """trials.csv as strings (cells exactly as written)."""
    return pd.read_csv(raw / "trials.csv", dtype=str, keep_default_na=False)


def write_trials(raw: Path, df: pd.DataFrame) -> None:
    df.to_csv(raw / "trials.csv", index=False, lineterminator="\n")


def keep_trials(raw: Path, keep) -> pd.DataFrame:
    """Keep only the trials.csv rows where ``keep(row_df)`` is True (a boolean mask)."""
    df = read_trials(raw)
    df = df[keep(df)].reset_index(drop=True)
    write_trials(raw, df)
    return df


def trial_file(raw: Path, trial: str) -> Path:
    df = read_trials(raw)
    return raw / df.loc[df["trial"] == trial, "file"].iloc[0]


def set_cell(raw: Path, trial: str, column: str, value: str) -> None:
    df = read_trials(raw)
    df.loc[df["trial"] == trial, column] = value
    write_trials(raw, df)


def read_table(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)


def write_dltdv(path: Path, df: pd.DataFrame) -> None:
    """Write a DLTdv table as DLTdv does (``%.6f``, ``NaN`` for untracked)."""
    df.to_csv(path, index=False, float_format="%.6f", na_rep="NaN", lineterminator="\n")


def write_force_table(path: Path, df: pd.DataFrame) -> None:
    df.to_csv(path, index=False, float_format="%.10g", lineterminator="\n")


def edit_meta(raw: Path, fn) -> None:
    """Apply ``fn(meta_dict)`` to dataset.yaml (safe-dumped back)."""
    import yaml

    meta = yaml.safe_load((raw / "dataset.yaml").read_text())
    fn(meta)
    (raw / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


# --- running the stages ------------------------------------------------------------------


@dataclass
class Outcome:
    """What a pipeline run left behind: exit code per verb run (in order), the stderr of
    the first failing verb, and the results folder."""

    results: Path
    codes: dict[str, int] = field(default_factory=dict)
    stderr: str = ""

    @property
    def failed(self) -> str | None:
        return next((k for k, v in self.codes.items() if v != 0), None)

    @property
    def summary(self) -> dict:
        return json.loads((self.results / "summary.json").read_text())

    def stage(self, name: str) -> dict:
        return json.loads((self.results / name / f"{name}.json").read_text())

    def excluded(self) -> dict[str, str]:
        """{trial: reason} of summary.json's excluded_trials (reasons of one trial joined)."""
        out: dict[str, str] = {}
        for e in self.summary["excluded_trials"]:
            out[e["trial"]] = "; ".join(filter(None, [out.get(e["trial"]), e["reason"]]))
        return out


def _verb(argv: list[str]) -> tuple[int, str]:
    from threep_analysis import pipeline

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = pipeline.main(argv)
    return rc, err.getvalue()


def run_stages(raw: Path, results: Path, n_boot: int = 200,
               figures: bool | list[str] = False) -> Outcome:
    """Run the workflow's verbs on ``raw`` in dependency order, stopping at the first
    non-zero exit (as Snakemake does); only the experiments present get their stages,
    like ``workflow/rules/common.smk``. ``figures`` adds the figures verb (slower): True for
    every figure the workflow would build, or a list of names."""
    results = Path(results)
    out = Outcome(results)
    try:
        exps = set(read_trials(raw)["experiment"])
    except Exception:  # noqa: BLE001 - unreadable trials.csv: let ingest report it
        exps = {"locomotion"}
    boot = ["--n-boot", str(n_boot), "--seed", "0"]
    tk = results / "tracks"
    plan: list[tuple[str, list[str]]] = []
    for e in TRACKED:
        if e in exps:
            plan.append((f"ingest:{e}", ["ingest", "--dataset", str(raw), "--experiment", e,
                                         "--out", str(tk / f"{e}.parquet")]))
    if set(FORCE) & exps:  # checked force traces, at the start like the tracks
        plan.append(("ingest:forces", ["ingest-forces", "--dataset", str(raw), "--out",
                                       str(tk / "forces.parquet")]))
    parts = []
    if {"transmission_bench", "transmission_sweep"} & exps:
        b = str(tk / "transmission_bench.parquet") if "transmission_bench" in exps else ""
        s = str(tk / "transmission_sweep.parquet") if "transmission_sweep" in exps else ""
        plan.append(("transmission", ["transmission", "--dataset", str(raw), "--bench", b,
                                      "--sweep", s, "--out", str(results / "transmission"),
                                      *boot]))
        parts.append(results / "transmission" / "transmission.json")
    if "stopping" in exps:
        plan.append(("stopping", ["stopping", "--dataset", str(raw), "--tracks",
                                  str(tk / "stopping.parquet"), "--out", str(results / "friction"),
                                  *boot]))
        parts.append(results / "friction" / "stopping.json")
    if set(FORCE) & exps:
        st = str(results / "friction" / "stopping.csv") if "stopping" in exps else ""
        plan.append(("friction", ["friction", "--dataset", str(raw), "--stopping", st,
                                  "--forces", str(tk / "forces.parquet"),
                                  "--out", str(results / "friction"), *boot]))
        parts.append(results / "friction" / "friction.json")
    if "locomotion" in exps:
        plan.append(("locomotion", ["locomotion", "--dataset", str(raw), "--tracks",
                                    str(tk / "locomotion.parquet"), "--out",
                                    str(results / "locomotion"), *boot]))
        plan.append(("claws", ["claws", "--kinematics",
                               str(results / "locomotion" / "kinematics.parquet"), "--trials",
                               str(results / "locomotion" / "trials.csv"), "--out",
                               str(results / "claws"), *boot]))
        parts += [results / "locomotion" / "locomotion.json", results / "claws" / "claws.json"]
    plan.append(("summary", ["summary", *map(str, parts), "--out", str(results / "summary.json")]))
    if figures:
        plan.append(("figures", ["figures", "--dataset", str(raw), "--results", str(results),
                                 "--only", *(figure_names(exps) if figures is True
                                             else figures)]))
    for name, argv in plan:
        rc, err = _verb(argv)
        out.codes[name] = rc
        if rc != 0:
            out.stderr = err
            break
    return out


def figure_names(exps: set[str]) -> list[str]:
    """The figures the workflow asks for given the experiments (as common.smk, minus
    fig10 whose model tables are data-independent)."""
    names = ["fig4"]
    if "transmission_bench" in exps:
        names.append("fig6")
    if "transmission_sweep" in exps:
        names.append("fig13")
    if "locomotion" in exps:
        names += ["fig7", "fig8", "fig9"]
    if {"claw_drag", "claw_self_pull", "stopping"} <= exps:
        names.append("friction")
    return names


# --- checks ------------------------------------------------------------------------------


def _floats(x) -> list:
    if isinstance(x, dict):
        return [v for val in x.values() for v in _floats(val)]
    if isinstance(x, list | tuple):
        return [v for val in x for v in _floats(val)]
    return [x]


def silent_nans(summary: dict) -> list[str]:
    """Quantities whose ``value`` or ``ci95`` holds a null/NaN/inf without saying why (a
    ``note``/``reason`` field in the entry). Empty list = no silent NaN."""
    bad = []
    for key, e in summary.get("quantities", {}).items():
        explained = bool(e.get("note") or e.get("reason"))
        for part in ("value", "ci95"):
            if part == "ci95" and e.get(part) is None and key == "locomotion.dip_frequencies_hz":
                continue  # a list of detected frequencies has no CI (documented)
            vals = _floats(e.get(part))
            ok = all(isinstance(v, int | float) and not isinstance(v, bool)
                     and math.isfinite(v) for v in vals)
            if not ok and not explained:
                bad.append(f"{key}.{part} = {e.get(part)!r}")
    return bad


# plotted y column per figure CSV and panel prefix; NaN allowed only where documented
FIGURE_Y = {
    "fig4": {"": "output_mm"},
    "fig6": {"": "displacement_mm"},
    "fig7": {"": "position_mm"},
    "fig8": {"": "speed_mm_s"},
    "fig9": {"a": "claw_vel_mm_s", "b": "fraction"},
    "fig10": {"b": "vel_over_aw", "c": "vel_over_aw", "d": "mean_speed_mm_s"},
    "fig13": {"": "amplitude_mm"},
    "friction": {"a": "force_mN", "b": "force_mN", "c": "position_mm"},
}
# documented gaps: untracked frames stay NaN (a gap in the line, not an invented value)
FIGURE_GAPS = {"fig6"}


def figure_nans(csv: Path, max_gap_frac: float = 0.1) -> list[str]:
    """Rows of a figure CSV whose plotted y value is NaN (per panel). In figures that plot
    raw tracks (``FIGURE_GAPS``) tracking gaps are allowed up to ``max_gap_frac``."""
    name = csv.stem
    spec = FIGURE_Y[name]
    df = pd.read_csv(csv)
    if df.empty:
        return []
    bad = []
    for prefix, col in spec.items():
        sub = df[df["panel"].astype(str).str.startswith(prefix)]
        if "series" in sub and name == "friction":
            # mean_peak rows carry the mean, window rows a drive-period start: no trace value
            sub = sub[~sub["series"].astype(str).isin(("mean_peak", "window"))] if prefix in ("a", "b") else sub
        if name == "fig9" and prefix == "a":
            sub = sub[sub["kind"] == "data"]
        nan = sub[col].isna()
        if name in FIGURE_GAPS and nan.mean() <= max_gap_frac:
            continue
        if nan.any():
            bad.append(f"{csv.name}: {int(nan.sum())} NaN in {col} (panel {prefix or 'all'})")
    return bad


def file_hashes(root: Path, exclude_dirs: tuple[str, ...] = ("logs",),
                exclude_suffixes: tuple[str, ...] = ()) -> dict[str, str]:
    """SHA-256 of every file under ``root`` keyed by relative path (excluded folders and
    suffixes left out)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if not p.is_file():
            continue
        rel = p.relative_to(root)
        if rel.parts[0] in exclude_dirs or p.suffix in exclude_suffixes:
            continue
        out[str(rel)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def parses(path: Path) -> None:
    """Open a result file with the reader of its type (raises if truncated/corrupt)."""
    sfx = path.suffix
    if sfx == ".json":
        json.loads(path.read_text())
    elif sfx == ".csv":
        pd.read_csv(path)
    elif sfx == ".parquet":
        pd.read_parquet(path)
    elif sfx == ".png":
        from PIL import Image

        with Image.open(path) as im:
            im.load()
    elif sfx == ".pdf":
        data = path.read_bytes()
        assert data.startswith(b"%PDF") and b"%%EOF" in data[-64:], path
    elif sfx == ".rrd":
        assert path.stat().st_size > 0, path


def noisy_constant(n: int, value: float, sd: float, seed: int) -> np.ndarray:
    return value + np.random.default_rng(seed).normal(0.0, sd, n)
