"""A clone works anywhere: the sample data beside it is reached through conftest's helper only.

A test that built the path to ``../shared`` itself would fail, not skip, in a user's clone
(which has no such folder). Found by reading the test files (``ast``), like test_layers.py.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import SHARED_ENV, shared_data

TESTS = Path(__file__).resolve().parent
# the helper, this check's own patterns, and the docs check (it looks for the name in the docs)
EXEMPT = {"conftest.py", Path(__file__).name, "test_results_docs.py"}


def _docstrings(tree: ast.AST) -> set[int]:
    """The ids of the docstring nodes of ``tree`` (prose may name ../shared)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            first = node.body[0] if node.body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                found.add(id(first.value))
    return found


def _shared_paths(path: Path) -> list[str]:
    """``line: what`` of each place ``path`` reaches the shared folder without the helper: a
    string naming it (``"shared"``, ``../shared``, ``shared/data``) or ``.parents[2]`` and
    above (out of the clone)."""
    tree = ast.parse(path.read_text())
    prose = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in prose:
            text = node.value
            if text == "shared" or "../shared" in text or "shared/data" in text:
                found.append(f"{node.lineno}: {text!r}")
        elif (
            isinstance(node, ast.Subscript)
            and isinstance(node.value, ast.Attribute)
            and node.value.attr == "parents"
            and isinstance(node.slice, ast.Constant)
            and isinstance(node.slice.value, int)
            and node.slice.value >= 2
        ):
            found.append(f"{node.lineno}: .parents[{node.slice.value}]")
    return found


@pytest.mark.parametrize("name", sorted(p.name for p in TESTS.glob("*.py") if p.name not in EXEMPT))
def test_no_test_names_the_shared_folder_but_through_the_helper(name):
    found = _shared_paths(TESTS / name)
    assert not found, (
        f"{name} reaches the sample data beside the clone directly ({found}): use "
        "conftest.shared_data(NAME) or the cornell_samples / jacquard_samples fixtures, which "
        "skip the test in a clone without the data"
    )


def test_the_check_finds_a_direct_path(tmp_path):
    sample = tmp_path / "test_sample.py"
    sample.write_text(
        '"""Reads ../shared/data (prose is fine)."""\n'
        "from pathlib import Path\n"
        'DATA = Path(__file__).resolve().parents[2] / "shared" / "data"\n'
    )
    assert _shared_paths(sample) == ["3: .parents[2]", "3: 'shared'"]


def test_shared_data_follows_the_environment_and_skips_without_the_folder(tmp_path, monkeypatch):
    (tmp_path / "data" / "cornell-samples").mkdir(parents=True)
    monkeypatch.setenv(SHARED_ENV, str(tmp_path))
    assert shared_data("cornell-samples") == tmp_path / "data" / "cornell-samples"
    monkeypatch.setenv(SHARED_ENV, str(tmp_path / "elsewhere"))
    with pytest.raises(pytest.skip.Exception, match=f"absent; {SHARED_ENV}=DIR"):
        shared_data("cornell-samples")
