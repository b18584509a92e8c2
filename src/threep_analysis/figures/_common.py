"""Shared machinery of the paper figures: style, palette, saving and the figure record.

Every figure function builds a tidy table of exactly what it plots, renders it with the
project style (``threep.mplstyle``, Okabe-Ito palette, constrained layout, Agg canvas, no
pyplot global state) and hands both to :func:`save_figure`, which writes
``<stem>.png`` (300 dpi), ``<stem>.pdf`` and ``<stem>.csv`` atomically and
deterministically (no timestamps, no software strings) and returns a
:class:`FigureResult`. The PNG carries the figure record (axis labels, titles, legend
entries, text problems) as a ``threep:record`` text chunk so that
:func:`threep_analysis.figures.checks.check_figure_files` can check a figure from its
files alone.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from threep_analysis.atomic import atomic_path, write_csv

STYLE_PATH: Path = Path(__file__).with_name("threep.mplstyle")
"""The project matplotlib style file."""

SINGLE_COLUMN_IN: float = 3.4
"""Paper single-column width (inches)."""
DOUBLE_COLUMN_IN: float = 7.0
"""Paper double-column width (inches)."""
PNG_DPI: int = 300
MIN_FONT_PT: float = 7.0
RECORD_KEY: str = "threep:record"
"""PNG text-chunk key holding the JSON figure record."""

OKABE_ITO: dict[str, str] = {
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "green": "#009E73",
    "purple": "#CC79A7",
    "orange": "#E69F00",
    "sky": "#56B4E9",
    "yellow": "#F0E442",
    "black": "#000000",
    "grey": "#999999",
}
"""Colour-blind-safe palette (Okabe & Ito 2008) plus a neutral grey."""

SEQUENCE: list[str] = [OKABE_ITO[k] for k in ("blue", "vermillion", "green", "purple", "orange", "sky", "black")]
"""Colour order for categorical series."""

PNG_METADATA_BASE: dict[str, str | None] = {"Software": None}
PDF_METADATA: dict[str, str | None] = {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None}


@dataclass(frozen=True)
class AxesRecord:
    """What one axes shows: its name (panel tag), title, axis labels and legend entries."""

    name: str
    title: str
    xlabel: str
    ylabel: str
    legend: list[str]


@dataclass
class FigureResult:
    """Paths and text content of a saved figure (used by the checks).

    ``problems`` lists text problems found after drawing (overlapping text, text outside
    the canvas, fonts below 7 pt); an empty list is a clean figure. ``figure`` is the
    rendered :class:`matplotlib.figure.Figure` (kept for in-process checks).
    """

    png: Path
    pdf: Path
    csv: Path
    axes: list[AxesRecord]
    size_in: tuple[float, float]
    problems: list[str]
    data: pd.DataFrame = field(repr=False)
    figure: Figure | None = field(default=None, repr=False, compare=False)
    texts: list[str] = field(default_factory=list)
    """Every visible text of the figure except tick labels (titles, labels, legend entries
    and titles, free text, colour-bar labels): what a caption's symbols are checked against."""

    @property
    def labels(self) -> list[str]:
        """All non-empty axis labels (x and y) of all axes."""
        return [s for a in self.axes for s in (a.xlabel, a.ylabel) if s]

    @property
    def legend_entries(self) -> list[str]:
        """All legend entries of all axes and figure legends."""
        return [s for a in self.axes for s in a.legend]

    def record(self) -> dict[str, Any]:
        """JSON-able record (axes, size, problems) as stored in the PNG."""
        return {
            "axes": [asdict(a) for a in self.axes],
            "size_in": [round(float(v), 4) for v in self.size_in],
            "problems": list(self.problems),
            "texts": list(self.texts),
        }


@contextmanager
def style() -> Iterator[None]:
    """Context in which the project style is active (rcParams restored afterwards)."""
    with matplotlib.rc_context(fname=str(STYLE_PATH)):
        yield


