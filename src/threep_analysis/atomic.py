"""Atomic, deterministic file output.

Every result file is written to a temporary name in the destination folder and then
renamed over the final name, so a crash never leaves a truncated file under its final
name. JSON is written with sorted keys and a fixed float format so runs are
byte-identical.

A write that fails (disk full, no permission, ...) raises :class:`WriteError` naming the
output; its temporary is removed, so nothing partial is left. A process killed while
writing (SIGKILL, power loss) leaves its hidden temporary, named
``.<stem>.<8 random characters>.tmp<suffix>`` (:data:`TEMP_NAME`); the workflow removes
those at the start of the next run (:func:`clean_temporaries`, called under the results
folder's run lock, see ``threep_analysis.runlock``).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

# The name of a temporary of atomic_path: `.` + the final stem + `.` + the 8 characters
# tempfile.mkstemp draws from [a-z0-9_] + `.tmp` + the final suffix (no dot in it, or none).
TEMP_NAME = re.compile(r"\.(?P<stem>.+)\.[a-z0-9_]{8}\.tmp(?P<suffix>\.[^.]+)?")


EXIT_CANNOT_WRITE = 3
"""Exit code of a command whose output could not be written (a :class:`WriteError`)."""


class WriteError(OSError):
    """An output file could not be written (disk full, read-only, no permission, ...).

    Raised by :func:`atomic_path` after it removed its temporary: nothing partial is left
    under the output's name (an older complete file there is untouched)."""

    def __init__(self, path: str | os.PathLike, cause: OSError, tmp: Path | None = None):
        super().__init__(cause.errno, cause.strerror or str(cause))
        self.path = Path(path)
        self.cause = cause
        self.tmp = tmp

    def __str__(self) -> str:
        c = self.cause
        reason = c.strerror or str(c) or type(c).__name__
        if c.errno in errno.errorcode:
            reason += f" ({errno.errorcode[c.errno]})"
        other = c.filename
        if other is not None and Path(os.fsdecode(other)) not in (self.path, self.tmp):
            reason += f": {os.fsdecode(other)}"  # the failure names another file: say which
        return (f"{self.path}: could not be written: {reason}. Nothing partial was left "
                "under that name (the temporary file was removed); free space or fix the "
                "folder's permissions, then run again")


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary keeps the final suffix (so writers that infer format from the
    extension, like matplotlib, still work). On error the temporary is removed and
    nothing appears under ``path``; an ``OSError`` (while creating the folder or the
    temporary, writing, or renaming) is raised as :class:`WriteError` naming ``path``.
    """
    final = Path(path)
    sfx = final.suffix if suffix is None else suffix
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".tmp{sfx}",
                                   dir=final.parent)
        os.close(fd)
    except OSError as exc:
        raise WriteError(final, exc) from exc
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; use normal permissions
        os.replace(tmp_path, final)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise WriteError(final, exc, tmp_path) from exc
        raise


def clean_temporaries(root: str | os.PathLike) -> list[Path]:
    """Remove the temporaries :func:`atomic_path` leaves when its process is killed.

    Only regular files under ``root`` whose name matches :data:`TEMP_NAME` exactly are
    removed; symlinks (and folders they point to) are not followed. Call it only while no
    other process writes under ``root`` (the workflow holds the run lock). Returns the
    removed paths, sorted."""
    removed = []
    for folder, _dirs, files in os.walk(root):  # os.walk does not follow symlinks
        for name in files:
            p = Path(folder) / name
            if TEMP_NAME.fullmatch(name) and p.is_file() and not p.is_symlink():
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
                    removed.append(p)
    return sorted(removed)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | os.PathLike, text: str) -> None:
    """Atomically write UTF-8 text."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Atomically write bytes."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, np.integer | bool | np.bool_):
        return obj.item() if hasattr(obj, "item") else obj
    if isinstance(obj, float | np.floating):
        x = float(obj)
        if math.isnan(x) or math.isinf(x):
            return None
        return float(f"{x:.10g}")
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dumps_json(obj: Any) -> str:
    """Deterministic JSON text: sorted keys, 10 significant digits, NaN/inf -> null."""
    return json.dumps(_jsonable(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Atomically write deterministic JSON (see :func:`dumps_json`)."""
    write_text(path, dumps_json(obj))


def write_csv(path: str | os.PathLike, df, float_format: str = "%.10g") -> None:
    """Atomically write a pandas DataFrame as CSV with a fixed float format, no index."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format=float_format, lineterminator="\n")


def write_with(path: str | os.PathLike, writer: Callable[[Path], None]) -> None:
    """Atomically write via ``writer(tmp_path)`` (e.g. ``fig.savefig``)."""
    with atomic_path(path) as tmp:
        writer(tmp)
