"""Load a raw dataset (dataset.yaml + trials.csv + data files) into tidy tables.

:func:`load_dataset` validates the whole folder first (one :class:`DataError` with every
problem, never a traceback for bad data); :func:`load_track` / :func:`load_tracks` give
the tidy per-frame track tables described in docs/contributing.md ("Intermediate
tables"), reconstructing 2-D DLTdv/Argus tracks with the trial's DLT calibration (image points
undistorted first when the dataset declares a camera profile).
Also writers for dataset.yaml and trials.csv so datasets can be produced
programmatically (e.g. by the virtual lab).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from threep_analysis.atomic import write_csv, write_text
from threep_analysis.io._table import parse_number, raise_issues
from threep_analysis.io.dlt import read_coefs, reconstruct
from threep_analysis.io.dltdv import read_xypts, read_xyzpts, read_xyzres
from threep_analysis.io.errors import DataError, log_warning
from threep_analysis.io.offsets import scan_offsets, tracked_cameras
from threep_analysis.io.paths import dataset_file, resolve_sibling, sibling_rel
from threep_analysis.io.profile import CameraProfile, read_profile, undistort_px
from threep_analysis.io.schema_walk import coerce_integers
from threep_analysis.io.units import length_unit, points_to_mm, to_mm
from threep_analysis.io.validate import (
    BENCH,
    OPTIONAL_COLUMNS,
    REQUIRED_COLUMNS,
    TRIAL_NUMBER_COLUMNS,
    check_relpath,
    dataset_schema,
    errors_of,
    extra_columns,
    file_kind,
    format_report,
    load_yaml,
    read_trials_raw,
    validate_dataset,
)

NUMERIC_COLUMNS = TRIAL_NUMBER_COLUMNS


@dataclass
class Dataset:
    """A loaded raw dataset.

    ``root`` is the dataset folder, ``meta`` the parsed dataset.yaml, ``trials`` the trial
    table (one row per trial; ``frequency_hz``, ``amplitude``, ``rate_hz`` as float with
    NaN where empty; ``calibration`` and ``notes`` as strings, ``""`` when absent).
    """

    root: Path
    meta: dict
    trials: pd.DataFrame
    _coefs: dict = field(default_factory=dict, repr=False, compare=False)
    _profile: list = field(default_factory=list, repr=False, compare=False)

    @property
    def name(self) -> str:
        """The dataset's ``name`` from dataset.yaml."""
        return str(self.meta.get("name", self.root.name))

    def trial(self, trial_id: str) -> pd.Series:
        """The trials.csv row of ``trial_id`` (DataError if unknown)."""
        hit = self.trials.index[self.trials["trial"] == trial_id]
        if len(hit) == 0:
            raise DataError(f"trials.csv: unknown trial {trial_id!r}")
        return self.trials.loc[hit[0]]

    def _resolve(self, rel: str, what: str) -> Path:
        p, why = check_relpath(self.root, rel)
        if why or p is None:
            raise DataError(f"trials.csv, {what}: {why}")
        return p

    def path_of(self, trial_id: str) -> Path:
        """Resolved path of the trial's data file, guaranteed inside ``root``."""
        return self._resolve(str(self.trial(trial_id)["file"]), f"trial {trial_id}, file")

    def roles(self, experiment: str) -> dict[str, str]:
        """Point map of ``experiment``: role -> DLTdv point name (dataset.yaml ``points``)."""
        pm = (self.meta.get("points") or {}).get(experiment)
        if not isinstance(pm, dict):
            raise DataError(f"dataset.yaml, key points.{experiment}: no point map")
        return {str(k): str(v) for k, v in pm.items()}

    def calibration(self, trial_id: str) -> np.ndarray:
        """DLT coefficients ``(11, n_cams)`` of the trial (its ``calibration`` column, else
        ``instruments.cameras.calibration``). Cached per file."""
        rel = str(self.trial(trial_id).get("calibration", "") or "")
        if not rel:
            rel = str(((self.meta.get("instruments") or {}).get("cameras") or {})
                      .get("calibration", ""))
        if not rel:
            raise DataError(f"dataset.yaml, key instruments.cameras.calibration: missing "
                            f"(needed for trial {trial_id})")
        if rel not in self._coefs:
            self._coefs[rel] = read_coefs(self._resolve(rel, f"trial {trial_id}, calibration"))
        return self._coefs[rel]

    def profile(self) -> CameraProfile | None:
        """The camera profile ``instruments.cameras.profile`` (None when not declared),
        read once through the dataset resolver."""
        if not self._profile:
            rel = ((self.meta.get("instruments") or {}).get("cameras") or {}).get("profile")
            prof = None
            if rel is not None:
                p, why = check_relpath(self.root, str(rel))
                if why or p is None:
                    raise DataError(f"dataset.yaml, key instruments.cameras.profile: {why}")
                count = self.meta["instruments"]["cameras"].get("count")
                prof = read_profile(p, count if isinstance(count, int) else None)
            self._profile.append(prof)
        return self._profile[0]


