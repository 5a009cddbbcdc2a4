"""README.md and docs/ against the code and the zoo: generated tables up to date, tables well formed, links and
named functions that exist."""

from __future__ import annotations

import importlib
import os
import re

import pytest

from cpgbench.docs import regenerate

ROOT = os.path.join(os.path.dirname(__file__), "..")
DOCS = [os.path.join(ROOT, "README.md")] + sorted(
    os.path.join(ROOT, "docs", f) for f in os.listdir(os.path.join(ROOT, "docs")) if f.endswith(".md"))


def _read(path: str) -> str:
    with open(path) as f:
        return f.read()


def _cells(line: str) -> int:
    body = line.strip().strip("|")
    return len(re.split(r"(?<!\\)\|", body))


def test_readme_is_short():
    assert len(_read(DOCS[0]).splitlines()) <= 250


def test_generated_tables_are_up_to_date():
    stale = [os.path.relpath(p, ROOT) for p, text in regenerate(ROOT).items() if _read(p) != text]
    assert not stale, f"run python scripts/docs_tables.py --write: stale {stale}"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: os.path.relpath(p, ROOT))
def test_tables_are_well_formed(path):
    """GitHub-flavoured markdown: every row of a table has as many cells as its header and delimiter row."""
    lines = _read(path).splitlines()
    in_code = False
    for i, line in enumerate(lines):
        in_code ^= line.startswith("```")
        if in_code or not re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", line.strip()):
            continue
        n = _cells(lines[i - 1])
        assert _cells(line) == n, f"{path}:{i + 1}: delimiter row has {_cells(line)} cells, header {n}"
        for j in range(i + 1, len(lines)):
            if not lines[j].startswith("|"):
                break
            assert _cells(lines[j]) == n, f"{path}:{j + 1}: {_cells(lines[j])} cells, header {n}"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: os.path.relpath(p, ROOT))
def test_relative_links_exist(path):
    text = re.sub(r"```.*?```", "", _read(path), flags=re.S)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://", target) or target.startswith("#"):
            continue
        file = target.split("#")[0]
        assert os.path.exists(os.path.join(os.path.dirname(path), file)), f"{path}: broken link {target}"


def test_design_names_functions_that_exist():
    """Every `package.module.name` written in docs/design.md resolves to a module attribute."""
    text = _read(os.path.join(ROOT, "docs", "design.md"))
    names = set(re.findall(r"`((?:cpgbench|baselines|learned)\.[A-Za-z_.]+)`", text))
    assert names
    missing = []
    for name in sorted(names):
        parts = name.split(".")
        for k in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:k]))
            except ImportError:
                continue
            try:
                for p in parts[k:]:
                    obj = getattr(obj, p)
            except AttributeError:
                missing.append(name)
            break
        else:
            missing.append(name)
    assert not missing, f"docs/design.md names what does not exist: {missing}"
