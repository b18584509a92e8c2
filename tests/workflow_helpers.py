"""Helpers to run the workflow and the virtual lab from tests (import as a plain module).

The workflow runs in a temporary working directory (``--directory``) so tests never touch
the repository's ``.snakemake`` state or ``results/``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = Path(sys.executable).with_name("snakemake")


def run_snakemake(workdir: Path, dataset: str, raw_dir: Path, results_dir: Path,
                  *args: str, check: bool = True,
                  truth_dir: Path | None = None,
                  config: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """Run the project's workflow on ``raw_dir/dataset`` with outputs in ``results_dir``
    (and the virtual-lab truth, for the report's headline table only, in ``truth_dir``);
    ``config``: more ``key=value`` items for ``--config``."""
    workdir.mkdir(parents=True, exist_ok=True)
    cmd = [str(SNAKEMAKE), "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
           "--cores", "2", *args, "--config", f"dataset={dataset}", f"raw_dir={raw_dir}",
           f"results_dir={results_dir}",
           *([f"truth_dir={truth_dir}"] if truth_dir is not None else []), *config]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if check and res.returncode != 0:
        raise AssertionError(f"snakemake failed ({res.returncode}):\n{res.stdout}\n{res.stderr}")
    return res


def generate_quick(root: Path, name: str = "quick", seed: int = 1, *extra: str) -> Path:
    """Generate a quick-preset virtual-lab dataset under ``root/raw/name``; truth beside it."""
    out = root / "raw" / name
    cmd = [sys.executable, "-m", "threep_analysis.cli", "lab", "generate", "--out", str(out),
           "--truth", str(root / "truth" / f"{name}.json"), "--seed", str(seed),
           "--preset", "quick", *extra]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out
