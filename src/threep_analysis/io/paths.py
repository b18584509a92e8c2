"""The one resolver for every file opened under a dataset folder.

Every path the readers open below a dataset folder -- ``dataset.yaml``, ``trials.csv``,
the file a trial names, the ``xyzres`` / ``xypts`` siblings of an ``xyzpts`` trial,
calibration files -- goes through :func:`resolve_in`. It refuses empty, absolute
(POSIX or Windows), backslashed and ``..``-escaping paths, and paths that resolve
outside the dataset folder through a symlink at any component. A refused file is never
opened, and the reason never quotes the file's bytes nor the symlink's target (nothing
outside the dataset folder is read or echoed).

:func:`same_file_key` identifies the data behind a path (device and inode), so two trial
names for the same data -- the same path, a symlink inside the folder, a hard link --
are caught (docs/data-format.md, "Files and their contents").
"""

from __future__ import annotations

import os
import re
import stat
from functools import lru_cache
from pathlib import Path

DATASET_FILES = ("dataset.yaml", "trials.csv")
"""The two files every dataset folder has, resolved like any other dataset path."""

_SIBLING_RE = re.compile(r"^(?P<prefix>.*?)(xyzpts|xypts|xyzres)\.csv$", re.IGNORECASE)


class PathCache:
    """Memory of :func:`resolve_in` for one validation: the resolved parent folders and,
    for each resolved file, whether it is a regular file (from the one ``lstat`` made), so
    a trial table of 10^5 rows costs one ``lstat`` per file."""

    def __init__(self) -> None:
        self.dirs: dict[str, str] = {}
        self.is_file: dict[str, bool] = {}


def resolve_in(root: str | os.PathLike, rel: str,
               cache: PathCache | None = None) -> tuple[Path | None, str | None]:
    """Resolve dataset-relative ``rel`` under ``root``: ``(path, None)`` or ``(None, why)``.

    The path returned is fully resolved (symlinks followed) and inside ``root``'s resolved
    folder. Existence is not checked here (callers say "not found" in their own words).
    ``cache``: a :class:`PathCache` kept by a caller that resolves many paths of one
    dataset (string paths, not pathlib, for the same reason: this runs once per file).
    """
    if rel.strip() == "":
        return None, "empty path"
    if "\x00" in rel:
        return None, "path contains a NUL character"
    shown = rel if len(rel) <= 200 else rel[:200] + "..."
    if rel.startswith(("/", "\\")) or rel[1:2] == ":":  # POSIX, UNC/rooted, drive (C:)
        return None, f"absolute path {shown!r}; paths must be relative to the dataset folder"
    if "\\" in rel:
        return None, f"path {shown!r} uses backslashes; use forward slashes"
    root_res = _real_root(os.fspath(root))
    prefix = root_res if root_res.endswith(os.sep) else root_res + os.sep
    joined = prefix + rel
    if ".." in rel:
        lexical = os.path.normpath(joined)
        if lexical != root_res and not lexical.startswith(prefix):
            return None, f"path {shown!r} escapes the dataset folder"
    try:
        resolved = _realpath(joined, cache)
    except (OSError, RuntimeError):  # symlink loop
        return None, f"path {shown!r} is a symlink loop"
    if resolved != root_res and not resolved.startswith(prefix):
        return None, (f"path {shown!r} resolves outside the dataset folder (a symlink); "
                      "copy the file into the dataset folder")
    return Path(resolved), None


def _realpath(path: str, cache: PathCache | None) -> str:
    """``os.path.realpath(path)``; with a cache the parent folder is resolved once and only
    the last component is looked at again (followed fully when it is a symlink)."""
    head, _, tail = path.rpartition(os.sep)
    if cache is None or not head or tail in ("", ".", ".."):
        return os.path.realpath(path, strict=False)
    d = cache.dirs.get(head)
    if d is None:
        d = cache.dirs[head] = os.path.realpath(head, strict=False)
    candidate = d.rstrip(os.sep) + os.sep + tail
    try:
        mode = os.lstat(candidate).st_mode
    except OSError:  # does not exist: realpath would give the same path
        cache.is_file[candidate] = False
        return candidate
    if stat.S_ISLNK(mode):
        return os.path.realpath(candidate, strict=False)
    cache.is_file[candidate] = stat.S_ISREG(mode)
    return candidate


@lru_cache(maxsize=64)
def _real_root(root: str) -> str:
    """The resolved dataset folder (cached: validation resolves thousands of paths)."""
    return os.path.realpath(root)


def dataset_file(root: str | os.PathLike, name: str) -> tuple[Path | None, str | None]:
    """``dataset.yaml`` or ``trials.csv`` of ``root`` through :func:`resolve_in`."""
    return resolve_in(root, name)


def relative_to_root(root: str | os.PathLike, path: Path) -> str:
    """``path`` (already resolved inside ``root``) as a dataset-relative POSIX string."""
    try:
        return path.relative_to(Path(root).resolve()).as_posix()
    except ValueError:
        return path.name


def sibling_rel(rel: str, kind: str) -> str | None:
    """The dataset-relative name of the DLTdv sibling of ``kind`` (``xypts``, ``xyzpts``,
    ``xyzres``) of the trial file ``rel`` (same folder and prefix), or None when ``rel``
    is not a DLTdv file name. Existence is not checked."""
    head, _, name = rel.rpartition("/")
    m = _SIBLING_RE.match(name)
    if not m:
        return None
    return (head + "/" if head else "") + f"{m.group('prefix')}{kind}.csv"


def resolve_sibling(root: str | os.PathLike, rel: str,
                    kind: str) -> tuple[Path | None, str | None, str | None]:
    """``(path, sibling_rel, why)`` of the ``kind`` sibling of trial file ``rel``.

    ``path`` is None when the name has no sibling form, when the sibling is refused
    (``why`` says why) or when it does not exist (``why`` None)."""
    srel = sibling_rel(rel, kind)
    if srel is None:
        return None, None, None
    p, why = resolve_in(root, srel)
    if why:
        return None, srel, why
    if p is None or not p.is_file():
        return None, srel, None
    return p, srel, None


def same_file_key(path: Path) -> tuple[int, int] | None:
    """``(st_dev, st_ino)`` of ``path`` (symlinks followed), None if it cannot be stat-ed."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_dev, st.st_ino