def new_figure(width_in: float, height_in: float, layout: str = "constrained") -> Figure:
    """A figure on an Agg canvas (call inside :func:`style`); ``layout="none"`` disables
    the style's constrained layout."""
    fig = Figure(figsize=(width_in, height_in), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def amplitude_label(amplitude: float) -> str:
    """Human label of a drive amplitude fraction (1 -> 'full', 0.5 -> 'half')."""
    a = float(amplitude)
    if np.isclose(a, 1.0):
        return "full amplitude"
    if np.isclose(a, 0.5):
        return "half amplitude"
    return f"{a:g} x amplitude"


def _texts(fig: Figure) -> list[tuple[str, Any, Any]]:
    """(description, text artist, owner) of every visible non-empty text artist."""
    out: list[tuple[str, Any, Any]] = []

    def add(desc: str, t: Any, owner: Any) -> None:
        if t is not None and t.get_visible() and t.get_text().strip():
            out.append((desc, t, owner))

    for i, ax in enumerate(fig.axes):
        tag = ax.get_label() or f"axes{i}"
        for loc in ("left", "center", "right"):
            add(f"{tag} title", _title_artist(ax, loc), ax)
        add(f"{tag} xlabel", ax.xaxis.label, ax)
        add(f"{tag} ylabel", ax.yaxis.label, ax)
        for axis, name in ((ax.xaxis, "xtick"), (ax.yaxis, "ytick")):
            lo, hi = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks():
                loc = tick.get_loc()
                if loc is None or not (lo - 1e-9 * (abs(lo) + abs(hi) + 1) <= loc <= hi + 1e-9 * (abs(lo) + abs(hi) + 1)):
                    continue
                for lab in (tick.label1, tick.label2):
                    add(f"{tag} {name} '{lab.get_text()}'", lab, ax)
        leg = ax.get_legend()
        if leg is not None:
            for t in leg.get_texts():
                add(f"{tag} legend '{t.get_text()}'", t, leg)
        for t in ax.texts:
            add(f"{tag} text '{t.get_text()}'", t, ax)
    for leg in fig.legends:
        for t in leg.get_texts():
            add(f"figure legend '{t.get_text()}'", t, leg)
    for t in fig.texts:
        add(f"figure text '{t.get_text()}'", t, fig)
    if getattr(fig, "_suptitle", None) is not None:
        add("suptitle", fig._suptitle, fig)
    return out


def _title_artist(ax: Any, loc: str) -> Any:
    return {"left": ax._left_title, "center": ax.title, "right": ax._right_title}[loc]


def text_problems(fig: Figure, min_font_pt: float = MIN_FONT_PT, gap_px: float = 1.0) -> list[str]:
    """Draw ``fig`` and list overlapping text, text outside the canvas and small fonts.

    Text artists checked: titles, axis labels, tick labels inside the view interval,
    legend entries (and each legend's box against text outside it), free text. Boxes closer than ``gap_px`` (at the figure's 100 dpi drawing) count as
    overlapping, so labels that merely touch ("1.000.00") are caught. Returns one message
    per problem (empty list: clean).
    """
    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    items = _texts(fig)
    problems: list[str] = []
    fw, fh = fig.bbox.width, fig.bbox.height
    boxes = []
    for desc, t, _owner in items:
        bb = t.get_window_extent(renderer)
        boxes.append((bb.x0, bb.y0, bb.x1, bb.y1))
        if t.get_fontsize() < min_font_pt - 1e-6:
            problems.append(f"{desc}: font {t.get_fontsize():.1f} pt < {min_font_pt:g} pt")
        if bb.x0 < -0.5 or bb.y0 < -0.5 or bb.x1 > fw + 0.5 or bb.y1 > fh + 0.5:
            problems.append(f"{desc}: text extends outside the figure")
    if boxes:
        b = np.asarray(boxes)
        ox = np.minimum(b[:, None, 2], b[None, :, 2]) - np.maximum(b[:, None, 0], b[None, :, 0])
        oy = np.minimum(b[:, None, 3], b[None, :, 3]) - np.maximum(b[:, None, 1], b[None, :, 1])
        hit = np.triu((ox > -gap_px) & (oy > -gap_px), k=1)
        for i, j in zip(*np.nonzero(hit), strict=True):
            problems.append(f"text overlap: {items[i][0]} / {items[j][0]}")
    # legend boxes against text that is not part of that legend
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    for leg in legends:
        if not leg.get_visible():
            continue
        lb = leg.get_window_extent(renderer)
        for desc, t, owner in items:
            if owner is leg:
                continue
            bb = t.get_window_extent(renderer)
            if (min(lb.x1, bb.x1) - max(lb.x0, bb.x0) > 0.5) and (min(lb.y1, bb.y1) - max(lb.y0, bb.y0) > 0.5):
                problems.append(f"legend box overlaps {desc}")
    return problems


def figure_texts(fig: Figure) -> list[str]:
    """Every visible non-empty text of ``fig`` except tick labels, legend titles included,
    in drawing order (duplicates dropped)."""
    out = [t.get_text() for desc, t, _o in _texts(fig) if "tick '" not in desc]
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    out += [leg.get_title().get_text() for leg in legends if leg.get_title().get_text().strip()]
    return list(dict.fromkeys(out))


def describe(fig: Figure) -> list[AxesRecord]:
    """Records of all axes of ``fig`` (name = axes label, e.g. the panel tag)."""
    recs = []
    for i, ax in enumerate(fig.axes):
        leg = ax.get_legend()
        entries = [t.get_text() for t in leg.get_texts()] if leg is not None else []
        title = " ".join(s for s in (ax.get_title("left"), ax.get_title(), ax.get_title("right")) if s)
        recs.append(AxesRecord(ax.get_label() or f"axes{i}", title, ax.get_xlabel(), ax.get_ylabel(), entries))
    for leg in fig.legends:
        recs.append(AxesRecord("figure-legend", "", "", "", [t.get_text() for t in leg.get_texts()]))
    return recs


def save_figure(fig: Figure, table: pd.DataFrame, out_stem: str | Path) -> FigureResult:
    """Write ``<stem>.png`` (300 dpi), ``<stem>.pdf`` and ``<stem>.csv`` atomically.

    Output is deterministic: no timestamps, software or producer strings in PNG/PDF and a
    fixed float format in the CSV. The returned record is also embedded in the PNG under
    the ``threep:record`` text key.
    """
    stem = Path(out_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    from threep_analysis.figures.layout import layout_problems

    problems = text_problems(fig)  # draws the figure
    problems += layout_problems(fig, draw=False)
    axes = describe(fig)
    size = tuple(float(v) for v in fig.get_size_inches())
    png, pdf, csv = (stem.with_name(stem.name + s) for s in (".png", ".pdf", ".csv"))
    res = FigureResult(png, pdf, csv, axes, size, problems, table, fig, figure_texts(fig))  # type: ignore[arg-type]
    meta = dict(PNG_METADATA_BASE)
    meta[RECORD_KEY] = json.dumps(res.record(), sort_keys=True, ensure_ascii=True)
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=PNG_DPI, metadata=meta)
    with atomic_path(pdf) as tmp:
        fig.savefig(tmp, format="pdf", metadata=PDF_METADATA)
    write_csv(csv, table)
    return res


def require_columns(df: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    """Raise DataError naming ``what`` and the missing columns when any is absent."""
    from threep_analysis.io.errors import DataError

    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise DataError(f"{what}: missing column(s) {', '.join(missing)} (have: {', '.join(map(str, df.columns))})")
    if len(df) == 0:
        raise DataError(f"{what}: table is empty")


def legend_data_first(ax: Any, **kwargs: Any) -> Any:
    """Legend with error-bar (data) entries first, then lines, in creation order."""
    from matplotlib.container import Container

    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(handles)), key=lambda i: (not isinstance(handles[i], Container), i))
    return ax.legend([handles[i] for i in order], [labels[i] for i in order], **kwargs)


def panel_tag(ax: Any, tag: str, title: str = "") -> None:
    """Name an axes ``tag`` (kept in the record) and title it '(tag) title'."""
    ax.set_label(tag)
    ax.set_title(f"({tag}) {title}".strip(), loc="left")


def write_placeholder(stem: str | Path, name: str, why: str,
                      columns: tuple[str, str] = ("figure", "not_drawn")) -> FigureResult:
    """A "not drawn" figure for a figure the data could not support: ``stem.png/.pdf``
    showing ``name: not drawn`` and the reason (wrapped), ``stem.csv`` with ``columns``
    (figure name, reason; one row). Nothing is plotted: a placeholder is never mistaken
    for a result."""
    import textwrap

    with style():
        fig = new_figure(6.0, 2.4, layout="none")
        lines = textwrap.wrap(why, 95)
        text = f"{name}: not drawn\n\n" + "\n".join(lines[:10] + (["..."] if len(lines) > 10 else []))
        fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=7)
        return save_figure(fig, pd.DataFrame([[name, why]], columns=list(columns)), stem)
