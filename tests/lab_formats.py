"""Writers of the files DLTdv5/7/8, Argus and easyWand export, for tests.

Each writer reproduces the published layout of the tool that writes the file (read from
the tools' own source; the function named in each docstring), with this project's code:

- DLTdv5/7 (``DLTdv5.m`` / ``DLTdv7.m``, export case): ``pt<i>_cam<j>_X``, ``pt<i>_X``,
  ``pt<i>_dltres``, ``cam<j>_offset``; every value ``%.6f``, MATLAB prints NaN as ``NaN``,
  the offsets' NaN are written as 0.
- DLTdv8 (``DLTdv8a.mlapp``, export): the same with the point names
  (``<name>_cam<j>_U/_V``, ``<name>_X``, ``<name>_dltres``).
- Argus clicker (``argus-click``, ``save_non_sparse``): pandas ``to_csv(index=False,
  na_rep='NaN')`` of columns sorted by name, ``<track>_cam_<j>_x/_y``, ``<track>_x/_y/_z``,
  the xyzres columns named by the track alone, offsets ``camera_<j>`` (floats).
- Argus Wand: ``-dlt-coefficients.csv`` (``sbaDriver.outputDLT``: 11 rows, one column per
  camera, ``header=False, index=False``) and ``-clicker-profile.txt`` (``sbaDriver.fix``:
  ``camera f 2cx 2cy cx cy AR k1 k2 t1 t2 k3``, space-separated, ``header=False``).
- easyWand (``*_dltCoefs.csv``): 11 rows, one comma-separated column per camera, no
  header, as the DLTdv family reads it; MATLAB ``dlmwrite`` with ``%.10g``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def _matlab_f6(x: float) -> str:
    return "NaN" if np.isnan(x) else f"{x:.6f}"


def _matlab_table(path: Path, header: list[str], data: np.ndarray) -> None:
    lines = [",".join(header)]
    lines += [",".join(_matlab_f6(v) for v in row) for row in data]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_dltdv_export(prefix: Path, xy: dict[str, np.ndarray] | None = None,
                       xyz: dict[str, np.ndarray] | None = None,
                       res: dict[str, np.ndarray] | None = None,
                       offsets: np.ndarray | None = None, version: int = 7) -> None:
    """DLTdv's export of a project: ``<prefix>xypts.csv``, ``xyzpts``, ``xyzres``,
    ``offsets`` (each written when given). ``version`` 5 or 7: points are numbered
    ``pt1, pt2, ...`` in the order given; 8: the given names (``_U``/``_V`` image axes).
    ``xy`` ``{name: (n, n_cams, 2)}``, ``xyz`` ``{name: (n, 3)}``, ``res`` ``{name: (n,)}``,
    ``offsets`` ``(n, n_cams)`` (NaN written as 0, as DLTdv does)."""
    def names(d):
        return [f"pt{i + 1}" for i in range(len(d))] if version in (5, 7) else list(d)
    ax = ("X", "Y") if version in (5, 7) else ("U", "V")
    if xy:
        header, cols = [], []
        for nm, a in zip(names(xy), xy.values(), strict=True):
            for j in range(a.shape[1]):
                for k in range(2):
                    header.append(f"{nm}_cam{j + 1}_{ax[k]}")
                    cols.append(a[:, j, k])
        _matlab_table(Path(f"{prefix}xypts.csv"), header, np.column_stack(cols))
    if xyz:
        header, cols = [], []
        for nm, a in zip(names(xyz), xyz.values(), strict=True):
            for k, axn in enumerate("XYZ"):
                header.append(f"{nm}_{axn}")
                cols.append(a[:, k])
        _matlab_table(Path(f"{prefix}xyzpts.csv"), header, np.column_stack(cols))
    if res:
        _matlab_table(Path(f"{prefix}xyzres.csv"), [f"{nm}_dltres" for nm in names(res)],
                      np.column_stack(list(res.values())))
    if offsets is not None:
        o = np.where(np.isnan(offsets), 0.0, offsets)
        _matlab_table(Path(f"{prefix}offsets.csv"),
                      [f"cam{j + 1}_offset" for j in range(o.shape[1])], o)


def write_argus_export(prefix: Path, xy: dict[str, np.ndarray] | None = None,
                       xyz: dict[str, np.ndarray] | None = None,
                       res: dict[str, np.ndarray] | None = None,
                       offsets: np.ndarray | None = None) -> None:
    """The Argus clicker's dense save: ``<prefix>-xypts.csv``, ``-xyzpts.csv``,
    ``-xyzres.csv``, ``-offsets.csv`` (each written when given), columns sorted by name as
    ``save_non_sparse`` does (``sorted(common.keys())``, ``sorted(track_list_global)``)."""
    Path(prefix).parent.mkdir(parents=True, exist_ok=True)
    if xy:
        common = {}
        for track, a in xy.items():
            for j in range(a.shape[1]):
                common[f"{track}_cam_{j + 1}_x"] = a[:, j, 0]
                common[f"{track}_cam_{j + 1}_y"] = a[:, j, 1]
        cols = sorted(common)
        pd.DataFrame({c: common[c] for c in cols}).to_csv(f"{prefix}-xypts.csv", index=False,
                                                          na_rep="NaN")
    if xyz:
        d = {}
        for track in sorted(xyz):
            for k, axn in enumerate("xyz"):
                d[f"{track}_{axn}"] = xyz[track][:, k]
        pd.DataFrame(d).to_csv(f"{prefix}-xyzpts.csv", index=False, na_rep="NaN")
    if res:
        pd.DataFrame({t: res[t] for t in sorted(res)}).to_csv(f"{prefix}-xyzres.csv",
                                                              index=False, na_rep="NaN")
    if offsets is not None:
        o = np.asarray(offsets, dtype=np.float64)
        pd.DataFrame(o, columns=[f"camera_{u}" for u in range(1, o.shape[1] + 1)]).to_csv(
            f"{prefix}-offsets.csv", index=False, na_rep="NaN")


def write_argus_dlt_coefficients(path: Path, coefs: np.ndarray) -> None:
    """Argus Wand's ``-dlt-coefficients.csv``: ``(11, n_cams)``, no header, no index."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(np.asarray(coefs, dtype=float)).to_csv(path, header=False, index=False)


def write_easywand_coefs(path: Path, coefs: np.ndarray) -> None:
    """easyWand's ``*_dltCoefs.csv``: ``(11, n_cams)`` comma-separated, no header."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    text = "".join(",".join(f"{x:.10g}" for x in row) + "\n" for row in np.asarray(coefs))
    Path(path).write_text(text, encoding="utf-8")


def write_argus_clicker_profile(path: Path, focal_px, cx_px, cy_px, k, aspect=None) -> None:
    """Argus Wand's ``-clicker-profile.txt`` (also what DLTdv8 reads): one row per camera
    ``i f 2cx 2cy cx cy AR k1 k2 t1 t2 k3`` (Argus writes the image size as twice the
    principal point), pandas ``to_csv(header=False, index=False, sep=' ')``. ``k``:
    ``(n_cams, 5)`` = ``k1 k2 t1 t2 k3``."""
    rows = []
    for i in range(len(focal_px)):
        ar = 1.0 if aspect is None else float(aspect[i])
        kk = np.asarray(k[i], dtype=float)
        rows.append([i + 1, float(focal_px[i]), 2 * float(cx_px[i]), 2 * float(cy_px[i]),
                     float(cx_px[i]), float(cy_px[i]), ar, kk[0], kk[1], kk[2], kk[3], kk[4]])
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(path, header=False, index=False, sep=" ")
