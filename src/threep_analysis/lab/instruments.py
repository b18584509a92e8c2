"""Virtual instruments: the two-camera rig (pinhole DLT), pixel noise and tracking
dropouts, the planar bench camera and the force sensor (noise and drift).
"""

from __future__ import annotations

import numpy as np

from threep_analysis.io.dlt import dlt_look_at, project, reconstruct

IMAGE_W_PX = 1280
IMAGE_H_PX = 800


def _look_at(position_mm, target_mm, focal_px: float) -> np.ndarray:
    return dlt_look_at(position_mm, target_mm, focal_px, IMAGE_W_PX / 2, IMAGE_H_PX / 2)


def rig_coefs(rng: np.random.Generator) -> np.ndarray:
    """(11, 2) DLT coefficients: a side camera (looking along +y) and a top camera.

    Both view ~150 mm of track centred at x = 60 mm from ~450 mm away; positions and
    aim are jittered by a few mm so no two datasets share exactly the same rig.
    """
    j = rng.normal(0.0, 3.0, size=(2, 3))
    side = _look_at(np.array([60.0, -450.0, 20.0]) + j[0], (60.0, 0.0, 2.0), 3800.0)
    top = _look_at(np.array([60.0, 15.0, 450.0]) + j[1], (60.0, 0.0, 0.0), 3800.0)
    return np.column_stack([side, top])


def dropouts(rng: np.random.Generator, n_frames: int, rate_per_frame: float,
             mean_frames: float) -> np.ndarray:
    """Boolean mask (n_frames,) of short tracking dropouts (NaN runs)."""
    mask = np.zeros(n_frames, dtype=bool)
    n_runs = rng.poisson(rate_per_frame * n_frames)
    starts = rng.integers(0, max(n_frames, 1), n_runs)
    lens = 1 + rng.poisson(max(mean_frames - 1.0, 0.0), n_runs)
    for s, ln in zip(starts, lens, strict=True):  # per run, not per frame
        mask[s:s + ln] = True
    return mask


def observe(rng: np.random.Generator, coefs: np.ndarray, xyz_mm: np.ndarray,
            noise_px: float, rate_per_frame: float, mean_frames: float) -> np.ndarray:
    """Noisy DLTdv image points (n_frames, n_cams, 2) px of lab points (n_frames, 3) mm.

    Gaussian pixel noise, per-camera dropout runs, and NaN outside the image.
    """
    uv = project(coefs, xyz_mm)
    uv = uv + rng.normal(0.0, noise_px, size=uv.shape)
    n, n_cams, _ = uv.shape
    for cam in range(n_cams):
        m = dropouts(rng, n, rate_per_frame, mean_frames)
        uv[m, cam, :] = np.nan
    outside = ((uv[..., 0] < 0) | (uv[..., 0] > IMAGE_W_PX) | (uv[..., 1] < 0)
               | (uv[..., 1] > IMAGE_H_PX))
    uv[outside] = np.nan
    return uv


def to_xyz(coefs: np.ndarray, uv_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What a lab exports as xyzpts/xyzres: DLT reconstruction of the tracked points."""
    return reconstruct(coefs, uv_px)


def force_trace(rng: np.random.Generator, true_mN: np.ndarray, noise_sd_mN: float,
                drift_mN: float, rating_mN: float = 500.0) -> np.ndarray:
    """Sensor reading: true force + white noise + slow drift (linear + wander), clipped
    to the sensor rating."""
    n = true_mN.shape[0]
    s = np.linspace(0.0, 1.0, n)
    wander = np.cumsum(rng.normal(0.0, 1.0, n))
    wander = (wander - wander.mean()) / max(np.abs(wander).max(), 1e-9)
    drift = drift_mN * (rng.uniform(-1, 1) * s + 0.3 * wander)
    return np.clip(true_mN + drift + rng.normal(0.0, noise_sd_mN, n), -rating_mN, rating_mN)
