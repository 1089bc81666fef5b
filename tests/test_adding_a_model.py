"""CONTRIBUTING.md's "Adding a model", followed as written: its model.toml and slave.py put into a
folder of a copy of the package, and nothing else edited. The model must then be found by every
table of models, build as a valid pythonfmu FMU, and compute what it says (y = 2 u)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import armcosim

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "CONTRIBUTING.md"

CHECK = r'''
import json, sys
from pathlib import Path
import armcosim
from armcosim.builder.pythonfmu import FMUS, build_one, fmu_path, validate
from armcosim.fmus import NATIVE_MODELS, SAMPLED_MODELS
from armcosim.fmus.catalogue import SLAVES, catalogue, parameter_problems
from armcosim.cosim.fmu_open import open_instance
from armcosim.cosim.instance import FmuCallError
from armcosim.fmus.reference import STANDARD_RUNS, simulate
from armcosim.scenario import MODELS

spec = next(s for s in FMUS if s.model == "Gain")
fmu = build_one(spec, Path(sys.argv[1]))
run = simulate("Gain", fmu)
inst = open_instance(fmu, "g")
inst.set_start({"gain": 0.0})
try:
    inst.initialise(0.0, 1.0)
    refused = ""
except FmuCallError as exc:
    refused = str(exc)
inst.close()
print(json.dumps({
    "loader": parameter_problems("Gain", {"gain": 0.0}, "g"), "refused": refused,
    "package": armcosim.__file__, "build_list": [s.model for s in FMUS], "role": spec.role,
    "native": list(NATIVE_MODELS), "sampled": list(SAMPLED_MODELS), "slave": SLAVES["Gain"],
    "catalogue": {k: list(v) for k, v in catalogue("Gain").items()}, "scenario_models": list(MODELS),
    "interval": STANDARD_RUNS["Gain"].interval, "problems": validate(fmu),
    "fmu": str(fmu) == str(fmu_path(Path(sys.argv[1]), spec)),
    "u": run["time"].tolist(), "y": run["y"].tolist()}))
'''


def _block(text: str, label: str) -> str:
    """The code block of the guide whose info string ends with ``label`` (model.toml, slave.py)."""
    match = re.search(rf"```\w+ {re.escape(label)}\n(.*?)\n\s*```", text, re.S)
    assert match, f"CONTRIBUTING.md has no block labelled {label}"
    return textwrap.dedent(match.group(1)) + "\n"


def test_a_model_added_as_the_guide_says_is_found_everywhere_and_runs(tmp_path):
    guide = GUIDE.read_text(encoding="utf-8")
    package = tmp_path / "src" / "armcosim"
    shutil.copytree(Path(armcosim.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__"))
    folder = package / "fmus" / "Gain"
    folder.mkdir()
    (folder / "__init__.py").write_text('"""The Gain FMU."""\n')
    (folder / "model.toml").write_text(_block(guide, "model.toml"))
    (folder / "slave.py").write_text(_block(guide, "slave.py"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "src"), "ARMCOSIM_FMUS": str(tmp_path / "fmus")}
    # run in tmp_path: ``python -c`` puts the current folder first on sys.path (the checkout's own
    # armcosim would shadow the copy)
    res = subprocess.run([sys.executable, "-c", CHECK, str(tmp_path / "fmus")], capture_output=True, text=True,
                         env=env, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert Path(got["package"]).is_relative_to(package)  # the copy ran, not the installed package
    assert got["build_list"][-1] == "Gain" and got["role"] == "gain" and got["fmu"]
    assert "Gain" not in got["native"] and "Gain" not in got["sampled"] and "Gain" in got["scenario_models"]
    assert got["slave"] == ["armcosim.fmus.Gain.slave", "Gain"]
    assert got["catalogue"] == {"gain": ["Real", "parameter"], "u": ["Real", "input"], "y": ["Real", "output"]}
    assert got["interval"] == 0.01 and got["problems"] == []
    assert got["loader"] == ["g: gain = 0.0: must be finite and > 0"]  # its [ranges], in the loader
    assert "gain = 0.0: must be finite and > 0" in got["refused"]  # and the FMU's own refusal
    # the standard run: u rises from 0 to 1 over 2 s, u(t) = t / 2; fmpy records at t_k the output
    # of the step from t_(k-1), whose input was set at t_(k-1): y_k = 2 u(t_(k-1)) = t_(k-1)
    t, y = got["u"], got["y"]
    assert len(y) == 201 and y[0] == 0.0
    for k in range(1, len(y)):
        assert abs(y[k] - t[k - 1]) <= 1e-12, (t[k], y[k])
