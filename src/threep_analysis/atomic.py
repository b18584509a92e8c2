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

Only a regular file (or nothing) is replaced. A device, FIFO, socket or folder at the
output's name is refused with a :class:`WriteError` saying what it is, before anything
is written; a symlink is written through: its final target (a regular file, or a missing
name in an existing folder) is replaced atomically by a temporary in the target's own
folder, so the link keeps pointing at the new content (a link to a non-regular file is
refused like that file, and a link whose target's folder is missing is refused).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import stat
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

    def __init__(self, path: str | os.PathLike, cause: OSError, tmp: Path | None = None,
                 refused: str | None = None):
        super().__init__(cause.errno, cause.strerror or str(cause))
        self.path = Path(path)
        self.cause = cause
        self.tmp = tmp
        self.refused = refused
        """Why the output's name was not written at all (e.g. ``is a FIFO``), or None."""

    def __str__(self) -> str:
        if self.refused is not None:
            return (f"{self.path}: {self.refused}; not replaced, nothing was written. Give "
                    "the name of a regular file (or a new name) as the output")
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

    Only a regular file is replaced: a folder, device, FIFO or socket at ``path`` is
    refused before anything is written (:class:`WriteError` with ``refused`` saying what
    it is); a symlink is written through (its target is replaced, from a temporary in the
    target's folder; see the module docstring).
    """
    named = Path(path)
    final = _target(named)
    sfx = named.suffix if suffix is None else suffix
    try:
        if final == named:
            final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".tmp{sfx}",
                                   dir=final.parent)
        os.close(fd)
    except OSError as exc:
        if final != named and isinstance(exc, FileNotFoundError):
            why = f"is a symlink to {final}, whose folder does not exist"
            raise WriteError(named, OSError(exc.errno, why), refused=why) from exc
        raise WriteError(named, exc) from exc
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; use normal permissions
        if _target(named) != final:  # the name changed while writing (a new symlink)
            why = "changed while it was written (now a symlink elsewhere)"
            raise WriteError(named, OSError(errno.EEXIST, why), refused=why)
        os.replace(tmp_path, final)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise WriteError(named, exc, tmp_path) from exc
        raise


_KINDS = ((stat.S_ISDIR, "a folder", errno.EISDIR), (stat.S_ISFIFO, "a FIFO", errno.EEXIST),
          (stat.S_ISSOCK, "a socket", errno.EEXIST),
          (stat.S_ISCHR, "a character device", errno.EEXIST),
          (stat.S_ISBLK, "a block device", errno.EEXIST))


def _target(named: Path) -> Path:
    """The file :func:`atomic_path` replaces for the output name ``named``: ``named``
    itself (a regular file or nothing there), or the final target of a symlink there.
    Raises :class:`WriteError` (``refused``) for anything else at that name."""
    final = named
    try:
        st = os.lstat(named)
    except FileNotFoundError:
        return named
    except OSError as exc:
        raise WriteError(named, exc) from exc
    what = "is"
    if stat.S_ISLNK(st.st_mode):
        final = Path(os.path.realpath(named))
        what = f"is a symlink to {final}, which is"
        try:
            st = os.stat(final)
        except FileNotFoundError:
            return final  # a dangling link: its target is created (its folder must exist)
        except OSError as exc:
            raise WriteError(named, exc) from exc
    if stat.S_ISREG(st.st_mode):
        return final
    kind, code = next(((k, c) for test, k, c in _KINDS if test(st.st_mode)),
                      ("an unknown kind of file", errno.EEXIST))
    why = f"{what} {kind}, not a regular file"
    raise WriteError(named, OSError(code, f"{why}; not replaced"), refused=why)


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