def _typed_trials(raw: pd.DataFrame) -> pd.DataFrame:
    df = pd.DataFrame({"trial": raw["trial"].astype(str)})
    for c in REQUIRED_COLUMNS[1:]:
        if c in NUMERIC_COLUMNS:  # the validator's parser: no spelling it refuses is read
            df[c] = np.array([v if v is not None else np.nan
                              for v in (parse_number(x)[0] for x in raw[c])], dtype=float)
        else:
            df[c] = raw[c].astype(str)
    for c in OPTIONAL_COLUMNS:
        df[c] = raw[c].astype(str) if c in raw.columns else ""
    for c in extra_columns(list(raw.columns)):  # operator, date, surface, ...: kept as text
        df[c] = raw[c].astype(str)
    return df


def load_dataset(path: str | os.PathLike, validate: bool = True,
                 experiments: list[str] | tuple[str, ...] | None = None) -> Dataset:
    """Load a dataset folder.

    With ``validate`` (default) the whole folder is checked by
    :func:`~threep_analysis.io.validate.validate_dataset` first and a single
    :class:`DataError` carrying every problem (``.problems``, one string each) is raised
    if anything is wrong. ``experiments`` restricts the data-file checks to those
    experiment types (dataset.yaml, trials.csv and calibrations are always checked); the
    returned table still lists all trials. With ``validate=False`` only dataset.yaml and
    trials.csv are parsed (for jobs that run after a validation step).
    """
    root = Path(path)
    if validate:
        problems = validate_dataset(root, experiments=experiments)
        errors = errors_of(problems)
        if errors:
            raise DataError(format_report(errors, root).rstrip("\n"),
                            [str(p) for p in errors])
        for p in problems:  # accepted with a warning: into the run log (stderr)
            log_warning(str(p))
    yaml_path, why_y = dataset_file(root, "dataset.yaml")
    trials_path, why_t = dataset_file(root, "trials.csv")
    if why_y or why_t:
        raise DataError(f"{root}: " + "; ".join(
            f"{n}: {w}" for n, w in (("dataset.yaml", why_y), ("trials.csv", why_t)) if w))
    if yaml_path is None or trials_path is None or not yaml_path.is_file() or \
            not trials_path.is_file():
        raise DataError(f"{root}: not a dataset folder (needs dataset.yaml and trials.csv)")
    meta, issues = load_yaml(yaml_path)
    if issues:
        raise_issues(Path("dataset.yaml"), issues)
    if not isinstance(meta, dict):
        raise DataError("dataset.yaml: must be a mapping of keys (format_version, name, ...)")
    coerce_integers(meta, dataset_schema())  # count: 2.0 -> 2, as the validator read it
    raw, issues = read_trials_raw(trials_path)
    if issues or raw is None:
        raise_issues(Path("trials.csv"), issues)
    missing = [c for c in REQUIRED_COLUMNS if c not in raw.columns]
    if missing:
        raise DataError(f"trials.csv, row 1: missing column(s) {', '.join(missing)}")
    return Dataset(root=root, meta=meta, trials=_typed_trials(raw))


def _flip(uv: np.ndarray, heights: list | float | None, what: str) -> np.ndarray:
    """Convert top-left-origin image y to DLTdv's bottom-left: ``v' = height - v``."""
    if heights is None:
        raise DataError(f"dataset.yaml, key {what}: required when image_origin is top_left")
    h = np.broadcast_to(np.asarray(heights, dtype=float), (uv.shape[1],)) \
        if np.ndim(heights) == 0 else np.asarray(heights, dtype=float)[: uv.shape[1]]
    if h.shape[0] < uv.shape[1]:
        raise DataError(f"dataset.yaml, key {what}: {h.shape[0]} heights for {uv.shape[1]} "
                        "cameras")
    out = uv.copy()
    out[:, :, 1] = h[None, :] - out[:, :, 1]
    return out


def _pick(pts: dict[str, np.ndarray], name: str, role: str, rel: str) -> np.ndarray:
    if name not in pts:
        raise DataError(f"{rel}, row 1: point {name!r} (role {role}) is not in the file "
                        f"(it has {', '.join(pts)})")
    return pts[name]


