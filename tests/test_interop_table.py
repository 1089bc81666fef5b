"""The README's table of FMI tools is the one the tests make (tests/interop_table.py), and every
test it names exists: a row cannot outlive its test, nor a bound differ from the one asserted."""

from __future__ import annotations

import ast
from pathlib import Path

from interop_table import render, rows

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_tools_table_is_made_from_the_tests():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert render() in readme, "the README's FMI tools table differs: paste `python tests/interop_table.py`"
    for row in rows():
        file, function = row.test.split("::")
        tree = ast.parse((ROOT / "tests" / file).read_text(encoding="utf-8"))
        assert function in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}, row.test
