"""Write one locomotion trial as a rerun recording (``.rrd``), columnar, with a blueprint.

Everything is sent with ``send_columns`` (one call per entity, no per-frame ``log`` loop).
Entity layout (all per-frame entities have exactly one row per frame of their table; a
frame whose value is NaN gets an *empty* row so row counts equal frame counts):

``world/<role>``                  Points3D, one point per frame (empty where untracked),
                                  colour = claw state (body: fixed colour), radius grows
                                  with the reconstruction residual
``world/trail/<role>``            Points3D, the last ``trail_frames`` positions per frame,
                                  each coloured by the claw state at its own frame
``world/path/body``               static LineStrips3D, the whole body path (context)
``cameras/cam<j>/points/<role>``  Points2D, DLTdv image coordinates (px), when tracked in 2-D
``cameras/cam<j>/points/trail/<role>``  Points2D trail, as in 3-D
``series/body_position/s_mm``     Scalars, body position along the path
``series/body_height/z_mm``       Scalars, body height
``series/body_velocity/{raw,kalman,reference,model}``  Scalars (mm/s)
``series/claw_velocity/{claw_front,claw_rear,threshold_pos,threshold_neg}``  Scalars (mm/s)
``series/residual/<role>``        Scalars, reconstruction residual (px)
``states/<claw>``                 StateChange at every claw-state change (state timeline)

Timelines: ``time`` (duration, seconds since the first frame) and ``frame`` (sequence).
The model velocity has its own time base and is only on ``time``.
"""

from __future__ import annotations

import math
import re
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from threep_analysis.atomic import atomic_path
from threep_analysis.io.errors import DataError
from threep_analysis.viewer import _analytics

_analytics.disable_in_process()

import rerun as rr  # noqa: E402  (after the analytics switch is removed)
import rerun.blueprint as rrb  # noqa: E402

APPLICATION_ID = "threep-analysis"
ROLES: tuple[str, ...] = ("body", "claw_front", "claw_rear")
CLAWS: tuple[str, ...] = ("claw_front", "claw_rear")

#: Claw states in table order; index = state code. "" in the table means unknown.
CLAW_STATES: tuple[str, ...] = ("stick", "forward", "backward", "unknown")
#: Fixed, colour-blind-safe colours (Okabe & Ito palette), RGB 0-255, per claw state.
CLAW_STATE_COLORS: dict[str, tuple[int, int, int]] = {
    "stick": (0, 114, 178),  # blue
    "forward": (230, 159, 0),  # orange
    "backward": (204, 121, 167),  # reddish purple
    "unknown": (153, 153, 153),  # grey
}
CLAW_STATE_LABELS: dict[str, str] = {
    "stick": "stick (|v| < threshold)",
    "forward": "forward slip",
    "backward": "backward slip",
    "unknown": "unknown",
}
BODY_COLOR: tuple[int, int, int] = (235, 235, 235)
SERIES_COLORS: dict[str, tuple[int, int, int]] = {
    "raw": (153, 153, 153),
    "kalman": (86, 180, 233),
    "reference": (0, 158, 115),
    "model": (213, 94, 0),
    "claw_front": (230, 159, 0),
    "claw_rear": (86, 180, 233),
    "threshold": (213, 94, 0),
    "body": BODY_COLOR,
    "s_mm": BODY_COLOR,
    "z_mm": BODY_COLOR,
}
#: Plain names of the colours above, for the colour keys written into the view titles.
COLOR_NAMES: dict[tuple[int, int, int], str] = {
    (0, 114, 178): "blue",
    (230, 159, 0): "orange",
    (204, 121, 167): "purple",
    (153, 153, 153): "grey",
    (86, 180, 233): "sky blue",
    (0, 158, 115): "green",
    (213, 94, 0): "vermilion",
    (235, 235, 235): "light grey",
}
#: Point radius (mm) at zero residual, per role.
BASE_RADIUS_MM: dict[str, float] = {"body": 0.5, "claw_front": 0.3, "claw_rear": 0.3}
#: Radius growth per pixel of residual, relative to the base radius; capped at x3.
RADIUS_GAIN_PER_PX: float = 0.5
RADIUS_MAX_FACTOR: float = 3.0
TRAIL_RADIUS_FACTOR: float = 0.4

_CAM_RE = re.compile(r"^(?P<role>body|claw_front|claw_rear)_cam(?P<cam>\d+)_u_px$")


def _rgba_u32(rgb: tuple[int, int, int], alpha: int = 255) -> int:
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | alpha


