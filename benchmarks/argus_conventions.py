"""How far Argus' own 3-D can be from the DLT least-squares 3-D, on a synthetic rig.

Two GoPro-class cameras (focal 900 px, principal point (959.5, 539.5) as in Argus'
``GoPro Hero4 Black`` 1080p-wide profile, k1 = -0.25, k2 = 0.06) 4.8 m from a 4 m wide box
of points (mm) that fills the images. Measures:

1. the 3-D difference between the least-squares DLT reconstruction and the system Argus'
   clicker builds (``argus_gui/tools.py``, ``uv_to_xyz``: each camera's v row overwritten
   by the next camera's u row; re-implemented in ``tests/test_io_argus.py``) for image
   noise of 0.25, 0.5 and 1 px;
2. the pixel error of undistorting with a fixed number of fixed-point steps (3: DLTdv8's
   ``undistort_Tform``; 5: OpenCV's default for ``cv2.undistortPoints``, which Argus calls)
   against the converged inverse, over the image, and the 3-D error it causes.

Usage::

    python benchmarks/argus_conventions.py

Deterministic (seeded); prints one line per measurement.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_io_argus import _argus_clicker_system  # noqa: E402

from threep_analysis.io.dlt import dlt_look_at, project, reconstruct  # noqa: E402
from threep_analysis.io.profile import CameraProfile, distort_px, undistort_px  # noqa: E402

F, CX, CY = 900.0, 959.5, 539.5


def fixed_point(profile: CameraProfile, uv: np.ndarray, n_iter: int) -> np.ndarray:
    """The undistortion of DLTdv8 (``undistort_Tform``) and OpenCV: ``x <- (x_d - tangential
    (x)) / radial(x)``, ``n_iter`` times, from ``x = x_d``."""
    f, cx, cy = profile.focal_px[None, :], profile.cx_px[None, :], profile.cy_px[None, :]
    k1, k2, t1, t2, k3 = (profile.k[None, :, i] for i in range(5))
    xd, yd = (uv[..., 0] - cx) / f, (uv[..., 1] - cy) / f
    x, y = xd.copy(), yd.copy()
    for _ in range(n_iter):
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
        tx = 2 * t1 * x * y + t2 * (r2 + 2 * x * x)
        ty = t1 * (r2 + 2 * y * y) + 2 * t2 * x * y
        x, y = (xd - tx) / rad, (yd - ty) / rad
    return np.stack([x * f + cx, y * f + cy], axis=-1)


def main() -> int:
    rng = np.random.default_rng(2026)
    coefs = np.column_stack([dlt_look_at((4800.0, -1500.0, 800.0), (0, 0, 0), F, CX, CY),
                             dlt_look_at((-1200.0, -4800.0, 900.0), (0, 0, 0), F, CX, CY)])
    xyz = rng.uniform(-2000.0, 2000.0, (2000, 3))
    uv = project(coefs, xyz)
    for sigma in (0.25, 0.5, 1.0):
        noisy = uv + rng.normal(0.0, sigma, uv.shape)
        lsq, _ = reconstruct(coefs, noisy)
        arg = np.array([_argus_clicker_system(coefs, noisy[i]) for i in range(len(noisy))])
        d = np.linalg.norm(arg - lsq, axis=1)
        e_l = np.linalg.norm(lsq - xyz, axis=1)
        e_a = np.linalg.norm(arg - xyz, axis=1)
        print(f"noise {sigma:.2f} px: |Argus - lsq| median {np.median(d):.2f} mm, max "
              f"{d.max():.1f} mm; error vs truth median lsq {np.median(e_l):.2f} mm, "
              f"Argus {np.median(e_a):.2f} mm")
    for k1, k2 in ((-0.25, 0.06),):
        prof = CameraProfile(np.full(2, F), np.full(2, 2 * CX), np.full(2, 2 * CY),
                             np.full(2, CX), np.full(2, CY),
                             np.tile([k1, k2, 0.0, 0.0, 0.0], (2, 1)))
        g = np.linspace(0.0, 1.0, 97)
        uu, vv = np.meshgrid(g * 2 * CX, g * 2 * CY)
        grid = np.repeat(np.column_stack([uu.ravel(), vv.ravel()])[:, None, :], 2, axis=1)
        exact, n_bad = undistort_px(prof, grid)
        for n_iter in (3, 5):
            err = np.linalg.norm(fixed_point(prof, grid, n_iter) - exact, axis=2)
            print(f"k1 {k1:g} k2 {k2:g}: {n_iter} fixed-point steps vs converged: max "
                  f"{np.nanmax(err):.3g} px, median {np.nanmedian(err):.3g} px over the "
                  f"image ({n_bad} grid points not invertible)")
        seen = distort_px(prof, uv)
        ok = ((seen >= 0) & (seen <= [2 * CX, 2 * CY])).all(axis=(1, 2))
        good, _ = reconstruct(coefs, undistort_px(prof, seen)[0])
        for n_iter in (3, 5):
            approx, _ = reconstruct(coefs, fixed_point(prof, seen, n_iter))
            d = np.linalg.norm(approx - good, axis=1)[ok]
            print(f"k1 {k1:g} k2 {k2:g}: 3-D error of {n_iter}-step undistortion at 4.8 m: "
                  f"median {np.median(d):.3g} mm, max {d.max():.3g} mm ({ok.sum()} points in "
                  "both images)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
