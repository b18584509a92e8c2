"""Bench tracks may be 3-D tracks in mm (issue 22, item 9): a lab that tracks the bench
with its calibrated cameras exports an xyzpts file in its own frame; the transmission
stage takes each point's principal direction of motion, so the effective link length is
that of the single-camera pixel track whatever the frame's orientation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reliability_helpers as H
from workflow_helpers import generate_quick

from threep_analysis.io.dltdv import write_xyzpts
from threep_analysis.io.validate import errors_of, validate_dataset


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


def test_a_3d_bench_track_in_mm_gives_the_pixel_tracks_effective_length(tmp_path: Path):
    raw = generate_quick(tmp_path, "b3", 7)
    H.keep_trials(raw, lambda df: df["experiment"] == "transmission_bench")
    px = H.run_stages(raw, tmp_path / "px", n_boot=50)
    assert px.failed is None, px.stderr
    ratio_px = px.summary["quantities"]["transmission.effective_length_ratio"]["value"]

    t = H.read_trials(raw)
    xy_file = raw / t.loc[0, "file"]
    d = H.read_table(xy_file)
    scale = 0.005  # instruments.bench_camera.mm_per_px of the quick dataset
    rot, origin = _rotation(3), np.array([120.0, -40.0, 35.0])
    pts = {}
    for k in (1, 2):
        xy_mm = d[[f"pt{k}_cam1_X", f"pt{k}_cam1_Y"]].to_numpy(float) * scale
        xyz = np.column_stack([xy_mm, np.zeros(len(d))])
        pts[f"pt{k}"] = xyz @ rot.T + origin  # the lab's own frame
    xyz_file = xy_file.with_name(xy_file.name.replace("xypts", "xyzpts"))
    write_xyzpts(xyz_file, pts)
    xy_file.unlink()
    t.loc[0, "file"] = str(xyz_file.relative_to(raw))
    H.write_trials(raw, t)
    H.edit_meta(raw, lambda m: m["instruments"].pop("bench_camera"))  # not needed in mm
    assert errors_of(validate_dataset(raw)) == []
    mm = H.run_stages(raw, tmp_path / "mm", n_boot=50)
    assert mm.failed is None, mm.stderr
    ratio_mm = mm.summary["quantities"]["transmission.effective_length_ratio"]["value"]
    assert ratio_mm == pytest.approx(ratio_px, rel=1e-4), (ratio_mm, ratio_px)