#: Packed 0xRRGGBBAA colour per state code (same order as CLAW_STATES).
STATE_COLOR_U32: np.ndarray = np.array(
    [_rgba_u32(CLAW_STATE_COLORS[s]) for s in CLAW_STATES], dtype=np.uint32
)


def recording_id_for(dataset: str, trial: str) -> str:
    """Deterministic recording id (UUID5) derived from dataset and trial id."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"threep-analysis/{dataset}/{trial}"))


def claw_state_codes(
    states: pd.Series | np.ndarray, *, where: str = "kinematics", frames: np.ndarray | None = None
) -> np.ndarray:
    """Map claw-state strings to codes 0..3 (stick, forward, backward, unknown).

    Empty strings, None and NaN are ``unknown``. Any other value raises DataError naming
    ``where``, the first offending row (or its frame, when ``frames`` is given) and the value.
    """
    s = pd.Series(states, copy=False)
    s = s.astype(object).where(s.notna(), "")
    lut = {"stick": 0, "forward": 1, "backward": 2, "": 3, "unknown": 3}
    codes = s.map(lut)
    bad = codes.isna().to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        loc = f"frame {frames[i]}" if frames is not None else f"row {i}"
        raise DataError(
            f"{where}: {loc}: claw state {s.iloc[i]!r} is not one of stick, forward, "
            f"backward or empty ({int(bad.sum())} bad rows)"
        )
    return codes.to_numpy(dtype=np.int64)


def reference_velocity_mm_s(
    time_s: np.ndarray, amplitude_mm: float, frequency_hz: float
) -> np.ndarray:
    """No-slip transmission reference velocity A*omega*|sin(omega t)| in mm/s.

    ``amplitude_mm`` is the transmission output amplitude A (mm), omega = 2 pi f. The drive
    phase relative to the first video frame is not known, so t = 0 at the first frame.
    """
    omega = 2.0 * math.pi * float(frequency_hz)
    return float(amplitude_mm) * omega * np.abs(np.sin(omega * np.asarray(time_s, dtype=float)))


# ----------------------------------------------------------------------------- checks


def _require(df: pd.DataFrame, cols: list[str], where: str) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise DataError(f"{where}: missing column(s) {', '.join(missing)}")


def _select_trial(df: pd.DataFrame, trial: str, where: str) -> pd.DataFrame:
    if "trial" in df.columns:
        df = df[df["trial"].astype(str) == str(trial)]
    if len(df) == 0:
        raise DataError(f"{where}: no rows for trial {trial!r}")
    df = df.sort_values("frame", kind="stable").reset_index(drop=True)
    frames = df["frame"].to_numpy()
    dup = np.flatnonzero(np.diff(frames) == 0)
    if dup.size:
        raise DataError(f"{where}: trial {trial!r}: frame {frames[dup[0]]} appears more than once")
    t = df["time_s"].to_numpy(dtype=float)
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DataError(f"{where}: trial {trial!r}: row {i} column time_s is not finite")
    return df


def _meta(meta: Mapping[str, Any]) -> dict[str, Any]:
    missing = [
        k for k in ("dataset", "trial", "frequency_hz", "setup", "amplitude") if k not in meta
    ]
    if missing:
        raise DataError(f"trial metadata: missing key(s) {', '.join(missing)}")
    return dict(meta)


# ----------------------------------------------------------------------------- sending


def _indexes(time_s: np.ndarray, frame: np.ndarray | None) -> list[rr.TimeColumn]:
    idx = [rr.TimeColumn("time", duration=np.asarray(time_s, dtype=np.float64))]
    if frame is not None:
        idx.append(rr.TimeColumn("frame", sequence=np.asarray(frame, dtype=np.int64)))
    return idx


def _send_scalars(
    rec: rr.RecordingStream, path: str, idx: list[rr.TimeColumn], values: np.ndarray
) -> None:
    """One row per index value; NaN values become empty rows (a gap in the plot)."""
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    cols = rr.Scalars.columns(scalars=v[ok]).partition(ok.astype(np.int64))
    rec.send_columns(path, indexes=idx, columns=cols)


def _style(
    rec: rr.RecordingStream, path: str, name: str, color: tuple[int, int, int], width: float = 1.5
) -> None:
    rec.log(path, rr.SeriesLines(colors=[color], names=[name], widths=[width]), static=True)


def _radii(role: str, res_px: np.ndarray) -> np.ndarray:
    base = BASE_RADIUS_MM[role]
    res = np.nan_to_num(np.asarray(res_px, dtype=np.float64), nan=0.0)
    factor = np.clip(1.0 + RADIUS_GAIN_PER_PX * np.maximum(res, 0.0), 1.0, RADIUS_MAX_FACTOR)
    return (base * factor).astype(np.float32)


def _trail(
    pos: np.ndarray, ok: np.ndarray, colors: np.ndarray, n_trail: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, the last ``n_trail`` valid positions (vectorised); returns flat arrays + lengths."""
    n = pos.shape[0]
    k = max(int(n_trail), 1)
    idx = np.arange(n)[:, None] - np.arange(k - 1, -1, -1)[None, :]
    inside = idx >= 0
    idx_c = np.where(inside, idx, 0)
    valid = inside & ok[idx_c]
    flat = idx_c[valid]
    return pos[flat], colors[flat], valid.sum(axis=1).astype(np.int64)


