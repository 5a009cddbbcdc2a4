"""The library's shape: one-way layering (cpgbench imports neither baselines nor learned) and small functions."""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")
PACKAGES = ("cpgbench", "baselines", "learned")
MAX_LINES = 80


def _modules(package: str) -> list[str]:
    out = []
    for d, _, files in os.walk(os.path.join(ROOT, package)):
        out += [os.path.join(d, f) for f in files if f.endswith(".py")]
    return sorted(out)


def _tree(path: str) -> ast.Module:
    with open(path) as f:
        return ast.parse(f.read(), path)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_function_is_at_most_80_lines(package):
    long = []
    for path in _modules(package):
        for node in ast.walk(_tree(path)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES:
                    long.append(f"{os.path.relpath(path, ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, long


def test_cpgbench_imports_neither_baselines_nor_learned():
    bad = []
    for path in _modules("cpgbench"):
        for node in ast.walk(_tree(path)):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad += [f"{os.path.relpath(path, ROOT)}: {n}" for n in names if n.split(".")[0] in ("baselines", "learned")]
    assert not bad, bad
