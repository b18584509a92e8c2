"""Open a trial's ``.rrd`` in the native rerun viewer or serve the web viewer on 127.0.0.1.

Both run the ``rerun`` binary shipped with rerun-sdk as a child process whose environment
has analytics off (see ``_analytics``). The web viewer and its gRPC proxy are bound to
127.0.0.1 only (``--bind 127.0.0.1``), never to all interfaces.

Shutdown: the child runs in its own process group (a new session). :func:`open_trial`
handles SIGINT (Ctrl-C), SIGTERM and SIGHUP alike (:data:`STOP_SIGNALS`): it stops the whole
group with :func:`stop_viewer` (SIGTERM, SIGKILL after :data:`STOP_TIMEOUT_S`), so no
server is left listening. On Linux the child also gets SIGTERM from the kernel when
``threep view`` itself dies without running any handler (SIGKILL): ``PR_SET_PDEATHSIG``.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from urllib.parse import quote

from threep_analysis.viewer._analytics import rerun_env, rerun_executable

HOST = "127.0.0.1"
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # all stop the viewer
STOP_TIMEOUT_S = 10.0  # SIGTERM to the viewer's group, then SIGKILL after this long
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class ViewerError(RuntimeError):
    """The viewer cannot be started (no display, port busy, missing file, ...)."""


def has_display(env: dict[str, str] | None = None) -> bool:
    """True if a native window can be opened (on Linux: DISPLAY or WAYLAND_DISPLAY is set)."""
    e = os.environ if env is None else env
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(e.get("DISPLAY") or e.get("WAYLAND_DISPLAY"))
    return True


def free_port(host: str = HOST) -> int:
    """A currently free TCP port on ``host`` (picked by the OS)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _port_in_use(port: int, host: str = HOST) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) == 0


def web_url(port: int, grpc_port: int, host: str = HOST) -> str:
    """URL of the served web viewer, pointing it at the local gRPC proxy holding the file."""
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{port}/?url={quote(proxy, safe='')}"


def _check_file(rrd_path: str | os.PathLike) -> Path:
    p = Path(rrd_path)
    if not p.is_file():
        raise ViewerError(
            f"{p}: no such recording (write it first, e.g. `threep view --save {p.name} TRIAL`)"
        )
    return p


def start_viewer(
    rrd_path: str | os.PathLike,
    *,
    web: bool = False,
    port: int = 9090,
    grpc_port: int | None = None,
    ready_timeout_s: float = 20.0,
) -> tuple[subprocess.Popen, str | None]:
    """Start the viewer process without waiting for it to end; return ``(process, url)``.

    Native (``web=False``): ``rerun <file>``; raises ViewerError when there is no display.
    Web: ``rerun --serve-web --bind 127.0.0.1 --web-viewer-port <port> --port <grpc_port> <file>``;
    waits until the HTTP port answers, returns the URL. ``grpc_port=None`` picks a free port.
    The process leads its own process group: stop it with :func:`stop_viewer` (not
    ``terminate()``, which would miss anything it started).
    """
    p = _check_file(rrd_path)
    exe = rerun_executable()
    env = rerun_env()
    if not web:
        if not has_display(env):
            raise ViewerError(
                "no display: DISPLAY/WAYLAND_DISPLAY are not set, so the native viewer cannot "
                "open a window; use `threep view --web TRIAL` (serves on 127.0.0.1) or "
                "`--save FILE` and open the file elsewhere"
            )
        proc = _spawn([exe, str(p)], env=env)
        return proc, None
    if _port_in_use(port):
        raise ViewerError(f"port {port} on {HOST} is already in use; pass another --port")
    g = free_port() if grpc_port is None else int(grpc_port)
    cmd = [
        exe,
        "--serve-web",
        "--bind",
        HOST,
        "--web-viewer-port",
        str(port),
        "--port",
        str(g),
        str(p),
    ]
    # stderr goes to a temporary file (a pipe nobody drains would block the server)
    log = tempfile.TemporaryFile()
    proc = _spawn(cmd, env=env, stdout=subprocess.DEVNULL, stderr=log)
    deadline = time.monotonic() + ready_timeout_s
    try:
        while time.monotonic() < deadline:
            if _has_exited(proc):
                stop_viewer(proc)  # reaps it (and anything it left in its group)
                log.seek(0)
                err = log.read().decode(errors="replace")
                raise ViewerError(
                    f"the rerun web viewer exited with code {proc.returncode}: "
                    f"{err.strip()[-800:]}"
                )
            if _port_in_use(port) and _port_in_use(g):
                return proc, web_url(port, g)
            time.sleep(0.1)
    except BaseException:  # Ctrl-C, a stop signal or any error while waiting
        stop_viewer(proc)
        raise
    stop_viewer(proc)
    raise ViewerError(
        f"the rerun web viewer did not answer on {HOST}:{port} within {ready_timeout_s:g} s"
    )


