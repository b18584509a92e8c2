"""Shared helpers for io tests: synthetic pinhole rigs and a tiny valid dataset.

Everything here is written with the ``threep_analysis.io`` writers only (never the
virtual lab), so other test modules can build raw-data folders cheaply.
"""

from __future__ import annotations

import numpy as np

from threep_analysis.io.dlt import dlt_from_pinhole


def look_at_coefs(
    position_mm, target_mm=(0.0, 0.0, 0.0), focal_px: float = 2000.0,
    cx_px: float = 512.0, cy_px: float = 512.0,
) -> np.ndarray:
    """DLT coefficients (11,) of a pinhole camera at ``position_mm`` looking at ``target_mm``.

    Image x is the camera's right, image y its up (DLTdv's bottom-left origin); lab z is up.
    """
    pos = np.asarray(position_mm, dtype=float)
    fwd = np.asarray(target_mm, dtype=float) - pos
    fwd /= np.linalg.norm(fwd)
    up0 = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    right = np.cross(fwd, up0)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    r = np.vstack([right, up, fwd])
    t = -r @ pos
    return dlt_from_pinhole(focal_px, cx_px, cy_px, r, t)


def rig_coefs(n_cams: int = 2) -> np.ndarray:
    """(11, n_cams) coefficients of a plausible rig ~150 mm from the origin."""
    positions = [(150.0, -60.0, 80.0), (-40.0, -150.0, 90.0), (20.0, 140.0, 120.0),
                 (-150.0, 30.0, 60.0)]
    return np.column_stack([look_at_coefs(p) for p in positions[:n_cams]])
