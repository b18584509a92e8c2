"""The one exception type for bad input data.

Readers and the validator raise :class:`DataError` when a file a lab handed over is
malformed; the CLI turns it into a one-line-per-problem report and exit code 2.
"""

from __future__ import annotations

import logging

_log = logging.getLogger("threep_analysis.io")
_warned: set[str] = set()


class DataError(ValueError):
    """Bad input data; message names file, row/column and problem.

    ``problems`` holds one human-readable string per problem (file, location, what was
    expected). When it is not given it is ``[message]``.
    """

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.problems: list[str] = list(problems) if problems else [message]

    def __str__(self) -> str:
        return self.message


def log_warning(text: str) -> None:
    """Write an accepted-with-a-warning problem to the run log (stderr through
    ``logging``), once per process for the same text."""
    text = text.removeprefix("warning: ")
    if text not in _warned:
        _warned.add(text)
        _log.warning("warning: %s", text)
