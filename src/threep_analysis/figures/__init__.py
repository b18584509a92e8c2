"""The paper's figures as pure functions of tidy tables, one style, and figure checks.

Each ``figN(..., out_stem)`` writes ``out_stem.png`` (300 dpi), ``.pdf`` and ``.csv`` (the
plotted data) deterministically and returns a :class:`FigureResult`; see each module's
docstring for the column contract of its inputs and of the CSV. :mod:`.checks` holds the
file and data checks used by the tests and runnable on pipeline outputs.
"""

from threep_analysis.figures._common import STYLE_PATH, FigureResult, style
from threep_analysis.figures.claws import fig9
from threep_analysis.figures.friction import friction_figure
from threep_analysis.figures.locomotion import fig7, fig8
from threep_analysis.figures.models import fig10
from threep_analysis.figures.transmission import fig4, fig6, fig13

__all__ = ["STYLE_PATH", "FigureResult", "fig4", "fig6", "fig7", "fig8", "fig9", "fig10", "fig13", "friction_figure", "style"]
