"""Architecture rules: analysis code never imports the virtual lab or touches truth files.

Only the CLI, the gap benchmark's orchestration, the report's truth column and the lab
itself may import ``threep_analysis.lab`` or name truth files.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "threep_analysis"
ALLOWED = {"cli.py", "gap/benchmark.py", "reporting"}


def _allowed(rel: Path) -> bool:
    s = rel.as_posix()
    return s.startswith("lab/") or any(s == a or s.startswith(a + "/") for a in ALLOWED)


def _analysis_modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if not _allowed(p.relative_to(PKG)))


def _imports_lab(tree: ast.AST, rel: Path) -> list[str]:
    bad = []
    depth_pkg = len(rel.parts) - 1  # how many levels below threep_analysis
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bad += [a.name for a in node.names if a.name.startswith("threep_analysis.lab")]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level == 0:
                if mod == "threep_analysis.lab" or mod.startswith("threep_analysis.lab."):
                    bad.append(mod)
                if mod == "threep_analysis" and any(a.name == "lab" for a in node.names):
                    bad.append("threep_analysis.lab")
            elif node.level == depth_pkg + 1:  # relative import resolving to the package root
                if mod == "lab" or mod.startswith("lab.") or (
                    mod == "" and any(a.name == "lab" for a in node.names)
                ):
                    bad.append("." * node.level + mod)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
            "import_module",
            "__import__",
        ):
            for arg in node.args:
                if isinstance(arg, ast.Constant) and "lab" in str(arg.value):
                    bad.append(str(arg.value))
    return bad


def _truth_strings(tree: ast.AST) -> list[str]:
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.FunctionDef | ast.ClassDef | ast.AsyncFunctionDef):
            doc = ast.get_docstring(node, clean=False)
            if doc is not None:
                docstrings.add(doc)
    return [
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and node.value not in docstrings
        and "truth" in node.value.lower()
    ]


@pytest.mark.parametrize("path", _analysis_modules(), ids=lambda p: p.relative_to(PKG).as_posix())
def test_analysis_module_does_not_import_lab_or_read_truth(path: Path) -> None:
    rel = path.relative_to(PKG)
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    assert not _imports_lab(tree, rel), f"{rel} imports the virtual lab"
    assert not _truth_strings(tree), f"{rel} names truth files: {_truth_strings(tree)}"


def test_checker_catches_violations(tmp_path: Path) -> None:
    """The checker itself must flag each forbidden form (so the rule can fail)."""
    cases = [
        "import threep_analysis.lab.generate",
        "from threep_analysis.lab import generate",
        "from threep_analysis import lab",
        "from ..lab import generate",
        "import importlib\nimportlib.import_module('threep_analysis.lab')",
    ]
    for src in cases:
        assert _imports_lab(ast.parse(src), Path("measure/x.py")), src
    assert _truth_strings(ast.parse("open('data/truth/demo.json')"))
    assert not _truth_strings(ast.parse('"""Docstring mentioning truth."""'))
    assert not _imports_lab(ast.parse("from .labels import x"), Path("measure/x.py"))


def test_result_tables_are_read_through_one_helper():
    """Trial ids survive a CSV round trip only when read as text (``NA``, ``01``, ``1e3``
    are ids): every read of a CSV outside the raw-data readers (io/) goes through
    ``threep_analysis.tables.read_result_csv``; the lab (which reads what it wrote) is
    exempt."""
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] in ("io", "lab") or rel.as_posix() == "tables.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr in ("read_csv", "read_table"):
                bad.append(f"{rel}:{node.lineno}")
    assert bad == [], f"read result CSVs with threep_analysis.tables.read_result_csv: {bad}"
