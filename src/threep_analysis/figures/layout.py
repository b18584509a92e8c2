"""Layout checks of a drawn figure, in display coordinates (pixels of the canvas).

:func:`layout_problems` draws a figure and lists what a reader would call a layout
mistake:

* a legend box over plotted data: any data line segment (lines, error bars, filled bands'
  outlines, reference lines), marker or bar that enters the legend's box
  (:func:`legend_overlaps`);
* data clipped by the axes limits: a data point (in data coordinates) outside the view
  interval (:func:`clipped_data`);
* a panel squashed to a sliver of its axis: the data of an axes (with 0 when the axis
  shows 0, so a flat series drawn from a zero baseline is not "squashed") span less than
  ``MIN_DATA_SPAN_FRACTION`` of its x or y view range (:func:`squashed_panels`; a
  shared axis scaled to another panel's data is the usual cause).

"Data" are the artists an axes holds (``lines``, ``collections``, ``patches``) except
images, legend parts, invisible or empty artists and background shading drawn at
``zorder <= BACKGROUND_ZORDER`` (e.g. alternate drive periods behind a trace). Clipping and squashing use only
artists drawn in data coordinates (reference lines such as ``axvline`` span the axes by
construction and are ignored there, not in the legend check).
:func:`threep_analysis.figures._common.save_figure` records these problems with the text
problems, so :func:`threep_analysis.figures.checks.check_figure_files` reports them from
the PNG alone.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import Collection, LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

LEGEND_INSET_PX: float = 1.0
"""Legend boxes are shrunk by this margin (px at the figure's drawing dpi) before the test,
so a line that only touches the frame does not count."""
MIN_DATA_SPAN_FRACTION: float = 0.25
"""A panel whose data span less than this fraction of its x or y view range is squashed."""
BACKGROUND_ZORDER: float = 0.0
"""Artists at or below this zorder are background (shading), not data."""
CLIP_TOL_FRACTION: float = 1e-6
"""Tolerance (fraction of the view range) of the clipping test."""


def _tag(ax: Axes, i: int) -> str:
    return ax.get_label() or f"axes{i}"


def _segments_display(artist: Any) -> list[np.ndarray]:
    """Polylines (each (n, 2), display px) an artist draws; empty when it draws none."""
    out: list[np.ndarray] = []
    if isinstance(artist, Line2D):
        xy = np.asarray(artist.get_xydata(), float)
        if xy.size and artist.get_linestyle() not in ("None", "", " ", "none"):
            out.append(artist.get_transform().transform(xy))
    elif isinstance(artist, LineCollection | PolyCollection):
        tr = artist.get_transform()
        for p in artist.get_paths():
            v = np.asarray(p.vertices, float)
            if v.size:
                out.append(tr.transform(v))
    elif isinstance(artist, Rectangle):
        out.append(artist.get_transform().transform(np.asarray(artist.get_path().vertices, float)))
    return [s[np.isfinite(s).all(axis=1)] for s in out]


def _points_display(artist: Any) -> tuple[np.ndarray, float]:
    """Marker centres (display px) and marker radius (px) an artist draws."""
    dpi = artist.figure.dpi if artist.figure is not None else 100.0
    if isinstance(artist, Line2D) and artist.get_marker() not in (None, "None", "", " ", "none"):
        xy = np.asarray(artist.get_xydata(), float)
        r = 0.5 * float(artist.get_markersize()) * dpi / 72.0
        return artist.get_transform().transform(xy) if xy.size else np.empty((0, 2)), r
    if isinstance(artist, Collection) and not isinstance(artist, LineCollection | PolyCollection):
        off = np.asarray(artist.get_offsets(), float)
        if off.size:
            sizes = np.asarray(artist.get_sizes(), float)
            r = 0.5 * float(np.sqrt(sizes.max())) * dpi / 72.0 if sizes.size else 0.0
            return artist.get_offset_transform().transform(off), r
    return np.empty((0, 2)), 0.0


def _data_artists(ax: Axes) -> Iterator[Any]:
    for a in [*ax.lines, *ax.collections, *ax.patches]:
        if a.get_zorder() <= BACKGROUND_ZORDER:
            continue
        if a.get_visible() and not (isinstance(a, Patch) and not isinstance(a, Rectangle)):
            yield a


def _segment_hits_box(seg: np.ndarray, box: tuple[float, float, float, float]) -> bool:
    """Whether a polyline (n, 2) enters the box (x0, y0, x1, y1) (Liang-Barsky, vectorised)."""
    x0, y0, x1, y1 = box
    if seg.shape[0] == 0:
        return False
    inside = (seg[:, 0] > x0) & (seg[:, 0] < x1) & (seg[:, 1] > y0) & (seg[:, 1] < y1)
    if inside.any():
        return True
    if seg.shape[0] < 2:
        return False
    p, q = seg[:-1], seg[1:]
    d = q - p
    t0, t1 = np.zeros(len(p)), np.ones(len(p))
    ok = np.ones(len(p), bool)
    for pk, qk in ((-d[:, 0], p[:, 0] - x0), (d[:, 0], x1 - p[:, 0]), (-d[:, 1], p[:, 1] - y0), (d[:, 1], y1 - p[:, 1])):
        par = np.isclose(pk, 0.0)
        ok &= ~(par & (qk < 0))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(par, 0.0, qk / np.where(par, 1.0, pk))
        t0 = np.where(~par & (pk < 0), np.maximum(t0, r), t0)
        t1 = np.where(~par & (pk > 0), np.minimum(t1, r), t1)
    return bool(np.any(ok & (t0 < t1)))


def legend_overlaps(fig: Figure) -> list[str]:
    """Legends whose box a data line, marker or bar enters (call after drawing)."""
    renderer = fig.canvas.get_renderer()
    problems: list[str] = []
    legends = [(ax.get_legend(), [ax]) for ax in fig.axes if ax.get_legend() is not None]
    legends += [(leg, list(fig.axes)) for leg in fig.legends]
    for leg, owners in legends:
        if not leg.get_visible():
            continue
        lb = leg.get_window_extent(renderer)
        box = (lb.x0 + LEGEND_INSET_PX, lb.y0 + LEGEND_INSET_PX, lb.x1 - LEGEND_INSET_PX, lb.y1 - LEGEND_INSET_PX)
        where = "figure legend" if len(owners) > 1 else f"{_tag(owners[0], fig.axes.index(owners[0]))} legend"
        hits: list[str] = []
        for ax in owners:
            for a in _data_artists(ax):
                pts, r = _points_display(a)
                if pts.size:
                    m = ((pts[:, 0] > box[0] - r) & (pts[:, 0] < box[2] + r)
                         & (pts[:, 1] > box[1] - r) & (pts[:, 1] < box[3] + r))
                    if m.any():
                        hits.append(f"{int(m.sum())} marker(s) of {_artist_name(a)}")
                        continue
                if any(_segment_hits_box(s, box) for s in _segments_display(a)):
                    hits.append(_artist_name(a))
        if hits:
            problems.append(f"{where} covers data: {'; '.join(sorted(set(hits)))}")
    return problems


def _artist_name(a: Any) -> str:
    lab = a.get_label() if hasattr(a, "get_label") else ""
    kind = type(a).__name__
    return f"{kind} '{lab}'" if lab and not str(lab).startswith("_") else kind


def _data_xy(a: Any, ax: Axes) -> np.ndarray:
    """Data-coordinate points of an artist drawn in ``ax.transData`` (else empty)."""
    if isinstance(a, Line2D):
        if a.get_transform() != ax.transData:
            return np.empty((0, 2))
        xy = np.asarray(a.get_xydata(), float)
    elif isinstance(a, LineCollection | PolyCollection):
        if a.get_transform() != ax.transData:
            return np.empty((0, 2))
        vs = [np.asarray(p.vertices, float) for p in a.get_paths()]
        xy = np.concatenate(vs) if vs else np.empty((0, 2))
    elif isinstance(a, Collection):
        if a.get_offset_transform() != ax.transData:
            return np.empty((0, 2))
        xy = np.asarray(a.get_offsets(), float)
    elif isinstance(a, Rectangle):
        if a.get_data_transform() != ax.transData:
            return np.empty((0, 2))
        x, y, w, h = a.get_x(), a.get_y(), a.get_width(), a.get_height()
        xy = np.array([[x, y], [x + w, y + h]], float)
    else:
        return np.empty((0, 2))
    xy = xy.reshape(-1, 2) if xy.size else np.empty((0, 2))
    return xy[np.isfinite(xy).all(axis=1)]


def _scaled(v: np.ndarray, scale: str) -> np.ndarray:
    if scale == "log":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log10(np.where(v > 0, v, np.nan))
    return v


def clipped_data(fig: Figure) -> list[str]:
    """Axes whose data (in data coordinates) fall outside the view limits."""
    problems: list[str] = []
    for i, ax in enumerate(fig.axes):
        lims = (sorted(ax.get_xlim()), sorted(ax.get_ylim()))
        for a in _data_artists(ax):
            xy = _data_xy(a, ax)
            if not xy.size:
                continue
            for k, axis in enumerate("xy"):
                lo, hi = lims[k]
                tol = CLIP_TOL_FRACTION * (abs(hi - lo) + 1e-300)
                out = (xy[:, k] < lo - tol) | (xy[:, k] > hi + tol)
                if out.any():
                    v = xy[out, k]
                    problems.append(
                        f"{_tag(ax, i)}: {int(out.sum())} point(s) of {_artist_name(a)} outside the {axis} limits "
                        f"[{lo:.4g}, {hi:.4g}] (e.g. {v[np.argmax(np.abs(v - (lo + hi) / 2))]:.4g})")
    return problems


def squashed_panels(fig: Figure, min_fraction: float = MIN_DATA_SPAN_FRACTION) -> list[str]:
    """Axes whose data span less than ``min_fraction`` of the x or y view range."""
    problems: list[str] = []
    for i, ax in enumerate(fig.axes):
        pts = [_data_xy(a, ax) for a in _data_artists(ax)]
        pts = [p for p in pts if p.size]
        if not pts:
            continue
        xy = np.concatenate(pts)
        for k, (axis, lim, scale) in enumerate((("x", ax.get_xlim(), ax.get_xscale()), ("y", ax.get_ylim(), ax.get_yscale()))):
            v = _scaled(xy[:, k], scale)
            v = v[np.isfinite(v)]
            lo, hi = _scaled(np.sort(np.asarray(lim, float)), scale)
            if v.size < 2 or not np.isfinite(hi - lo) or hi <= lo:
                continue
            if scale != "log" and lo <= 0.0 <= hi:  # a zero baseline in view is part of the data's extent
                v = np.r_[v, 0.0]
            frac = float(np.ptp(v) / (hi - lo))
            if frac < min_fraction:
                problems.append(f"{_tag(ax, i)}: data span {100 * frac:.0f} % of the {axis} range "
                                f"(< {100 * min_fraction:g} %): panel squashed")
    return problems


def layout_problems(fig: Figure, draw: bool = True) -> list[str]:
    """Draw ``fig`` (unless ``draw`` is False: it was just drawn) and return
    legend-over-data, clipped-data and squashed-panel problems."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
        draw = True
    if draw:
        fig.canvas.draw()
    return legend_overlaps(fig) + clipped_data(fig) + squashed_panels(fig)