def build_recording(
    tracks: pd.DataFrame,
    kin: pd.DataFrame,
    meta: Mapping[str, Any],
    out_path: Path | str,
    *,
    amplitude_mm: float | None,
    model_time_s: np.ndarray | None = None,
    model_vel_mm_s: np.ndarray | None = None,
    threshold_mm_s: float = 35.0,
    trail_frames: int = 20,
) -> Path:
    """Write one trial's rerun recording to ``out_path`` (atomically) and return the path.

    Parameters
    ----------
    tracks:
        3-D tracks (``tracks/locomotion.parquet`` columns): ``frame, time_s`` and
        ``<role>_{x,y,z}_mm, <role>_res_px`` for body, claw_front, claw_rear; optionally
        ``<role>_cam<j>_{u,v}_px``. Rows of other trials (column ``trial``) are ignored.
    kin:
        Kinematics (``locomotion/kinematics.parquet`` columns) of the same trial.
    meta:
        ``dataset, trial, frequency_hz, setup, amplitude`` (amplitude = fraction of full
        drive); stored as recording properties.
    amplitude_mm:
        Transmission output amplitude A (mm) for the reference velocity A omega |sin omega t|
        (t = 0 at the first frame: the drive phase is not known). ``None`` omits the reference.
    model_time_s, model_vel_mm_s:
        Optional model-predicted body velocity (s, mm/s), same length; logged on ``time`` only.
    threshold_mm_s:
        Claw stick/slip velocity threshold drawn as +/- lines (paper: 35 mm/s).
    trail_frames:
        Trail length in frames (the paper filmed at 20 frames per drive cycle).

    Raises DataError for missing columns, duplicate frames, unknown claw states or a
    malformed model series.
    """
    m = _meta(meta)
    dataset, trial = str(m["dataset"]), str(m["trial"])
    frequency_hz = float(m["frequency_hz"])
    out_path = Path(out_path)

    tracks_cols = ["frame", "time_s"] + [
        f"{r}_{a}" for r in ROLES for a in ("x_mm", "y_mm", "z_mm", "res_px")
    ]
    kin_cols = [
        "frame", "time_s", "body_s_mm", "body_vel_raw_mm_s", "body_vel_kf_mm_s", "body_z_mm",
        "claw_front_vel_mm_s", "claw_rear_vel_mm_s", "claw_front_state", "claw_rear_state",
    ]  # fmt: skip
    _require(tracks, tracks_cols, f"tracks table (trial {trial})")
    _require(kin, kin_cols, f"kinematics table (trial {trial})")
    tr = _select_trial(tracks, trial, "tracks table")
    kn = _select_trial(kin, trial, "kinematics table")

    if (model_time_s is None) != (model_vel_mm_s is None):
        raise DataError(
            f"model velocity for trial {trial}: give both model_time_s and model_vel_mm_s"
        )
    if model_time_s is not None:
        mt = np.asarray(model_time_s, dtype=np.float64).ravel()
        mv = np.asarray(model_vel_mm_s, dtype=np.float64).ravel()
        if mt.shape != mv.shape:
            raise DataError(
                f"model velocity for trial {trial}: model_time_s has {mt.size} values, "
                f"model_vel_mm_s has {mv.size}"
            )
        if not np.all(np.isfinite(mt)):
            raise DataError(f"model velocity for trial {trial}: model_time_s has non-finite values")

    codes = {
        c: claw_state_codes(
            kn[f"{c}_state"],
            where=f"kinematics table (trial {trial}), column {c}_state",
            frames=kn["frame"].to_numpy(),
        )
        for c in CLAWS
    }

    # claw state per *tracks* frame (unknown where the kinematics has no such frame)
    kframes = kn["frame"].to_numpy()
    tframes = tr["frame"].to_numpy()
    pos_in_k = np.searchsorted(kframes, tframes)
    pos_in_k_c = np.clip(pos_in_k, 0, len(kframes) - 1)
    matched = kframes[pos_in_k_c] == tframes
    track_codes = {c: np.where(matched, codes[c][pos_in_k_c], 3) for c in CLAWS}

    rec = rr.RecordingStream(
        APPLICATION_ID, recording_id=recording_id_for(dataset, trial), send_properties=False
    )
    cams = sorted(
        {
            (int(mm.group("cam")), mm.group("role"))
            for col in tr.columns
            if (mm := _CAM_RE.match(col))
        }
    )
    cam_ids = sorted({c for c, _ in cams})
    blueprint = make_blueprint(cam_ids, threshold_mm_s=float(threshold_mm_s),
                               reference=amplitude_mm is not None, model=model_time_s is not None)

    with atomic_path(out_path) as tmp:
        rec.save(tmp, default_blueprint=blueprint)
        try:
            rec.send_recording_name(f"{dataset}/{trial}")
            props = {
                "dataset": dataset,
                "trial": trial,
                "frequency_hz": frequency_hz,
                "setup": str(m["setup"]),
                "amplitude": float(m["amplitude"]),
                "amplitude_mm": float("nan") if amplitude_mm is None else float(amplitude_mm),
                "threshold_mm_s": float(threshold_mm_s),
                "n_frames": int(len(tr)),
            }
            rec.send_property("trial", rr.AnyValues(**props))
            _send_world(rec, tr, track_codes, trail_frames)
            _send_cameras(rec, tr, cams, track_codes, trail_frames)
            _send_series(rec, tr, kn, codes, m, amplitude_mm, threshold_mm_s)
            if model_time_s is not None:
                ok = np.isfinite(mv)
                rec.send_columns(
                    "series/body_velocity/model",
                    indexes=_indexes(mt, None),
                    columns=rr.Scalars.columns(scalars=mv[ok]).partition(ok.astype(np.int64)),
                )
                _style(rec, "series/body_velocity/model", "model", SERIES_COLORS["model"], 2.0)
        finally:
            rec.flush()
            rec.disconnect()
    return out_path


