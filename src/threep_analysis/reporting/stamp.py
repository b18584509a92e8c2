"""Content stamp of the HTML report's inputs, so the report is rebuilt only when one changed.

``snakemake --report`` re-renders the whole report (several seconds) every time it runs.
The workflow's ``report_inputs`` rule writes one line ``<sha256>  <path>`` per input of
the report (every result it shows, the captions, the stylesheet, the rule files whose
code it lists); the Makefile compares that stamp with the one the current report.html
was built from and skips ``--report`` when they are equal (see the Makefile's
``report-html`` target). Touched-but-identical inputs therefore do not rebuild it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from pathlib import Path

from threep_analysis.atomic import write_text

_CHUNK = 1 << 20


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def stamp_text(paths: Iterable[str | os.PathLike], extra: Iterable[str] = ()) -> str:
    """The stamp: ``extra`` lines (e.g. the config that captions print) and one
    ``<sha256>  <path>`` line per distinct path, sorted, so the order of inputs does not
    matter."""
    lines = sorted(set(extra))
    lines += [f"{file_sha256(p)}  {p}" for p in sorted({str(Path(p)) for p in paths})]
    return "\n".join(lines) + "\n"


def write_stamp(out: str | os.PathLike, paths: Iterable[str | os.PathLike],
                extra: Iterable[str] = ()) -> None:
    """Write the stamp atomically (see :func:`stamp_text`)."""
    write_text(out, stamp_text(paths, extra))
