"""Shared helpers for io tests: synthetic pinhole rigs and a tiny valid dataset.

Everything here is written with the ``threep_analysis.io`` writers only (never the
virtual lab), so other test modules can build raw-data folders cheaply.
"""

from __future__ import annotations

import numpy as np

from threep_analysis.io.dlt import dlt_look_at


def look_at_coefs(
    position_mm, target_mm=(0.0, 0.0, 0.0), focal_px: float = 2000.0,
    cx_px: float = 512.0, cy_px: float = 512.0,
) -> np.ndarray:
    """DLT coefficients (11,) of a pinhole camera at ``position_mm`` looking at ``target_mm``.

    Image x is the camera's right, image y its up (DLTdv's bottom-left origin); lab z is up.
    """
    return dlt_look_at(position_mm, target_mm, focal_px, cx_px, cy_px)


def rig_coefs(n_cams: int = 2) -> np.ndarray:
    """(11, n_cams) coefficients of a plausible rig ~150 mm from the origin."""
    positions = [(150.0, -60.0, 80.0), (-40.0, -150.0, 90.0), (20.0, 140.0, 120.0),
                 (-150.0, 30.0, 60.0)]
    return np.column_stack([look_at_coefs(p) for p in positions[:n_cams]])


# --- a tiny valid dataset ------------------------------------------------------------------

LOCO_ROLES = ("body", "claw_front", "claw_rear")
BENCH_ROLES = ("input", "output")


def _names(roles, style: str) -> list[str]:
    return [f"pt{i + 1}" for i in range(len(roles))] if style == "numbered" else list(roles)


def good_meta(style: str = "numbered") -> dict:
    """The dataset.yaml content of :func:`make_good_dataset`."""
    loc = dict(zip(LOCO_ROLES, _names(LOCO_ROLES, style), strict=True))
    bench = dict(zip(BENCH_ROLES, _names(BENCH_ROLES, style), strict=True))
    return {
        "format_version": 1,
        "name": "io-test",
        "units": {"length": "mm", "time": "s", "force": "mN", "mass": "mg"},
        "robot": {"mass_mg": 500.0, "body_length_mm": 18.0, "link_length_mm": 5.0,
                  "alpha0_deg": 10.0, "input_amplitude_um": 250.0},
        "instruments": {
            "cameras": {"count": 2, "calibration": "calibration/rigDLTcoefs.csv",
                        "image_origin": "bottom_left", "image_height_px": [1024, 1024]},
            "bench_camera": {"mm_per_px": 0.005},
            "force_sensor": {"rating_mN": 500.0},
            "stage": {"speed_mm_s": 2.3},
        },
        "points": {"locomotion": loc, "stopping": {"body": loc["body"]},
                   "transmission_bench": bench},
        "coordinates": {"x": "fore-aft, forward positive", "y": "lateral",
                        "z": "vertical, up positive"},
    }


def _loco_xyz(n: int, rate_hz: float, f_hz: float, speed_mm_s: float, rng) -> dict:
    t = np.arange(n) / rate_hz
    ph = 2 * np.pi * f_hz * t
    body = np.column_stack([speed_mm_s * t - 5.0, 0.2 * np.sin(ph), 2.0 + 0.05 * np.sin(2 * ph)])
    front = body + np.column_stack([6.0 + 0.25 * np.sin(ph), np.zeros(n), -2.0 * np.ones(n)])
    rear = body + np.column_stack([-6.0 + 0.25 * np.sin(ph + 1.0), np.zeros(n), -2.0 * np.ones(n)])
    return {"body": body, "claw_front": front, "claw_rear": rear}