def _send_world(
    rec: rr.RecordingStream, tr: pd.DataFrame, track_codes: dict[str, np.ndarray], trail_frames: int
) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    idx = _indexes(tr["time_s"].to_numpy(), tr["frame"].to_numpy())
    n = len(tr)
    for role in ROLES:
        pos = tr[[f"{role}_x_mm", f"{role}_y_mm", f"{role}_z_mm"]].to_numpy(dtype=np.float32)
        ok = np.all(np.isfinite(pos), axis=1)
        if role in track_codes:
            colors = STATE_COLOR_U32[track_codes[role]]
        else:
            colors = np.full(n, _rgba_u32(BODY_COLOR), dtype=np.uint32)
        radii = _radii(role, tr[f"{role}_res_px"].to_numpy())
        cols = rr.Points3D.columns(positions=pos[ok], colors=colors[ok], radii=radii[ok]).partition(
            ok.astype(np.int64)
        )
        rec.send_columns(f"world/{role}", indexes=idx, columns=cols)
        tpos, tcol, tlen = _trail(pos, ok, colors, trail_frames)
        trail_r = np.full(
            tpos.shape[0], BASE_RADIUS_MM[role] * TRAIL_RADIUS_FACTOR, dtype=np.float32
        )
        cols = rr.Points3D.columns(positions=tpos, colors=tcol, radii=trail_r).partition(tlen)
        rec.send_columns(f"world/trail/{role}", indexes=idx, columns=cols)
        if role == "body" and ok.sum() >= 2:
            rec.log(
                "world/path/body",
                rr.LineStrips3D([pos[ok]], colors=[(120, 120, 120)], radii=[0.05]),
                static=True,
            )


