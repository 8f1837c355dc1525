"""Every test that loads the shipped model carries the ``shipped_model`` marker.

Read from the test sources with ``ast``: a function that calls ``load_pretrained()`` without a
model, or names ``DEFAULT_MODEL`` or the model's folder, must be a test that asks for the
``shipped_model`` fixture (tests/conftest.py marks those) or is marked ``shipped_model`` itself
or by its module's ``pytestmark``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
MARK = "shipped_model"


def _loads_shipped_model(fn: ast.AST) -> bool:
    for node in ast.walk(fn):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)
            if name == "load_pretrained" and not node.args and not node.keywords:
                return True
        if isinstance(node, ast.Name) and node.id == "DEFAULT_MODEL":
            return True
        if isinstance(node, ast.Attribute) and node.attr == "DEFAULT_MODEL":
            return True
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            if "td3-husky" in node.value:
                return True
    return False


def _is_mark(expr: ast.AST) -> bool:
    """``pytest.mark.shipped_model`` (called or not)."""
    if isinstance(expr, ast.Call):
        expr = expr.func
    return isinstance(expr, ast.Attribute) and expr.attr == MARK


def _module_marked(tree: ast.Module) -> bool:
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "pytestmark" for t in stmt.targets
        ):
            values = (
                stmt.value.elts if isinstance(stmt.value, ast.List | ast.Tuple) else [stmt.value]
            )
            if any(_is_mark(v) for v in values):
                return True
    return False


def unmarked_loaders(source: str, filename: str) -> list[str]:
    """``file:line name`` of each function that loads the shipped model without the marker."""
    tree = ast.parse(source, filename=filename)
    module_marked = _module_marked(tree)
    found = []
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if not _loads_shipped_model(fn):
            continue
        params = {a.arg for a in fn.args.args + fn.args.kwonlyargs}
        is_test = fn.name.startswith("test")
        marked = module_marked or MARK in params or any(_is_mark(d) for d in fn.decorator_list)
        if not (is_test and marked):
            found.append(f"{filename}:{fn.lineno} {fn.name}")
    return found


def test_every_test_loading_the_shipped_model_is_marked():
    files = [p for p in sorted(TESTS.rglob("*.py")) if p.name != "conftest.py"]
    assert len(files) > 50
    found = []
    for path in files:
        if path == Path(__file__).resolve():
            continue
        found += unmarked_loaders(path.read_text(encoding="utf-8"), str(path.relative_to(TESTS)))
    assert not found, (
        "these load the shipped model without the shipped_model marker (ask for the "
        "shipped_model fixture, or take the model as an argument):\n" + "\n".join(found)
    )


@pytest.mark.parametrize(
    "source, flagged",
    [
        ("def test_a():\n    load_pretrained()\n", True),
        ("def test_a(shipped_model):\n    load_pretrained()\n", False),
        (
            "import pytest\n@pytest.mark.shipped_model\ndef test_a():\n    x = DEFAULT_MODEL\n",
            False,
        ),
        (
            "import pytest\npytestmark = pytest.mark.shipped_model\n"
            "def test_a():\n    m.DEFAULT_MODEL\n",
            False,
        ),
        ("def helper(shipped_model):\n    return load_pretrained()\n", True),
        ("def test_a(tiny_model):\n    load_pretrained(tiny_model)\n", False),
        ("def test_a():\n    open('src/twinnav/models/td3-husky/latest')\n", True),
    ],
)
def test_the_check_tells_marked_from_unmarked(source, flagged):
    assert bool(unmarked_loaders(source, "t.py")) is flagged
