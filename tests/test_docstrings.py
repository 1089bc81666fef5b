"""The public API is documented the numpydoc way, every parameter included (after python-control's
docstrings test): a parameter added without its line in 'Parameters' fails here."""

from __future__ import annotations

import inspect
import re

import pytest

from armcosim import campaign, ssp
from armcosim.cosim import master
from armcosim.design import pipeline
from armcosim.evaluation import check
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