def _send_cameras(
    rec: rr.RecordingStream,
    tr: pd.DataFrame,
    cams: list[tuple[int, str]],
    track_codes: dict[str, np.ndarray],
    trail_frames: int,
) -> None:
    if not cams:
        return
    idx = _indexes(tr["time_s"].to_numpy(), tr["frame"].to_numpy())
    n = len(tr)
    for cam in sorted({c for c, _ in cams}):
        # DLTdv image coordinates have a bottom-left origin (v up); rerun's 2-D space is
        # y-down, so a static transform flips the display while the data stay in px.
        rec.log(
            f"cameras/cam{cam}/points",
            rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]),
            static=True,
        )
    for cam, role in cams:
        vcol = f"{role}_cam{cam}_v_px"
        if vcol not in tr.columns:
            raise DataError(f"tracks table: column {role}_cam{cam}_u_px has no matching {vcol}")
        uv = tr[[f"{role}_cam{cam}_u_px", vcol]].to_numpy(dtype=np.float32)
        ok = np.all(np.isfinite(uv), axis=1)
        if role in track_codes:
            colors = STATE_COLOR_U32[track_codes[role]]
        else:
            colors = np.full(n, _rgba_u32(BODY_COLOR), dtype=np.uint32)
        # negative radii are UI points in rerun: markers stay visible at any zoom
        radii = np.full(int(ok.sum()), -5.0 if role == "body" else -4.0, dtype=np.float32)
        cols = rr.Points2D.columns(positions=uv[ok], colors=colors[ok], radii=radii).partition(
            ok.astype(np.int64)
        )
        rec.send_columns(f"cameras/cam{cam}/points/{role}", indexes=idx, columns=cols)
        tpos, tcol, tlen = _trail(uv, ok, colors, trail_frames)
        trail_r = np.full(tpos.shape[0], -1.5, dtype=np.float32)
        cols = rr.Points2D.columns(positions=tpos, colors=tcol, radii=trail_r).partition(tlen)
        rec.send_columns(f"cameras/cam{cam}/points/trail/{role}", indexes=idx, columns=cols)


def _send_series(
    rec: rr.RecordingStream,
    tr: pd.DataFrame,
    kn: pd.DataFrame,
    codes: dict[str, np.ndarray],
    m: Mapping[str, Any],
    amplitude_mm: float | None,
    threshold_mm_s: float,
) -> None:
    t_k = kn["time_s"].to_numpy(dtype=np.float64)
    idx_k = _indexes(t_k, kn["frame"].to_numpy())
    idx_t = _indexes(tr["time_s"].to_numpy(), tr["frame"].to_numpy())
    n_k = len(kn)

    entries = [
        ("series/body_position/s_mm", "body s (mm)", kn["body_s_mm"], "s_mm"),
        ("series/body_height/z_mm", "body z (mm)", kn["body_z_mm"], "z_mm"),
        ("series/body_velocity/raw", "raw derivative", kn["body_vel_raw_mm_s"], "raw"),
        ("series/body_velocity/kalman", "Kalman/RTS", kn["body_vel_kf_mm_s"], "kalman"),
        ("series/claw_velocity/claw_front", "front claw", kn["claw_front_vel_mm_s"], "claw_front"),
        ("series/claw_velocity/claw_rear", "rear claw", kn["claw_rear_vel_mm_s"], "claw_rear"),
    ]
    for path, name, values, color in entries:
        _send_scalars(rec, path, idx_k, values.to_numpy(dtype=np.float64))
        _style(rec, path, name, SERIES_COLORS[color], 2.0 if color == "kalman" else 1.5)
    thr = float(threshold_mm_s)
    for sign, suffix in ((1.0, "pos"), (-1.0, "neg")):
        path = f"series/claw_velocity/threshold_{suffix}"
        _send_scalars(rec, path, idx_k, np.full(n_k, sign * thr))
        _style(
            rec,
            path,
            f"{'+' if sign > 0 else '-'}{thr:g} mm/s threshold",
            SERIES_COLORS["threshold"],
            1.0,
        )
    if amplitude_mm is not None:
        ref = reference_velocity_mm_s(t_k, float(amplitude_mm), float(m["frequency_hz"]))
        _send_scalars(rec, "series/body_velocity/reference", idx_k, ref)
        _style(
            rec,
            "series/body_velocity/reference",
            "A\u03c9|sin \u03c9t|",
            SERIES_COLORS["reference"],
            1.0,
        )
    for role in ROLES:
        path = f"series/residual/{role}"
        _send_scalars(rec, path, idx_t, tr[f"{role}_res_px"].to_numpy(dtype=np.float64))
        _style(rec, path, f"{role} residual (px)", SERIES_COLORS.get(role, BODY_COLOR))

    # claw state timeline: one StateChange row at every change of state
    frames = kn["frame"].to_numpy()
    names = np.array(CLAW_STATES, dtype=object)
    for claw in CLAWS:
        c = codes[claw]
        change = np.r_[True, c[1:] != c[:-1]] if c.size else np.zeros(0, bool)
        path = f"states/{claw}"
        rec.log(
            path,
            rr.StateConfiguration(
                values=list(CLAW_STATES),
                labels=[CLAW_STATE_LABELS[s] for s in CLAW_STATES],
                colors=[CLAW_STATE_COLORS[s] for s in CLAW_STATES],
            ),
            static=True,
        )
        rec.send_columns(
            path,
            indexes=_indexes(t_k[change], frames[change]),
            columns=rr.StateChange.columns(state=names[c[change]].tolist()),
        )


