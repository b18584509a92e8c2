"""Reading the pipeline's own result tables (CSV) back: the one place that does it.

Trial ids are text: ``NA``, ``nan``, ``None``, ``01``, ``1e3`` or ``TRUE`` are valid ids
(docs/data-format.md, trials.csv) and must come back exactly as written, so the id and
text columns (:data:`TEXT_COLUMNS`) are read as strings with no NA conversion (only an
empty cell is missing). Every other column is read as pandas reads it (numbers, booleans, an
empty cell or ``NaN`` as missing). Raw trials.csv is read by
``threep_analysis.io.validate.read_trials_raw`` instead (bounded, every cell text).
"""

from __future__ import annotations

import os

import pandas as pd

TEXT_COLUMNS = ("trial", "experiment", "setup", "file", "calibration", "notes", "reason")
"""Columns of result tables read as text, exactly as written: the trial id and the other
text cells carried from trials.csv (a note ``NA`` stays ``NA``), and exclusion reasons."""

DEFAULT_NA = ("", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan",
              "1.#IND", "1.#QNAN", "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan",
              "null")
"""The cells pandas reads as missing by default (kept for the columns other than
:data:`TEXT_COLUMNS`)."""


def read_result_csv(path: str | os.PathLike, text: tuple[str, ...] = TEXT_COLUMNS,
                    **kwargs) -> pd.DataFrame:
    """A result CSV with the columns ``text`` (default: the trial id) as strings exactly
    as written (an empty cell is missing), the other columns as pandas reads them.
    ``kwargs`` go to :func:`pandas.read_csv` (not ``dtype``/``na_values``)."""
    header = pd.read_csv(path, nrows=0, **kwargs).columns
    keep = [c for c in header if c in text]
    na = {c: ([""] if c in keep else list(DEFAULT_NA)) for c in header}
    return pd.read_csv(path, dtype={c: str for c in keep}, keep_default_na=False,
                       na_values=na, **kwargs)
