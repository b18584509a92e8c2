"""Compare two results/<dataset> trees byte for byte (the SLURM run vs. the local run).

Used by tests/slurm/run_slurm_test.sh. Every file must exist in both trees with identical
bytes; ``logs/`` is skipped (free-text stderr of the jobs); rerun recordings (``.rrd``) are
compared by content with ``rerun rrd compare`` because their ids are random. When a file differs, a content
comparison (parquet via pandas, JSON parsed) is printed to help tell non-determinism in
the bytes (e.g. embedded paths or timestamps) from different numbers. Exit 0 = identical.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

SKIP_DIRS = {"logs"}


def tree_files(root: Path) -> dict[str, Path]:
    """Relative path -> file, for every regular file under ``root`` outside SKIP_DIRS."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root)
        if p.is_file() and rel.parts[0] not in SKIP_DIRS:
            out[rel.as_posix()] = p
    return out


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def content_note(a: Path, b: Path) -> str:
    """A short explanation of how two differing files differ in content."""
    try:
        if a.suffix == ".parquet":
            import pandas as pd

            da, db = pd.read_parquet(a), pd.read_parquet(b)
            return "same table content" if da.equals(db) else "table content differs"
        if a.suffix == ".json":
            same = json.loads(a.read_text()) == json.loads(b.read_text())
            return "same JSON content" if same else "JSON content differs"
    except Exception as exc:  # diagnostic only
        return f"content not comparable: {exc}"
    return "bytes differ"


def same_recording(a: Path, b: Path) -> bool:
    """rerun gives every row and chunk a random id, so .rrd bytes differ between writes of
    the same data; ``rerun rrd compare --unordered`` compares the recorded data."""
    import subprocess

    rerun = Path(sys.executable).with_name("rerun")
    res = subprocess.run([str(rerun), "rrd", "compare", "--unordered", str(a), str(b)],
                         capture_output=True, text=True, env={"CI": "1", "PATH": ""})
    return res.returncode == 0


def compare(a_root: Path, b_root: Path) -> list[str]:
    """Problems found comparing the two trees (empty when identical)."""
    fa, fb = tree_files(a_root), tree_files(b_root)
    problems = [f"only in {a_root}: {k}" for k in sorted(set(fa) - set(fb))]
    problems += [f"only in {b_root}: {k}" for k in sorted(set(fb) - set(fa))]
    for k in sorted(set(fa) & set(fb)):
        if sha256(fa[k]) != sha256(fb[k]):
            if k.endswith(".rrd") and same_recording(fa[k], fb[k]):
                continue
            problems.append(f"differs: {k} ({content_note(fa[k], fb[k])})")
    if not fa:
        problems.append(f"no result files under {a_root}")
    return problems


def main(argv: list[str]) -> int:
    """CLI: compare_results.py RESULTS_A RESULTS_B."""
    if len(argv) != 2:
        print("usage: compare_results.py RESULTS_A RESULTS_B", file=sys.stderr)
        return 2
    a_root, b_root = Path(argv[0]), Path(argv[1])
    problems = compare(a_root, b_root)
    for p in problems:
        print(f"[test-slurm]   {p}", file=sys.stderr)
    n = len(tree_files(a_root))
    if problems:
        print(f"[test-slurm] {len(problems)} difference(s) over {n} files", file=sys.stderr)
        return 1
    print(f"[test-slurm] {n} result files byte-identical (sha256; logs/ skipped):")
    for k, p in tree_files(a_root).items():
        print(f"[test-slurm]   {sha256(p)[:16]}  {k}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
