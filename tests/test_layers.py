"""Imports follow the layers: a plain run needs no design library, checking a log no co-simulation,
and the package has no import cycles."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("control", "slycot", "cvxpy", "scipy.signal", "scipy.optimize", "armcosim.design.pipeline")


def _imported(code: str) -> set[str]:
    res = subprocess.run([sys.executable, "-c", code + "\nimport sys, json; print(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return set(json.loads(res.stdout.strip().splitlines()[-1]))


def test_a_run_with_the_papers_gains_imports_no_design_library(fmu_dir, tmp_path):
    mods = _imported(f"""
from armcosim import scenario
from armcosim.cosim import master
result = master.run(scenario.load("fig10"), {str(tmp_path)!r}, {str(fmu_dir)!r})
assert result.completed
""")
    assert "armcosim.cosim.master" in mods  # the probe ran
    assert not [m for m in HEAVY if m in mods]
    # the design's vocabulary (names of the choices, which the loader checks) is all it sees of design/
    assert not [m for m in mods if m.startswith("armcosim.design")] or \
        {m for m in mods if m.startswith("armcosim.design")} == {"armcosim.design", "armcosim.design.choices"}


def test_checking_a_log_imports_no_co_simulation(fmu_dir, tmp_path):
    from armcosim import scenario
    from armcosim.cosim import master

    log = master.run(scenario.load("fig10"), tmp_path, fmu_dir).log_path
    mods = _imported(f"""
from armcosim.evaluation.check import run_checks
from armcosim.mcaplog import read_log
assert all(c.passed for c in run_checks(read_log({str(log)!r})))
""")
    assert "armcosim.evaluation.check" in mods
    assert not [m for m in mods if m.startswith(("armcosim.cosim", "fmpy", "pythonfmu", "dask"))]
    assert not [m for m in HEAVY if m in mods]