def colour_key(entries: Sequence[tuple[str, tuple[int, int, int]]]) -> str:
    """``"blue stick · orange forward slip"``: the colour key of a view, in words."""
    return " \u00b7 ".join(f"{COLOR_NAMES[rgb]} {label}" for label, rgb in entries)


def series_keys(threshold_mm_s: float = 35.0, reference: bool = True,
                model: bool = True) -> dict[str, str]:
    """The colour key of each multi-line view and of the claw-state timeline (view origin
    -> text), from the same colours and names the series are logged with."""
    vel = [("raw", SERIES_COLORS["raw"]), ("Kalman", SERIES_COLORS["kalman"])]
    if reference:
        vel.append(("A\u03c9|sin \u03c9t|", SERIES_COLORS["reference"]))
    if model:
        vel.append(("model", SERIES_COLORS["model"]))
    return {
        "series/body_velocity": colour_key(vel),
        "series/claw_velocity": colour_key([
            ("front", SERIES_COLORS["claw_front"]), ("rear", SERIES_COLORS["claw_rear"]),
            (f"\u00b1{threshold_mm_s:g} mm/s", SERIES_COLORS["threshold"])]),
        "series/residual": colour_key([
            ("body", SERIES_COLORS["body"]), ("front", SERIES_COLORS["claw_front"]),
            ("rear", SERIES_COLORS["claw_rear"])]),
        "states": colour_key([(CLAW_STATE_LABELS[s].split(" (")[0], CLAW_STATE_COLORS[s])
                              for s in CLAW_STATES]),
    }


def make_blueprint(cam_ids: list[int] | tuple[int, ...] = (), *, threshold_mm_s: float = 35.0,
                   reference: bool = True, model: bool = True) -> rrb.Blueprint:
    """The default layout: 3-D view (plus one 2-D view per camera) beside stacked time series.

    No plot draws a legend box (it would cover the curves, which fill every plot): the
    colour key of each multi-line plot and of the claw-state timeline is its title, e.g.
    ``claw state: blue stick · orange forward slip · purple backward slip · grey unknown``
    (:func:`series_keys`); hovering a line names it. ``reference`` / ``model`` say whether
    those body-velocity series are in the recording."""
    spatial: rrb.Container | rrb.View = rrb.Spatial3DView(
        origin="world", name="3-D tracks (mm), claws coloured by state (key: claw-state timeline)")
    if cam_ids:
        spatial = rrb.Vertical(
            spatial,
            rrb.Horizontal(
                *[
                    rrb.Spatial2DView(origin=f"cameras/cam{c}", name=f"camera {c} (px)")
                    for c in cam_ids
                ]
            ),
            row_shares=[2.0, 1.0],
        )
    key = series_keys(threshold_mm_s, reference, model)
    no_legend = rrb.PlotLegend(visible=False)

    def plot(origin: str, title: str) -> rrb.TimeSeriesView:
        name = f"{title}: {key[origin]}" if origin in key else title
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=no_legend)

    series = rrb.Vertical(
        plot("series/body_position", "body position along path (mm)"),
        plot("series/body_velocity", "body velocity (mm/s)"),
        plot("series/claw_velocity", "claw velocity rel. ground (mm/s)"),
        rrb.StateTimelineView(origin="states", name=f"claw state: {key['states']}"),
        rrb.Tabs(
            plot("series/body_height", "body height z (mm)"),
            plot("series/residual", "residual (px)"),
        ),
        row_shares=[1.0, 1.2, 1.2, 0.8, 1.0],
    )
    return rrb.Blueprint(
        # the plots get the wider column, so that their titles (the colour keys) fit
        rrb.Horizontal(spatial, series, column_shares=[1.0, 1.3]),
        rrb.TimePanel(timeline="time"),
        collapse_panels=False,
    )
