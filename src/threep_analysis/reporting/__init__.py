"""The HTML report's tables: the paper's numbers beside the pipeline's estimates (and truth).

This subpackage is the only analysis-side code allowed to read virtual-lab truth files; it
does so only to put the truth beside the estimate in the headline table, never to compute
an estimate. See :mod:`.headline` (``python -m threep_analysis.reporting``).
"""

from threep_analysis.reporting.headline import (
    PAPER,
    PaperCheck,
    PaperRow,
    build_headline,
    render_headline_html,
    write_headline,
)

__all__ = ["PAPER", "PaperCheck", "PaperRow", "build_headline", "render_headline_html",
           "write_headline"]