def make_good_dataset(root, *, two_d: bool = True, style: str = "numbered"):
    """Write a tiny valid dataset under ``root`` and return its path.

    Trials: ``loc_tunnel_f030`` (locomotion, 2 pinhole cameras, xypts if ``two_d`` else
    xyzpts), ``loc_free_f050`` (locomotion, xyzpts + xyzres), ``stop_tunnel_1`` (stopping,
    xyzpts), ``bench_f010`` (transmission_bench, single-camera xypts), ``drag_1``
    (claw_drag force trace with stage_mm), ``pull_f080`` (claw_self_pull force trace).
    ``style`` selects DLTdv numbered (pt1, pt2, ...) or named (body, ...) headers.
    Uses only the threep_analysis.io writers.
    """
    from pathlib import Path

    import pandas as pd

    from threep_analysis.io.dataset import write_dataset_yaml, write_trials_csv
    from threep_analysis.io.dlt import project, reconstruct, write_coefs
    from threep_analysis.io.dltdv import write_xypts, write_xyzpts, write_xyzres
    from threep_analysis.io.forces import write_force

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(12345)
    coefs = rig_coefs(2)
    write_coefs(root / "calibration" / "rigDLTcoefs.csv", coefs)
    write_dataset_yaml(root / "dataset.yaml", good_meta(style))
    loc_names = _names(LOCO_ROLES, style)
    rows = []

    # locomotion, tunnel, 30 Hz, 600 fps, 2-D (or 3-D) tracks
    xyz = _loco_xyz(60, 600.0, 30.0, 12.0, rng)
    if two_d:
        pts2 = {}
        for role, nm in zip(LOCO_ROLES, loc_names, strict=True):
            uv = project(coefs, xyz[role]) + rng.normal(0.0, 0.2, size=(60, 2, 2))
            uv[20:24, 1, :] = np.nan  # tracking gap in camera 2
            pts2[nm] = uv
        write_xypts(root / "tracks" / "loc_tunnel_f030xypts.csv", pts2, style=style)
        rows.append(("loc_tunnel_f030", "locomotion", "tunnel", 30.0, 1.0, 600.0,
                     "tracks/loc_tunnel_f030xypts.csv"))
    else:
        write_xyzpts(root / "tracks" / "loc_tunnel_f030xyzpts.csv",
                     {nm: xyz[r] for r, nm in zip(LOCO_ROLES, loc_names, strict=True)},
                     style=style)
        rows.append(("loc_tunnel_f030", "locomotion", "tunnel", 30.0, 1.0, 600.0,
                     "tracks/loc_tunnel_f030xyzpts.csv"))

    # locomotion, free, 50 Hz, 1000 fps, 3-D with residuals (as DLTdv exports them)
    xyz = _loco_xyz(80, 1000.0, 50.0, 20.0, rng)
    p3, r3 = {}, {}
    for role, nm in zip(LOCO_ROLES, loc_names, strict=True):
        uv = project(coefs, xyz[role]) + rng.normal(0.0, 0.3, size=(80, 2, 2))
        uv[50:53] = np.nan
        p3[nm], r3[nm] = reconstruct(coefs, uv)
    write_xyzpts(root / "tracks" / "loc_free_f050xyzpts.csv", p3, style=style)
    write_xyzres(root / "tracks" / "loc_free_f050xyzres.csv", r3)
    rows.append(("loc_free_f050", "locomotion", "free", 50.0, 1.0, 1000.0,
                 "tracks/loc_free_f050xyzpts.csv"))

    # stopping: passive slide to rest, 500 fps
    n = 100
    t = np.arange(n) / 500.0
    v0, a = 30.0, 3200.0  # mm/s, mm/s^2 (mu ~ 0.33)
    t_stop = v0 / a
    s = np.where(t < t_stop, v0 * t - 0.5 * a * t**2, 0.5 * v0 * t_stop)
    body = np.column_stack([s, np.zeros(n), np.full(n, 2.0)])
    write_xyzpts(root / "tracks" / "stop_tunnel_1xyzpts.csv", {loc_names[0]: body}, style=style)
    rows.append(("stop_tunnel_1", "stopping", "tunnel", np.nan, np.nan, 500.0,
                 "tracks/stop_tunnel_1xyzpts.csv"))

    # transmission bench: single camera, 10 Hz, 1000 fps
    n = 200
    t = np.arange(n) / 1000.0
    inp = np.zeros((n, 1, 2))
    out = np.zeros((n, 1, 2))
    inp[:, 0, 0] = 400.0 + 50.0 * np.sin(2 * np.pi * 10.0 * t)
    inp[:, 0, 1] = 300.0
    out[:, 0, 0] = 500.0
    out[:, 0, 1] = 450.0 + 80.0 * np.abs(np.sin(2 * np.pi * 10.0 * t))
    write_xypts(root / "bench" / "bench_f010xypts.csv",
                dict(zip(_names(BENCH_ROLES, style), [inp, out], strict=True)), style=style)
    rows.append(("bench_f010", "transmission_bench", "bench", 10.0, 1.0, 1000.0,
                 "bench/bench_f010xypts.csv"))

    # claw drag on the stage: 1 kHz, 0.5 s
    n = 500
    t = np.arange(n) / 1000.0
    stage = 2.3 * t
    force = 21.0 * (np.mod(t, 0.1) / 0.1) + rng.normal(0.0, 0.2, n)
    write_force(root / "force" / "drag_1.csv", t, force, stage)
    rows.append(("drag_1", "claw_drag", "stage", np.nan, np.nan, 1000.0, "force/drag_1.csv"))

    # self-pull at 80 Hz: 2 kHz, 0.2 s
    n = 400
    t = np.arange(n) / 2000.0
    force = 40.0 * np.clip(np.sin(2 * np.pi * 80.0 * t), 0, None) + rng.normal(0.0, 0.3, n)
    write_force(root / "force" / "pull_f080.csv", t, force)
    rows.append(("pull_f080", "claw_self_pull", "stage", 80.0, 1.0, 2000.0,
                 "force/pull_f080.csv"))

    trials = pd.DataFrame(rows, columns=["trial", "experiment", "setup", "frequency_hz",
                                         "amplitude", "rate_hz", "file"])
    trials["notes"] = ""
    write_trials_csv(root / "trials.csv", trials)
    return root


# --- spreadsheet re-saves ------------------------------------------------------------------

def spreadsheet_export(text: str, sep: str = ";", decimal_comma: bool = True,
                       line_end: str = "\r\n") -> str:
    """``text`` (a plain comma-separated CSV) as Excel/LibreOffice re-save it: cells
    joined by ``sep``, numbers with a decimal comma if ``decimal_comma`` (text cells such
    as file paths unchanged), ``line_end`` line ends. Encode the result as the program
    would (UTF-8, UTF-8 with BOM, UTF-16 with BOM)."""
    import re

    number = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
    out = []
    for line in text.splitlines():
        cells = line.split(",")
        if decimal_comma:
            cells = [c.replace(".", ",") if number.fullmatch(c.strip()) else c for c in cells]
        out.append(sep.join(cells))
    return line_end.join(out) + line_end


SPREADSHEET_ENCODINGS = {
    "utf-8": lambda s: s.encode("utf-8"),
    "utf-8-bom": lambda s: b"\xef\xbb\xbf" + s.encode("utf-8"),
    "utf-16-le-bom": lambda s: b"\xff\xfe" + s.encode("utf-16-le"),
    "utf-16-be-bom": lambda s: b"\xfe\xff" + s.encode("utf-16-be"),
}
"""How a spreadsheet program writes the text of :func:`spreadsheet_export`."""
