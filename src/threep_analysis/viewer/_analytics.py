"""Keep rerun's usage analytics off for every rerun process this package starts.

What rerun-sdk 0.41 actually reads (checked against the 0.41 binaries and the
``re_analytics`` sources, see docs/viewer.md):

* ``FORCE_RERUN_ANALYTICS`` (truthy) forces analytics ON, overriding everything else;
* the config file ``~/.config/rerun/analytics.json`` with ``analytics_enabled: false``
  (what ``rerun analytics disable`` writes) turns it off for that user;
* any value of ``CI`` turns the native pipeline off ("Analytics disabled on CI").

``RERUN_ANALYTICS=off`` is *not* read by 0.41. Writing recordings (``RecordingStream.save``)
never starts the analytics pipeline; only the viewer / ``rerun`` CLI processes do. So the
package (a) drops ``FORCE_RERUN_ANALYTICS`` from its own environment at import, before
rerun is imported, and (b) starts every ``rerun`` child process with :func:`rerun_env`,
which sets ``CI`` and removes the force switch. It does not touch the user's global rerun
config file.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

FORCE_VAR = "FORCE_RERUN_ANALYTICS"
OFF_VAR = "CI"
OFF_VALUE = "1"


def disable_in_process() -> None:
    """Remove the force-on switch from this process's environment (idempotent)."""
    os.environ.pop(FORCE_VAR, None)


def rerun_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a ``rerun`` child process with analytics off.

    Starts from ``base`` (default: ``os.environ``), removes ``FORCE_RERUN_ANALYTICS`` and
    sets ``CI`` (keeps an existing ``CI`` value, which already disables analytics).
    """
    env = dict(os.environ if base is None else base)
    env.pop(FORCE_VAR, None)
    env.setdefault(OFF_VAR, OFF_VALUE)
    return env


def rerun_executable() -> str:
    """Path of the ``rerun`` binary shipped with rerun-sdk (falls back to ``PATH``)."""
    try:
        import rerun_cli  # noqa: PLC0415  (only needed when a viewer process is started)

        exe = Path(rerun_cli.__file__).parent / (
            "rerun.exe" if sys.platform == "win32" else "rerun"
        )
        if exe.exists():
            return str(exe)
    except ImportError:  # pragma: no cover - rerun-sdk always ships rerun_cli
        pass
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the rerun binary was not found (is rerun-sdk installed?)")
    return found
