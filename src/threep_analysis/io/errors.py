"""The one exception type for bad input data.

Readers and the validator raise :class:`DataError` when a file a lab handed over is
malformed; the CLI turns it into a one-line-per-problem report and exit code 2.
"""

from __future__ import annotations

import logging
import re

_log = logging.getLogger("threep_analysis.io")
_warned: set[str] = set()


MAX_MESSAGE_QUOTE_CHARS = 120
"""A quoted value (``'...'`` or ``"..."``) in a problem message longer than this is cut
(:func:`cap_message`): a file path of a real dataset fits, a 400 KB cell does not."""
MAX_MESSAGE_CHARS = 2000
"""A problem's message, location or file name longer than this is cut (:func:`cap_message`)."""
_QUOTED_RUN = re.compile(r"(?<![A-Za-z0-9])(?:'(?:[^'\\\n]|\\.)*'|\"(?:[^\"\\\n]|\\.)*\")"
                         r"(?![A-Za-z0-9])")
"""A quoted value as ``repr`` writes it (not an apostrophe inside a word: ``robot's``)."""


def cap_message(text: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` with every quoted value longer than :data:`MAX_MESSAGE_QUOTE_CHARS` cut
    (``'abc...'... (N characters)``) and the whole cut to ``limit`` characters: the
    one place that bounds what a message echoes of the user's input (every
    :class:`DataError`, ``io._table.Issue`` and validation Problem passes through it)."""
    if len(text) <= MAX_MESSAGE_QUOTE_CHARS:
        return text

    def cut(m: re.Match) -> str:
        q = m.group(0)
        if len(q) <= MAX_MESSAGE_QUOTE_CHARS + 2:
            return q
        return f"{q[:MAX_MESSAGE_QUOTE_CHARS + 1]}...{q[0]} ({len(q) - 2} characters)"

    text = _QUOTED_RUN.sub(cut, text)
    if len(text) > limit:
        text = text[:limit] + f"... ({len(text)} characters)"
    return text


class DataError(ValueError):
    """Bad input data; message names file, row/column and problem (quoted values cut,
    :func:`cap_message`).

    ``problems`` holds one human-readable string per problem (file, location, what was
    expected). When it is not given it is ``[message]``.
    """

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        message = cap_message(message, 5 * MAX_MESSAGE_CHARS)  # a few problems joined
        super().__init__(message)
        self.message = message
        self.problems: list[str] = [cap_message(p) for p in problems] if problems \
            else [message]

    def __str__(self) -> str:
        return self.message


def log_warning(text: str) -> None:
    """Write an accepted-with-a-warning problem to the run log (stderr through
    ``logging``), once per process for the same text."""
    text = text.removeprefix("warning: ")
    if text not in _warned:
        _warned.add(text)
        _log.warning("warning: %s", text)
