"""The public API is documented the numpydoc way, every parameter included (after python-control's
docstrings test): a parameter added without its line in 'Parameters' fails here."""

from __future__ import annotations

import inspect
import re

import pytest

from armcosim.campaign import runner as campaign
from armcosim.cosim import master
from armcosim.design import pipeline
from armcosim.evaluation import check
from armcosim.exchange import ssp_export as ssp
from armcosim.mcaplog import read_log
from armcosim.runtime.laws import ComplementaryLaw, EsoLaw, TransferLaw, make_law
from armcosim.runtime.plant.arm import Arm1Dof, Arm2Dof
from armcosim.scenario import load

PUBLIC = [pipeline.design_controller, master.run, check.run_checks, campaign.run_campaign, ssp.write_ssp, load,
          read_log, make_law, ComplementaryLaw, EsoLaw, TransferLaw, Arm1Dof, Arm2Dof, Arm1Dof.step, Arm2Dof.step,
          ComplementaryLaw.step]


def _section(doc: str, title: str) -> str:
    m = re.search(rf"^\s*{title}\n\s*-{{{len(title)}}}\n(.*?)(?=^\s*\w[\w ]*\n\s*-{{3,}}\n|\Z)", doc, re.M | re.S)
    return m.group(1) if m else ""


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda o: o.__qualname__)
def test_every_parameter_of_the_public_api_is_documented(obj):
    doc = inspect.getdoc(obj) or ""
    params = _section(doc, "Parameters")
    target = obj.__init__ if inspect.isclass(obj) else obj
    names = [p for p in inspect.signature(target).parameters if p not in ("self", "cls")]
    assert names, obj
    missing = [n for n in names if not re.search(rf"^{re.escape(n)}\s*:", params, re.M)]
    assert missing == [], f"{obj.__qualname__}: undocumented parameters {missing}"


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda o: o.__qualname__)
def test_documented_parameters_exist(obj):
    """No stale entries either: a documented parameter that the signature lost."""
    params = _section(inspect.getdoc(obj) or "", "Parameters")
    target = obj.__init__ if inspect.isclass(obj) else obj
    names = set(inspect.signature(target).parameters)
    documented = re.findall(r"^(\w+)\s*:", params, re.M)
    assert set(documented) <= names, f"{obj.__qualname__}: {set(documented) - names}"


COVERAGE = 0.90  # issue 25: at least nine in ten public definitions say what they are for


def _public_definitions() -> list[tuple[str, bool]]:
    """(where, documented) for every public function, method and class of the package (a name
    without a leading underscore, inside no private class), read from the source."""
    import ast
    from pathlib import Path

    import armcosim

    out = []
    for path in sorted(Path(armcosim.__file__).parent.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))

        def visit(node, prefix="", name=path.name):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    if not child.name.startswith("_") and not prefix.startswith("_"):
                        out.append((f"{name}:{child.lineno} {prefix}{child.name}",
                                    ast.get_docstring(child) is not None))
                    if isinstance(child, ast.ClassDef):
                        visit(child, f"{prefix}{child.name}.", name)

        visit(tree)
    return out


def test_nine_in_ten_public_definitions_have_a_docstring():
    defs = _public_definitions()
    documented = sum(ok for _, ok in defs)
    assert len(defs) > 500  # the whole package was read
    missing = [where for where, ok in defs if not ok]
    assert documented / len(defs) >= COVERAGE, f"{documented}/{len(defs)} documented; missing: {missing}"
