"""Write the rerun recordings of a dataset's chosen locomotion trials (one workflow job).

Reads the batched tables once (``tracks/locomotion.parquet``, ``locomotion/kinematics.parquet``,
``locomotion/trials.csv``), writes ``<out_dir>/<trial>.rrd`` per chosen trial and a manifest
``<out_dir>/index.json`` (trial -> file, frequency, setup, amplitude).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from threep_analysis.atomic import write_json
from threep_analysis.io.errors import DataError
from threep_analysis.tables import read_result_csv
from threep_analysis.viewer.recording import build_recording

TrialSpec = Sequence[str] | Literal["all", "default"]
#: ``model_velocity(meta, time_s) -> vel_mm_s`` (same length as ``time_s``); ``meta`` has
#: dataset, trial, frequency_hz, setup, amplitude and amplitude_mm (may be None).
ModelVelocity = Callable[[Mapping[str, Any], np.ndarray], np.ndarray]


def _bool_col(s: pd.Series) -> np.ndarray:
    if s.dtype == bool:
        return s.to_numpy()
    return s.astype(str).str.strip().str.lower().isin(["true", "1", "yes"]).to_numpy()


def select_trials(
    trials: pd.DataFrame, spec: TrialSpec, *, source: str = "trials.csv"
) -> list[str]:
    """Trial ids chosen by ``spec``.

    ``"all"``: every trial in table order. ``"default"``: one per (setup, frequency_hz),
    preferring used trials, then the highest drive amplitude, then the smallest trial id
    (deterministic). A list: exactly those ids (unknown ids raise DataError naming
    ``source``), in the given order without duplicates.
    """
    for col in ("trial", "setup", "frequency_hz", "amplitude"):
        if col not in trials.columns:
            raise DataError(f"{source}: missing column {col}")
    ids = trials["trial"].astype(str)
    if isinstance(spec, str):
        if spec == "all":
            return list(dict.fromkeys(ids))
        if spec != "default":
            raise DataError(
                f"viewer trials: {spec!r} is not 'all', 'default' or a list of trial ids"
            )
        df = trials.assign(
            _id=ids,
            _used=_bool_col(trials["used"]) if "used" in trials.columns else True,
            _amp=pd.to_numeric(trials["amplitude"], errors="coerce"),
            _f=pd.to_numeric(trials["frequency_hz"], errors="coerce"),
        )
        df = df.sort_values(
            ["setup", "_f", "_used", "_amp", "_id"], ascending=[True, True, False, False, True]
        )
        return df.drop_duplicates(["setup", "_f"], keep="first")["_id"].tolist()
    wanted = list(dict.fromkeys(str(t) for t in spec))
    known = set(ids)
    unknown = [t for t in wanted if t not in known]
    if unknown:
        raise DataError(f"{source}: unknown trial id(s) {', '.join(unknown)} (the viewer "
                        "shows locomotion trials; this table lists the dataset's locomotion "
                        "trials)")
    return wanted


def _amplitude_for(
    amplitude_mm: float | Callable[[Mapping[str, Any]], float] | None, meta: Mapping[str, Any]
) -> float | None:
    if amplitude_mm is None:
        return None
    if callable(amplitude_mm):
        return float(amplitude_mm(meta))
    # full-drive output amplitude scaled linearly by the drive fraction (small-angle
    # approximation of eqs. 1-3; pass a callable for the exact transmission kinematics)
    return float(amplitude_mm) * float(meta["amplitude"])


def write_recordings(
    tracks_parquet: str | os.PathLike,
    kinematics_parquet: str | os.PathLike,
    trials_csv: str | os.PathLike,
    out_dir: str | os.PathLike,
    trials: TrialSpec = "default",
    *,
    dataset: str | None = None,
    amplitude_mm: float | Callable[[Mapping[str, Any]], float] | None = None,
    model_velocity: ModelVelocity | None = None,
    threshold_mm_s: float = 35.0,
    trail_frames: int = 20,
    write_index: bool = True,
) -> list[Path]:
    """Write ``<out_dir>/<trial>.rrd`` for the chosen trials; return the paths in order.

    Parameters
    ----------
    trials:
        ``"default"`` (one per setup and frequency), ``"all"`` or a list of trial ids
        (see :func:`select_trials`).
    dataset:
        Dataset name stored in the recordings; default: the name of ``out_dir``'s parent
        (``results/<dataset>/viewer``).
    amplitude_mm:
        Transmission output amplitude A (mm) at full drive, scaled by each trial's drive
        fraction ``amplitude``; or a callable ``meta -> A_mm``; ``None`` omits the
        reference velocity A omega |sin omega t|.
    model_velocity:
        Optional ``(meta, time_s) -> vel_mm_s`` evaluated on the trial's kinematics times.
    """
    out = Path(out_dir)
    ds = dataset if dataset is not None else out.resolve().parent.name
    trials_df = read_result_csv(trials_csv)
    chosen = select_trials(trials_df, trials, source=str(trials_csv))
    if not chosen:
        if write_index:
            write_json(out / "index.json", {"dataset": ds, "trials": {}})
            _prune(out, set())
        return []
    filt = [("trial", "in", chosen)]
    try:
        tracks = pd.read_parquet(tracks_parquet, filters=filt)
        kin = pd.read_parquet(kinematics_parquet, filters=filt)
    except (KeyError, ValueError) as exc:  # e.g. no 'trial' column to filter on
        raise DataError(
            f"{tracks_parquet} / {kinematics_parquet}: cannot select trials ({exc})"
        ) from exc
    for df, src in ((tracks, tracks_parquet), (kin, kinematics_parquet)):
        if "trial" not in df.columns:
            raise DataError(f"{src}: missing column trial")
        df["trial"] = df["trial"].astype(str)
    rows = (
        trials_df.assign(trial=trials_df["trial"].astype(str))
        .drop_duplicates("trial")
        .set_index("trial")
    )
    tr_groups = dict(tuple(tracks.groupby("trial", sort=False)))
    kn_groups = dict(tuple(kin.groupby("trial", sort=False)))

    paths: list[Path] = []
    index: dict[str, Any] = {}
    for trial in chosen:  # per-trial loop (allowed); everything inside is columnar
        row = rows.loc[trial]
        if trial not in tr_groups:
            raise DataError(f"{tracks_parquet}: no rows for trial {trial}")
        if trial not in kn_groups:
            raise DataError(f"{kinematics_parquet}: no rows for trial {trial}")
        meta: dict[str, Any] = {
            "dataset": ds,
            "trial": trial,
            "frequency_hz": float(row["frequency_hz"]),
            "setup": str(row["setup"]),
            "amplitude": float(row["amplitude"]),
        }
        a_mm = _amplitude_for(amplitude_mm, meta)
        meta["amplitude_mm"] = a_mm
        mt = mv = None
        if model_velocity is not None:
            mt = kn_groups[trial]["time_s"].to_numpy(dtype=float)
            mv = np.asarray(model_velocity(meta, mt), dtype=float)
        path = build_recording(
            tr_groups[trial],
            kn_groups[trial],
            meta,
            out / f"{trial}.rrd",
            amplitude_mm=a_mm,
            model_time_s=mt,
            model_vel_mm_s=mv,
            threshold_mm_s=threshold_mm_s,
            trail_frames=trail_frames,
        )
        paths.append(path)
        index[trial] = {
            "file": path.name,
            "frequency_hz": meta["frequency_hz"],
            "setup": meta["setup"],
            "amplitude": meta["amplitude"],
            "amplitude_mm": None if a_mm is None or not math.isfinite(a_mm) else a_mm,
            "n_frames": int(len(tr_groups[trial])),
        }
    if write_index:
        write_json(out / "index.json", {"dataset": ds, "trials": index})
        _prune(out, {p.name for p in paths})
    return paths


def _prune(out: Path, keep: set[str]) -> None:
    """Remove recordings in ``out`` that the index no longer lists (trials deselected in
    ``viewer.trials``), so the folder and ``threep view`` never show a stale one."""
    for f in out.glob("*.rrd"):
        if f.name not in keep:
            f.unlink()


def write_trial(
    tracks_parquet: str | os.PathLike,
    kinematics_parquet: str | os.PathLike,
    trials_csv: str | os.PathLike,
    trial: str,
    out_path: str | os.PathLike,
    *,
    dataset: str,
    **kwargs: Any,
) -> Path:
    """Write one trial's recording to an arbitrary ``out_path`` (for ``threep view --save``).

    Same inputs and keyword options as :func:`write_recordings` (``amplitude_mm``,
    ``model_velocity``, ``threshold_mm_s``, ``trail_frames``); no index is written.
    """
    import tempfile  # noqa: PLC0415

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".threep-view-", dir=out.parent) as d:
        (path,) = write_recordings(tracks_parquet, kinematics_parquet, trials_csv, d, [trial],
                                   dataset=dataset, write_index=False, **kwargs)  # fmt: skip
        os.replace(path, out)
    return out