def load_track(ds: Dataset, trial_id: str) -> pd.DataFrame:
    """Tidy per-frame track table of one trial (docs/contributing.md "Intermediate tables").

    Columns: ``trial, frame, time_s`` (frame k at ``k / rate_hz``), then for each role of
    the experiment's point map ``<role>_x_mm, <role>_y_mm, <role>_z_mm, <role>_res_px``,
    then, when 2-D camera data exist (the file itself or a sibling ``xypts`` of an
    ``xyzpts`` file), ``<role>_cam<j>_u_px, <role>_cam<j>_v_px`` in DLTdv's bottom-left
    image convention (flipped from ``top_left`` with ``image_height_px`` if declared).

    Coordinates are in mm: ``xyzpts`` values and points reconstructed with the
    calibration are in the dataset's ``units.length`` and converted by
    :mod:`threep_analysis.io.units` (the one place that converts lengths).
    2-D multi-camera files are reconstructed with :func:`~threep_analysis.io.dlt.reconstruct`
    and the trial's calibration (its first ``n_cams`` columns), after undistorting the image
    points with the dataset's camera profile if it declares one (the camera columns stay
    as tracked); ``res_px`` is DLTdv's dltres, in undistorted pixels. A camera offsets file
    next to the track is checked (:func:`~threep_analysis.io.offsets.scan_offsets`): the
    rows are on one clock as stored. For ``xyzpts`` files ``res_px`` comes from a sibling
    ``xyzres`` file, else NaN.
    Bench tracks (single-camera ``xypts`` of ``transmission_bench``/``_sweep``) give only
    ``<role>_x_mm = u * mm_per_px`` and ``<role>_y_mm = v * mm_per_px``.
    """
    row = ds.trial(trial_id)
    exp = str(row["experiment"])
    rel = str(row["file"])
    roles = ds.roles(exp)
    path = ds.path_of(trial_id)
    kind = file_kind(rel)
    rate = float(row["rate_hz"])
    instruments = ds.meta.get("instruments") or {}
    cams = instruments.get("cameras") or {}
    cols: dict[str, np.ndarray] = {}
    cam_cols: dict[str, np.ndarray] = {}

    def add_cams(role: str, uv: np.ndarray) -> None:
        for j in range(uv.shape[1]):
            cam_cols[f"{role}_cam{j + 1}_u_px"] = uv[:, j, 0]
            cam_cols[f"{role}_cam{j + 1}_v_px"] = uv[:, j, 1]

    def to_bottom_left(uv: np.ndarray) -> np.ndarray:
        if cams.get("image_origin") == "top_left":
            return _flip(uv, cams.get("image_height_px"), "instruments.cameras.image_height_px")
        return uv

    count = cams.get("count")
    max_cams = count if isinstance(count, int) and not isinstance(count, bool) and \
        count >= 1 else None
    heights = cams.get("image_height_px")
    heights = heights if isinstance(heights, list) else None

    def sib(k: str) -> Path | None:
        sp, srel, why = resolve_sibling(ds.root, rel, k)
        if why:  # never opened, never quoted
            raise DataError(f"{srel}: sibling {k} file of trial {trial_id}: {why}")
        return sp

    def check_offsets(n_frames: int, n_cams: int, tracked: np.ndarray | None) -> None:
        so = sib("offsets")
        if so is not None:
            _, issues = scan_offsets(so, n_frames, n_cams, tracked)
            if issues:
                raise_issues(Path(sibling_rel(rel, "offsets") or so.name), issues)

    unit = length_unit(ds.meta)  # of the 3-D coordinates and the calibration's lab frame
    if kind == "xyzpts":
        pts = points_to_mm(read_xyzpts(path), unit)
        sres, sxy = sib("xyzres"), sib("xypts")
        res = read_xyzres(sres) if sres is not None else {}
        xy = read_xypts(sxy, max_cams, heights) if sxy is not None else {}
        if pts and max_cams is not None:
            check_offsets(next(iter(pts.values())).shape[0], max_cams, None)
        for role, name in roles.items():
            a = _pick(pts, name, role, rel)
            n = a.shape[0]
            cols[f"{role}_x_mm"], cols[f"{role}_y_mm"], cols[f"{role}_z_mm"] = a.T
            r = res.get(name)
            cols[f"{role}_res_px"] = r if r is not None and r.shape[0] == n else np.full(n, np.nan)
            if name in xy and xy[name].shape[0] == n:
                add_cams(role, to_bottom_left(xy[name]))
    elif kind == "xypts":
        if exp in BENCH:
            bh = (instruments.get("bench_camera") or {}).get("image_height_px")
            pts = read_xypts(path, None, [bh] if isinstance(bh, int | float) else None)
        else:
            pts = read_xypts(path, max_cams, heights)
        if exp in BENCH:
            bench = instruments.get("bench_camera") or {}
            scale = bench.get("mm_per_px")
            if scale is None:
                raise DataError("dataset.yaml, key instruments.bench_camera.mm_per_px: missing "
                                f"(needed for bench trial {trial_id})")
            for role, name in roles.items():
                uv = _pick(pts, name, role, rel)
                if uv.shape[1] != 1:
                    raise DataError(f"{rel}, row 1: {uv.shape[1]} cameras; bench tracks are "
                                    "single-camera")
                if bench.get("image_origin") == "top_left":
                    uv = _flip(uv, bench.get("image_height_px"),
                               "instruments.bench_camera.image_height_px")
                cols[f"{role}_x_mm"] = uv[:, 0, 0] * float(scale)
                cols[f"{role}_y_mm"] = uv[:, 0, 1] * float(scale)
        else:
            coefs = ds.calibration(trial_id)
            profile = ds.profile()
            if pts:
                tracked = tracked_cameras(pts)
                check_offsets(tracked.shape[0], tracked.shape[1], tracked)
            for role, name in roles.items():
                raw = _pick(pts, name, role, rel)
                n_cams = raw.shape[1]
                if coefs.shape[1] < n_cams:
                    raise DataError(f"calibration has {coefs.shape[1]} camera(s), fewer than "
                                    f"the {n_cams} in {rel}")
                ideal = raw
                if profile is not None:  # in the file's own image coordinates
                    if profile.n_cams < n_cams:
                        raise DataError(f"camera profile has {profile.n_cams} camera(s), fewer "
                                        f"than the {n_cams} in {rel}")
                    ideal, n_bad = undistort_px(profile, raw)
                    if n_bad:
                        raise DataError(f"{rel}: point {name!r}: {n_bad} image point(s) cannot "
                                        "be undistorted with the camera profile")
                xyz, res = reconstruct(coefs[:, :n_cams], to_bottom_left(ideal))  # calibration's unit
                xyz = to_mm(xyz, unit)
                cols[f"{role}_x_mm"], cols[f"{role}_y_mm"], cols[f"{role}_z_mm"] = xyz.T
                cols[f"{role}_res_px"] = res
                add_cams(role, to_bottom_left(raw))
    else:
        raise DataError(f"trials.csv, trial {trial_id}: {rel!r} is not a DLTdv xypts/xyzpts "
                        f"file ({exp} is a tracking experiment)")
    n = len(next(iter(cols.values()))) if cols else 0
    frame = np.arange(n, dtype=np.int64)
    out = {"trial": np.full(n, trial_id, dtype=object), "frame": frame, "time_s": frame / rate}
    out.update(cols)
    out.update(cam_cols)
    df = pd.DataFrame(out)
    df["trial"] = df["trial"].astype(str)
    return df


