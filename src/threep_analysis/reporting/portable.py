"""Make a Snakemake HTML report portable: no machine paths in what it shows.

``snakemake --report`` embeds each report job's parameters ("Job parameters" of a
result: the interpreter the rules run, the dataset and results folders) and every rule's
input and output paths as they were given, so a report built with an absolute
``raw_dir`` or from a virtual environment shows the machine's folders. This step
rewrites those prefixes in place (atomically) into names that mean the same to a reader:

- the Python interpreter (``sys.executable``, the rules' ``python -m ...``) -> ``python``
- each ``--dir NAME=PATH`` (the config's ``raw_dir``, ``results_dir``, ``truth_dir``) ->
  ``[NAME]``
- the working directory and the workflow's folder -> relative paths
- the home folder -> ``~``

Embedded files (``data:`` URIs) are left untouched. Command line (the Makefile's report
target)::

    python -m threep_analysis.reporting.portable results/demo/report.html \\
        --dir raw_dir=data/raw --dir results_dir=results --dir truth_dir=data/truth
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from threep_analysis.atomic import write_text
from threep_analysis.io.errors import DataError

_DATA_URI = re.compile(r"base64,[A-Za-z0-9+/=]+")


def replacements(dirs: Mapping[str, str | os.PathLike] = {}, cwd: str | os.PathLike | None = None,
                 workflow_dir: str | os.PathLike | None = None) -> list[tuple[str, str]]:
    """(absolute prefix, replacement) pairs, longest prefix first (see the module docstring)."""
    pairs: dict[str, str] = {}
    home = Path.home()

    def add(path: str | os.PathLike, new: str) -> None:
        for p in {str(Path(path).absolute()), os.path.realpath(path)}:
            if p not in ("/", ""):
                pairs.setdefault(p.rstrip("/"), new)

    add(sys.executable, "python")
    for name, path in dirs.items():
        add(path, f"[{name}]")
    base = Path(cwd) if cwd is not None else Path.cwd()
    add(base, ".")
    if workflow_dir is not None:
        add(workflow_dir, ".")
    if str(home) not in ("/", ""):
        add(home, "~")
    return sorted(pairs.items(), key=lambda kv: -len(kv[0]))


def make_portable(text: str, pairs: Sequence[tuple[str, str]]) -> tuple[str, int]:
    """``text`` with every path of ``pairs`` replaced outside embedded data URIs, as a
    whole path component (``/a/raw`` in ``/a/raw/x`` or ``/a/raw,`` but not in ``/a/raw2``);
    and the number of replacements."""
    if not pairs:
        return text, 0
    lookup = dict(pairs)
    pattern = re.compile("|".join(re.escape(old) for old, _ in pairs) + r"(?![\w.+-])")
    out, n, last = [], 0, 0
    for m in [*_DATA_URI.finditer(text), None]:
        end = m.start() if m is not None else len(text)
        chunk, k = pattern.subn(lambda hit: lookup[hit.group(0)], text[last:end])
        n += k
        out.append(chunk)
        if m is not None:
            out.append(m.group(0))
            last = m.end()
    return "".join(out), n


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; exit 2 with one line when the report cannot be read."""
    ap = argparse.ArgumentParser(prog="python -m threep_analysis.reporting.portable",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path, help="the report.html written by snakemake --report")
    ap.add_argument("--dir", action="append", default=[], metavar="NAME=PATH",
                    help="a configured folder shown as [NAME] (repeatable)")
    ap.add_argument("--workflow-dir", type=Path, default=Path(__file__).resolve().parents[3],
                    help="the workflow's folder (default: this repository)")
    a = ap.parse_args(argv)
    dirs = {}
    for item in a.dir:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            ap.error(f"--dir {item!r}: expected NAME=PATH")
        dirs[name] = path
    try:
        text = a.report.read_text(encoding="utf-8")
    except OSError as exc:
        print(f"error: {DataError(f'{a.report}: cannot read the report ({exc.strerror})')}",
              file=sys.stderr)
        return 2
    new, n = make_portable(text, replacements(dirs, workflow_dir=a.workflow_dir))
    if n:
        write_text(a.report, new)
    print(f"{a.report}: {n} machine path(s) replaced")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
