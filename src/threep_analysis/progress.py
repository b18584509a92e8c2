"""Progress of long command-line work: a tqdm bar on a terminal, plain lines otherwise.

Library loops that take minutes (:func:`threep_analysis.lab.generate.generate_dataset`,
:func:`threep_analysis.gap.benchmark.run_benchmark`) accept an optional ``progress``
callback with the signature of :data:`ProgressCallback`: ``progress(done, total, label)``
after each unit of work. They compute exactly the same with or without it.

:class:`Progress` is the callback the ``threep`` command passes. On a terminal it draws a
tqdm bar on stderr; when stderr is not a terminal (a log file, a pipe, CI) it writes one
plain line when work starts, then one every :data:`PLAIN_INTERVAL_S` seconds (also while
one long unit runs: a background heartbeat repeats the state), and one when the last
unit is done, e.g.::

    threep lab generate: 40/264 steps (15 %), 12 s elapsed, about 67 s left (loc_free_a100_f200_r1)
"""

from __future__ import annotations

import shutil
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TextIO

ProgressCallback = Callable[[int, int, str], None]
"""``progress(done, total, label)``: ``done`` of ``total`` units finished, the last one
named ``label``."""

PLAIN_INTERVAL_S: float = 10.0
"""Seconds between two plain progress lines when stderr is not a terminal."""


class Progress:
    """A :data:`ProgressCallback` that reports on ``stream`` (default stderr).

    ``desc`` starts every line (e.g. ``"threep lab generate"``), ``unit`` names what is
    counted. ``tty`` overrides the terminal detection; ``clock`` (seconds) is injectable
    for tests, ``heartbeat=False`` turns off the background line of the plain mode. Use as
    a context manager or call :meth:`close` at the end.
    """

    def __init__(self, desc: str, unit: str = "steps", *, stream: TextIO | None = None,
                 tty: bool | None = None, interval_s: float = PLAIN_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic, heartbeat: bool = True) -> None:
        self.desc = desc
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty and isatty())
        self.tty = tty
        self.interval_s = float(interval_s)
        self.clock = clock
        self._t0 = clock()
        self._last_line: float | None = None
        self._bar: Any = None
        self.done = 0
        self.total = 0
        self._label = ""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if heartbeat and not self.tty:
            self._thread = threading.Thread(target=self._beat, name="progress", daemon=True)
            self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.interval_s / 4):
            with self._lock:
                now = self.clock()
                if (self.total and self._last_line is not None and self.done < self.total
                        and now - self._last_line >= self.interval_s):
                    self._line(now, self._label)

    def __call__(self, done: int, total: int, label: str = "") -> None:
        """Record that ``done`` of ``total`` units are finished (the last one ``label``)."""
        with self._lock:
            self.done, self.total, self._label = int(done), int(total), label
            if self.tty:
                self._update_bar(label)
                return
            now = self.clock()
            if (self._last_line is None or now - self._last_line >= self.interval_s
                    or self.done >= self.total):
                self._line(now, label)

    def start(self, total: int) -> None:
        """Announce ``total`` units before the first one finishes."""
        self(0, total, "")

    def _update_bar(self, label: str) -> None:
        from tqdm import tqdm

        if self._bar is None:
            # a terminal that reports no size (some ptys) would make tqdm draw nothing
            cols, rows = shutil.get_terminal_size((80, 24))
            self._bar = tqdm(total=self.total, desc=self.desc, unit=f" {self.unit}",
                             file=self.stream, ncols=cols if cols > 0 else 80,
                             nrows=rows if rows > 0 else 24, leave=True)
        if self._bar.total != self.total:
            self._bar.total = self.total
        self._bar.n = self.done
        if label:
            self._bar.set_postfix_str(label, refresh=False)
        self._bar.refresh()

    def _line(self, now: float, label: str) -> None:
        elapsed = now - self._t0
        pct = 100.0 * self.done / self.total if self.total else 100.0
        text = f"{self.desc}: {self.done}/{self.total} {self.unit} ({pct:.0f} %), {elapsed:.0f} s elapsed"
        if 0 < self.done < self.total:
            text += f", about {elapsed / self.done * (self.total - self.done):.0f} s left"
        if label:
            text += f" ({label})"
        print(text, file=self.stream, flush=True)
        self._last_line = now

    def close(self) -> None:
        """Stop the heartbeat (plain lines) and close the bar (terminal)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
