"""The runtime boundary: what an FMU carries, and that loading one leaves the host's packages alone."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import armcosim.runtime
from armcosim.builder.pythonfmu import FMUS, fmu_path, runtime_closure

RUNTIME = Path(armcosim.runtime.__file__).parent
ALLOWED = {"numpy", "pythonfmu", "math", "os", "sys", "dataclasses", "xml", "__future__", "cmath", "struct", "json"}


def test_runtime_imports_only_numpy_pythonfmu_the_standard_library_and_itself_relatively():
    bad = []
    for path in RUNTIME.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                bad += [f"{path.name}: import {a.name}" for a in node.names if a.name.split(".")[0] not in ALLOWED]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.split(".")[0] not in ALLOWED:
                bad.append(f"{path.name}: from {node.module}")
    assert bad == []


def _bundled(spec) -> set[str]:
    return {str(p.relative_to(RUNTIME)) for p in runtime_closure(spec)}


def test_each_fmu_carries_only_what_its_slave_imports(fmu_dir):
    bundled = {s.model: _bundled(s) for s in FMUS}
    controller, plant, plant2 = bundled["ArmController"], bundled["ArmPlant"], bundled["ArmPlant2Dof"]
    assert "laws/complementary.py" in controller and not any(p.startswith("plant/") for p in controller)
    assert "plant/arm.py" in plant and not any(p.startswith("laws/") for p in plant | plant2)
    assert bundled["ArmSignal"] == {"__init__.py", "fmi_base.py", "signal_table.py"}
    assert bundled["ArmOperator"] == {"__init__.py", "fmi_base.py", "human.py"}
    for spec in FMUS:  # and the built archive holds exactly that
        with zipfile.ZipFile(fmu_path(fmu_dir, spec)) as z:
            package = json.loads(z.read("resources/build_info.json"))["package"]
            inside = {n[len(f"resources/{package}/"):] for n in z.namelist() if n.startswith(f"resources/{package}/")}
        assert inside == _bundled(spec), spec.model


HOST = textwrap.dedent('''
    import importlib.util, json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    # pythonfmu not imported yet: an FMU that put its bundled copy first would shadow the installed one
    before, origin = list(sys.path), importlib.util.find_spec("pythonfmu").origin
    for path in sys.argv[1:]:
        md = read_model_description(path)
        for i in range(3):
            f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{i}")
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
            f.doStep(0.0, 1e-3)
            f.terminate()
            f.freeInstance()
    print(json.dumps({"path_same": sys.path == before, "pythonfmu": sys.modules["pythonfmu"].__file__ == origin,
                      "modules": sorted({getattr(m, "__file__", None) or "" for k, m in sys.modules.items()
                                         if k.split(".")[0] == "pythonfmu"} - {""})}))
''')


def test_loading_an_fmu_leaves_the_hosts_sys_path_and_pythonfmu_alone(fmu_dir, tmp_path):
    script = tmp_path / "host.py"
    script.write_text(HOST)
    res = subprocess.run([sys.executable, str(script), *(str(fmu_path(fmu_dir, s)) for s in FMUS)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["path_same"] is True
    assert data["pythonfmu"] is True
    assert not any("/resources/" in m for m in data["modules"]), data["modules"]
