"""The layering of docs/architecture.md §1, checked on the real import graph.

import-linter (the `[tool.importlinter]` contract in pyproject.toml) builds the graph of
every module under `soccer/` and fails on an import that goes up a layer or across
independent services; that also rules out cycles between the packages.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from tests.conftest import REPO


def test_layers_contract_holds() -> None:
    exe = Path(sys.executable).with_name("lint-imports")
    p = subprocess.run([str(exe)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 kept, 0 broken" in p.stdout


def test_no_product_module_imports_tests() -> None:
    offenders = []
    for path in sorted((REPO / "soccer").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = (
                [a.name for a in node.names] if isinstance(node, ast.Import)
                else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            )
            offenders += [f"{path}: {n}" for n in names if n == "tests" or n.startswith("tests.")]
    assert offenders == []


def test_no_comment_cites_a_file_outside_the_repository() -> None:
    bad = [
        str(p) for p in (REPO / "soccer").rglob("*.py")
        if "DESIGN.md" in p.read_text() or "../shared" in p.read_text()
    ]
    assert bad == []
