"""Shared fixtures: a quick virtual-lab dataset and one workflow run over it.

The workflow runs in a temporary working directory (``--directory``) so tests never touch
the repository's ``.snakemake`` state or ``results/``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from workflow_helpers import generate_quick, run_snakemake

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("CI", "1")  # keeps rerun's analytics off in any spawned viewer


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory) -> dict[str, Path]:
    """One full workflow run on a quick dataset (seed 1), shared by the workflow tests."""
    root = tmp_path_factory.mktemp("quick")
    generate_quick(root)
    run_snakemake(root / "work", "quick", root / "raw", root / "results", "all",
                  truth_dir=root / "truth")
    return {"root": root, "raw": root / "raw", "results": root / "results" / "quick",
            "truth": root / "truth" / "quick.json", "work": root / "work"}