def _die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the kernel SIGTERM the child when this process dies
    (Linux ``prctl(PR_SET_PDEATHSIG)``); None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(None, use_errno=True)  # loaded before the fork
    parent = os.getpid()

    def setup() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)

    return setup


def _spawn(cmd: list[str], **kwargs) -> subprocess.Popen:
    """Start the viewer in its own process group (session), tied to this process's life."""
    return subprocess.Popen(cmd, start_new_session=True, preexec_fn=_die_with_parent(),
                            **kwargs)


def _has_exited(proc: subprocess.Popen, block: bool = False) -> bool:
    """True when the child has exited, without reaping it: while its zombie exists, its
    pid (the id of its process group) cannot be reused, so signalling the group is safe."""
    if proc.returncode is not None:
        return True
    if not hasattr(os, "waitid"):  # no waitid (older macOS): reap
        return proc.wait() is not None if block else proc.poll() is not None
    flags = os.WEXITED | os.WNOWAIT | (0 if block else os.WNOHANG)
    try:
        return os.waitid(os.P_PID, proc.pid, flags) is not None
    except ChildProcessError:  # already reaped elsewhere
        return True


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)  # start_new_session: the child leads its group


def stop_viewer(proc: subprocess.Popen, timeout_s: float = STOP_TIMEOUT_S) -> int:
    """Stop the viewer and every process of its group: SIGTERM, then SIGKILL after
    ``timeout_s``; the child is reaped. Returns its exit code."""
    if proc.returncode is None:
        if not _has_exited(proc):
            _signal_group(proc, signal.SIGTERM)
            deadline = time.monotonic() + timeout_s
            while not _has_exited(proc) and time.monotonic() < deadline:
                time.sleep(0.05)
        _signal_group(proc, signal.SIGKILL)  # what did not stop, and anything left behind
    return proc.wait()


class _StopSignals:
    """While active (main thread only), SIGINT/SIGTERM/SIGHUP raise KeyboardInterrupt
    (once: a second signal while stopping is recorded, not raised)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.stopping = False

    def _handler(self, signum: int, frame) -> None:
        if self.received is None:
            self.received = signum
        if not self.stopping:
            self.stopping = True
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def active(self) -> Iterator[_StopSignals]:
        old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                old[sig] = signal.signal(sig, self._handler)
        try:
            yield self
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)


def open_trial(rrd_path: str | os.PathLike, web: bool = False, port: int = 9090) -> int:
    """Open ``rrd_path`` and block until the viewer (or web server) ends; return its exit code.

    ``web=True`` serves the web viewer on 127.0.0.1:``port`` only and prints its URL.
    Ctrl-C, SIGTERM and SIGHUP stop the viewer and every process it started, then return 0.
    Raises ViewerError with a clear message when there is no display (native) or the port
    is busy (web).
    """
    stops = _StopSignals()
    with stops.active():
        proc = None
        try:
            proc, url = start_viewer(rrd_path, web=web, port=port)
            if url is not None:
                print(
                    f"rerun web viewer for {Path(rrd_path).name}: {url}  (127.0.0.1 only; "
                    "Ctrl-C stops it)",
                    flush=True,
                )
            _has_exited(proc, block=True)
            stops.stopping = True
            return stop_viewer(proc)  # ended by itself: reap it, and any process it left
        except KeyboardInterrupt:
            stops.stopping = True
            if proc is not None:
                stop_viewer(proc)
            name = signal.Signals(stops.received or signal.SIGINT).name
            print(f"stopped the rerun viewer ({name})", file=sys.stderr, flush=True)
            return 0
