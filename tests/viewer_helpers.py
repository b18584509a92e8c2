"""Synthetic locomotion trial tables for the viewer tests (not the virtual lab).

The tables have exactly the columns of ``tracks/locomotion.parquet`` and
``locomotion/kinematics.parquet`` (docs/contributing.md, "Intermediate tables"), with a
few untracked frames (NaN) and all four claw states, so the tests exercise gaps, empty
rows and the colour map.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

ROLES = ("body", "claw_front", "claw_rear")


def make_synthetic_trial(
    n_frames: int,
    seed: int,
    *,
    trial: str = "loc_free_f050_r1",
    frequency_hz: float = 50.0,
    rate_hz: float | None = None,
    n_cams: int = 2,
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Return ``(tracks, kinematics, meta)`` for one synthetic trial.

    Positions are a body moving forward at ~20 mm/s with a push-pull wobble; claws offset
    fore/aft of the body. ``n_cams`` = 0 omits the 2-D camera columns. About 2 % of frames
    are untracked (NaN position and residual) per role; claw states are drawn at random
    from stick/forward/backward/"" so every state occurs.
    """
    rng = np.random.default_rng(seed)
    rate = 20.0 * frequency_hz if rate_hz is None else rate_hz
    frame = np.arange(n_frames, dtype=np.int64)
    t = frame / rate
    omega = 2 * np.pi * frequency_hz
    s = 20.0 * t + 0.3 * np.sin(omega * t)
    tracks = {"trial": np.full(n_frames, trial), "frame": frame, "time_s": t}
    offsets = {"body": 0.0, "claw_front": 6.0, "claw_rear": -6.0}
    for role in ROLES:
        x = s + offsets[role] + rng.normal(0, 0.02, n_frames)
        y = rng.normal(0, 0.05, n_frames)
        z = 1.0 + 0.05 * np.sin(2 * omega * t) + rng.normal(0, 0.01, n_frames)
        res = np.abs(rng.normal(0.5, 0.3, n_frames))
        lost = rng.random(n_frames) < 0.02
        for arr in (x, y, z, res):
            arr[lost] = np.nan
        tracks[f"{role}_x_mm"] = x
        tracks[f"{role}_y_mm"] = y
        tracks[f"{role}_z_mm"] = z
        tracks[f"{role}_res_px"] = res
        for cam in range(1, n_cams + 1):
            u = 500 + 40 * x + 3 * cam
            v = 400 + 40 * z - 2 * cam
            u[lost] = np.nan
            v[lost] = np.nan
            tracks[f"{role}_cam{cam}_u_px"] = u
            tracks[f"{role}_cam{cam}_v_px"] = v
    tracks_df = pd.DataFrame(tracks)

    vel_raw = np.gradient(s, t) + rng.normal(0, 3.0, n_frames)
    vel_kf = np.gradient(s, t)
    states = np.array(["stick", "forward", "backward", ""], dtype=object)
    kin = pd.DataFrame(
        {
            "trial": np.full(n_frames, trial),
            "frame": frame,
            "time_s": t,
            "body_s_mm": s,
            "body_vel_raw_mm_s": vel_raw,
            "body_vel_kf_mm_s": vel_kf,
            "body_z_mm": tracks_df["body_z_mm"].to_numpy(),
            "claw_front_vel_mm_s": rng.normal(0, 40, n_frames),
            "claw_rear_vel_mm_s": rng.normal(0, 40, n_frames),
            "claw_front_state": states[rng.integers(0, 4, n_frames)],
            "claw_rear_state": states[rng.integers(0, 4, n_frames)],
        }
    )
    meta = {
        "dataset": "synthetic",
        "trial": trial,
        "frequency_hz": frequency_hz,
        "setup": "free",
        "amplitude": 1.0,
    }
    return tracks_df, kin, meta