def load_tracks(ds: Dataset, trial_ids: list[str]) -> pd.DataFrame:
    """:func:`load_track` for several trials, concatenated (columns missing in a trial, e.g.
    camera columns of a 3-D-only trial, are NaN)."""
    frames = [load_track(ds, t) for t in trial_ids]
    if not frames:
        return pd.DataFrame({"trial": pd.Series(dtype=str), "frame": pd.Series(dtype=np.int64),
                             "time_s": pd.Series(dtype=float)})
    return pd.concat(frames, ignore_index=True)


def write_dataset_yaml(path: str | os.PathLike, meta: dict) -> None:
    """Atomically write ``meta`` as dataset.yaml (key order kept, block style)."""
    write_text(path, yaml.safe_dump(meta, sort_keys=False, default_flow_style=False,
                                    allow_unicode=True))


def write_trials_csv(path: str | os.PathLike, trials: pd.DataFrame) -> None:
    """Atomically write a trial table: required columns first, then optional ones present;
    NaN as an empty cell, numbers as ``%.10g``; extra columns (:func:`~threep_analysis.io.
    validate.extra_columns`) last. Unknown columns raise ``ValueError``."""
    extra = extra_columns(list(trials.columns))
    unknown = [c for c in trials.columns
               if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS and c not in extra]
    if unknown:
        raise ValueError(f"unknown trials.csv column(s): {unknown}")
    missing = [c for c in REQUIRED_COLUMNS if c not in trials.columns]
    if missing:
        raise ValueError(f"missing trials.csv column(s): {missing}")
    order = list(REQUIRED_COLUMNS) + [c for c in OPTIONAL_COLUMNS if c in trials.columns] + extra
    write_csv(path, trials[order])
