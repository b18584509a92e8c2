"""Open a trial's ``.rrd`` in the native rerun viewer or serve the web viewer on 127.0.0.1.

Both run the ``rerun`` binary shipped with rerun-sdk as a child process whose environment
has analytics off (see ``_analytics``). The web viewer and its gRPC proxy are bound to
127.0.0.1 only (``--bind 127.0.0.1``), never to all interfaces.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import quote

from threep_analysis.viewer._analytics import rerun_env, rerun_executable

HOST = "127.0.0.1"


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
        proc = subprocess.Popen([exe, str(p)], env=env)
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
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=log)
    deadline = time.monotonic() + ready_timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            log.seek(0)
            err = log.read().decode(errors="replace")
            raise ViewerError(
                f"the rerun web viewer exited with code {proc.returncode}: {err.strip()[-800:]}"
            )
        if _port_in_use(port) and _port_in_use(g):
            return proc, web_url(port, g)
        time.sleep(0.1)
    proc.terminate()
    proc.wait(timeout=10)
    raise ViewerError(
        f"the rerun web viewer did not answer on {HOST}:{port} within {ready_timeout_s:g} s"
    )


def open_trial(rrd_path: str | os.PathLike, web: bool = False, port: int = 9090) -> int:
    """Open ``rrd_path`` and block until the viewer (or web server) ends; return its exit code.

    ``web=True`` serves the web viewer on 127.0.0.1:``port`` only and prints its URL;
    stop it with Ctrl-C. Raises ViewerError with a clear message when there is no display
    (native) or the port is busy (web).
    """
    proc, url = start_viewer(rrd_path, web=web, port=port)
    if url is not None:
        print(
            f"rerun web viewer for {Path(rrd_path).name}: {url}  (127.0.0.1 only; Ctrl-C stops it)",
            flush=True,
        )
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return 0
