"""One workflow run per results folder: an exclusive lock on ``results/<dataset>/``.

Snakemake locks only its own working directory (``--directory``), so two runs from two
working directories writing the same results folder would each delete and rewrite the
other's outputs. The workflow takes this lock in its ``onstart`` handler (after the DAG is
built, before any job runs, so dry runs, ``--lint`` and cluster jobs never take it) and
releases it in ``onsuccess``/``onerror``; a second run stops at once with
:class:`ResultsBusy`, naming the folder and the run that holds it.

The lock is ``fcntl.flock`` on :data:`LOCK_NAME` in the results folder. The kernel drops
it when the holding process ends, however it ends (also ``kill -9``), so a stale lock file
never blocks a later run; its text (pid, host, working directory, start time, command)
only describes the holder for the message. The descriptor is not inherited by job
processes (``O_CLOEXEC``).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

LOCK_NAME = ".threep-run.lock"


class ResultsBusy(RuntimeError):
    """Another run holds the lock on the results folder."""


@dataclass
class RunLock:
    """A held lock; :meth:`release` (or the process's end) frees it."""

    path: Path
    fd: int

    def release(self) -> None:
        """Remove the lock file (if it is still ours) and drop the lock."""
        if self.fd < 0:
            return
        with contextlib.suppress(OSError):
            if os.stat(self.path).st_ino == os.fstat(self.fd).st_ino:
                self.path.unlink()
        os.close(self.fd)
        self.fd = -1


def _holder(path: Path) -> str:
    """The holder's description from the lock file (or a note that it has none)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            text = f.read(4096)
    except OSError:
        text = ""
    info = dict(line.split("=", 1) for line in text.splitlines() if "=" in line)
    if "pid" not in info:
        return "another run (it recorded no details)"
    return (f"another run: pid {info['pid']} on {info.get('host', '?')}, working directory "
            f"{info.get('workdir', '?')}, started {info.get('started', '?')}, command "
            f"{info.get('command', '?')}")


def acquire(results_dir: str | os.PathLike, workdir: str | os.PathLike | None = None,
            command: str | None = None) -> RunLock:
    """Take the lock on ``results_dir`` (created if missing) without waiting.

    Raises :class:`ResultsBusy` when another process holds it. ``workdir`` and
    ``command`` are recorded for the other run's message (default: the current
    directory and ``sys.argv``)."""
    res = Path(results_dir)
    res.mkdir(parents=True, exist_ok=True)
    path = res / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ResultsBusy(
                f"results folder {res} is in use by {_holder(path)}. Two runs writing one "
                "results folder delete each other's outputs: wait until that run ends, or "
                "give this one another folder (--config results_dir=...). The lock is "
                "released when that process ends, also if it is killed.") from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:  # not a file the previous holder unlinked while we opened it
            break
        os.close(fd)
    info = {"pid": os.getpid(), "host": socket.gethostname(),
            "workdir": os.fspath(workdir) if workdir is not None else os.getcwd(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": command if command is not None else " ".join(sys.argv)}
    text = "".join(f"{k}={str(v).replace(chr(10), ' ')}\n" for k, v in info.items())
    os.ftruncate(fd, 0)
    os.pwrite(fd, text.encode("utf-8"), 0)
    return RunLock(path, fd)
