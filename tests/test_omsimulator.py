"""OMSimulator (OpenModelica's SSP co-simulation tool) runs armcosim's archives unmodified.

OMSimulator is an external tool here: ``ARMCOSIM_OMSIMULATOR`` names its archive
(``omsimulator-linux64.tar.xz``) or an unpacked ``install/`` folder, else the build in
``shared/tools/omsimulator/`` beside the checkout (or beside a folder above it) is used; without
either the tests say so in their skip reason. It needs libicu72 (``.ci/run`` installs it).

Its fixed-step master exchanges the connections in the order of the dependency graph: an output
that follows an input without a step (the plant's torque sensor, ``tau_meas`` of ``tau``) is read
after that input was set in the same exchange. Its result is therefore compared with FMPy driving
the same archive with the same exchange (``tests/fmpy_ssp.py``, ``exchange="feedthrough"``), where
it agrees to rounding (below 1e-10 rad); against a Jacobi master (armcosim's, libcosim's) it differs by what that
exchange changes, which the README quotes from ``test_how_far_omsimulator_is_from_a_jacobi_master``.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
from fmpy_ssp import simulate
from readme_numbers import README, check

from armcosim import scenario
from armcosim.exchange.ssp_export import write_ssp

ROOT = Path(__file__).resolve().parents[1]
BUILD = Path("shared") / "tools" / "omsimulator" / "omsimulator-linux64.tar.xz"
# ../shared beside the checkout, or beside any folder above it (a CI clone may sit deeper)
SHIPPED = next((p / BUILD for p in ROOT.parents if (p / BUILD).is_file()), ROOT.parent / BUILD)
ARCHIVES = ("fig10", "fig12_proposed", "fig14_2dof")  # compared with FMPy too; the README quotes them
EVERY = tuple(scenario.builtin_scenarios())  # each exports, and OMSimulator runs each unmodified


@pytest.fixture(scope="session")
def omsimulator(tmp_path_factory) -> Path:
    """The OMSimulator install/ folder, unpacked into a temporary folder once per session."""
    given = os.environ.get("ARMCOSIM_OMSIMULATOR")
    source = Path(given) if given else SHIPPED
    if not source.exists():
        pytest.skip(f"OMSimulator not found (set ARMCOSIM_OMSIMULATOR to its archive or install/ folder; looked "
                    f"at {source})")
    if source.is_dir():
        install = source
    else:
        folder = tmp_path_factory.mktemp("omsimulator")
        with tarfile.open(source) as tar:
            tar.extractall(folder, filter="data")
        install = folder / "install"
    res = subprocess.run([str(install / "bin" / "OMSimulator"), "--version"], capture_output=True, text=True,
                         timeout=60)
    if res.returncode:
        pytest.skip(f"OMSimulator does not start here (libicu72 and libstdc++6 needed): {res.stderr.strip()[:300]}")
    return install


def _run(install: Path, archive: Path, stop: float, result: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(install / "bin" / "OMSimulator"), str(archive), f"--stopTime={stop!r}",
                           f"--resultFile={result}"], cwd=archive.parent, capture_output=True, text=True, timeout=600)


def _result(path: Path, prefix: str) -> dict[str, np.ndarray]:
    """OMSimulator's CSV as 'component.variable' -> values at t_k (the last row of each time)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    names, data = rows[0], np.array(rows[1:], dtype=float)
    keep = np.append(data[1:, 0] != data[:-1, 0], True)  # each time's last row: after the exchange
    return {n.removeprefix(prefix): data[keep, i] for i, n in enumerate(names)}


@pytest.fixture(scope="module")
def runs(omsimulator, fmu_dir, tmp_path_factory) -> dict:
    """Each archive exported, run by OMSimulator, and its result read."""
    out = {}
    for name in EVERY:
        folder = tmp_path_factory.mktemp(name)
        sc = scenario.load(name)
        archive = write_ssp(sc, folder / f"{name}.ssp", fmu_dir).path
        res = _run(omsimulator, archive, sc.duration, folder / "result.csv")
        out[name] = (sc, archive, res, folder / "result.csv")
    return out


@pytest.mark.parametrize("name", EVERY)
def test_omsimulator_imports_and_runs_the_archive_without_an_error(runs, name):
    sc, archive, res, result = runs[name]
    said = res.stdout + res.stderr
    assert res.returncode == 0, said[-3000:]
    assert [line for line in said.splitlines() if line.startswith(("error", "warning:   [")) and
            "schema file" not in line] == [], said[-3000:]
    values = _result(result, f"{sc.name}.{sc.name}.")
    assert values["time"][0] == 0.0 and abs(values["time"][-1] - sc.duration) < 1e-9
    assert values["time"].size == round(sc.duration / sc.step) + 1


@pytest.mark.parametrize("name", ARCHIVES)
def test_omsimulator_agrees_with_fmpy_under_the_same_exchange(runs, name, capsys):
    sc, archive, res, result = runs[name]
    assert res.returncode == 0, (res.stdout + res.stderr)[-3000:]
    theirs = _result(result, f"{sc.name}.{sc.name}.")
    plants = [f"{n}.{v}" for n, e in sc.fmus.items() if e.model.startswith("ArmPlant")
              for v in ("theta", "theta1", "theta2") if f"{n}.{v}" in theirs]
    torques = [f"{n}.{v}" for n, e in sc.fmus.items() if e.model == "ArmController" for v in ("u",)
               if f"{n}.{v}" in theirs]
    assert plants and torques
    ours = simulate(str(archive), sc.step, sc.duration, plants + torques, exchange="feedthrough")
    with capsys.disabled():  # the figures the README quotes
        print(f"\nOMSimulator vs FMPy with its exchange, {name}: max |Δθ| "
              f"{max(float(np.max(np.abs(theirs[r] - ours[r]))) for r in plants):.2g} rad, max |Δu| "
              f"{max(float(np.max(np.abs(theirs[r] - ours[r]))) for r in torques):.2g} N·m", file=sys.stderr)
    for ref in plants:  # rad; the README says what was measured: rounding only (5.5e-12 rad in fig10 here)
        assert np.max(np.abs(theirs[ref] - ours[ref])) <= 1e-10, ref
    assert "(measured: below 1e−10 rad in all three, rounding apart)" in README
    for ref in torques:  # N·m, relative to the run's peak torque
        assert np.max(np.abs(theirs[ref] - ours[ref])) <= 1e-9 * max(1.0, np.max(np.abs(ours[ref]))), ref


@pytest.mark.parametrize("name", EVERY)
def test_armcosim_runs_the_archive_as_omsimulator_does_with_its_exchange(runs, name, tmp_path):
    """armcosim's own master under --algorithm jacobi-feedthrough (Jacobi steps, a plant's
    connected inputs set before its outputs are read): θ to rounding, u to 1e-9 of its peak. A
    controller's u is logged in the row of the step that computed it, OMSimulator's at the next
    communication point: one row apart. Every built-in scenario: the laws and the operator's
    target a scenario names travel as their Integer twins (law_code, target_code), which
    OMSimulator sets where it sets no String. A run armcosim stops (ESO diverges) is compared
    over the steps it logged."""
    from armcosim.cli import main
    from armcosim.mcaplog import read_log

    sc, archive, res, result = runs[name]
    assert res.returncode == 0, (res.stdout + res.stderr)[-3000:]
    theirs = _result(result, f"{sc.name}.{sc.name}.")
    code = main(["run", str(archive), "--algorithm", "jacobi-feedthrough", "-o", str(tmp_path), "--no-report"])
    log = read_log(tmp_path / f"{sc.name}.mcap")
    assert code == (0 if log.metadata["result"]["completed"] == "true" else 1)
    assert log.time("plant").size > 1000
    assert log.info["algorithm"] == "jacobi-feedthrough" and log.metadata["result"]["loop"] == "python"
    compared = 0
    for fmu, entry in sc.fmus.items():
        for field in log.topics[fmu]:
            ref = f"{fmu}.{field}"
            if field == "time" or ref not in theirs or log.fields(fmu)[field].causality != "output":
                continue
            ours = log.signal(ref)
            n = ours.size
            if entry.model.startswith("ArmPlant"):
                assert np.max(np.abs(ours - theirs[ref][:n])) <= 1e-10 * max(1.0, np.max(np.abs(ours))), ref
            elif entry.model == "ArmController":
                assert np.max(np.abs(ours - theirs[ref][1:n + 1])) <= 1e-9 * max(1.0, np.max(np.abs(ours))), ref
            compared += 1
    assert compared >= 10


def test_how_far_omsimulator_is_from_a_jacobi_master(runs, capsys):
    """The number the README quotes: max |Δθ| of OMSimulator against a Jacobi master (FMPy's
    simulate_ssp algorithm, which armcosim's Jacobi run of the archive equals to 1e-12)."""
    gaps = {}
    for name in ARCHIVES:
        sc, archive, res, result = runs[name]
        theirs = _result(result, f"{sc.name}.{sc.name}.")
        plants = [f"{n}.theta" for n, e in sc.fmus.items() if e.model == "ArmPlant"] or \
            [f"{n}.theta1" for n, e in sc.fmus.items() if e.model == "ArmPlant2Dof"]
        jacobi = simulate(str(archive), sc.step, sc.duration, plants)
        gaps[name] = max(float(np.max(np.abs(theirs[r] - jacobi[r]))) for r in plants)
    with capsys.disabled():
        print("\nOMSimulator vs a Jacobi master, max |Δθ| (rad): "
              + ", ".join(f"{n} {g:.2g}" for n, g in gaps.items()), file=sys.stderr)
    # the exchange is the whole difference: it is small beside the motion, and not zero
    assert all(1e-6 < g < 0.05 for g in gaps.values()), gaps
    check(r"OMSimulator's θ differs by {n} rad \(fig10\), {n} \(fig12_proposed\) and {n}\s+\(fig14_2dof\)",
          gaps["fig10"], gaps["fig12_proposed"], gaps["fig14_2dof"])


def test_the_controller_and_plant_wired_by_hand_through_the_capi(omsimulator, fmu_dir, tmp_path):
    """OMSimulator's Python API (capi.py, ctypes over libOMSimulator): a weakly coupled system,
    the two native FMUs, three connections, the plant started at 0.1 rad; the same pair in an
    archive under FMPy with the same exchange gives the same θ."""
    script = tmp_path / "wire.py"
    script.write_text(f'''
import sys
sys.path.insert(0, {str(next(omsimulator.glob("lib/*/OMSimulator")).parent)!r})
from OMSimulator.capi import capi, Status
c = capi()
ok = [c.newModel("pair"), c.addSystem("pair.root", 1),
      c.addSubModel("pair.root.plant", {str(fmu_dir / "ArmPlant.fmu")!r}),
      c.addSubModel("pair.root.controller", {str(fmu_dir / "ArmController.fmu")!r}),
      c.addConnection("pair.root.plant.theta_meas", "pair.root.controller.theta_meas"),
      c.addConnection("pair.root.plant.tau_meas", "pair.root.controller.tau_meas"),
      c.addConnection("pair.root.controller.u", "pair.root.plant.u"),
      c.setFixedStepSize("pair.root", 0.001), c.setStopTime("pair", 2.0),
      c.setResultFile("pair", {str(tmp_path / "pair.csv")!r}), c.instantiate("pair"),
      c.setReal("pair.root.plant.theta0", 0.1), c.setBoolean("pair.root.plant.linear", True),
      c.initialize("pair"), c.simulate("pair"), c.terminate("pair"), c.delete("pair")]
print([s.name for s in ok])
''')
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == str(["ok"] * 17), res.stdout[-2000:]
    theirs = _result(tmp_path / "pair.csv", "pair.root.")

    pair = tmp_path / "pair.toml"
    pair.write_text('name = "pair"\nduration = 2.0\nalgorithm = "jacobi"\n'
                    '[fmus.plant]\nmodel = "ArmPlant"\nparameters = { linear = true, theta0 = 0.1 }\n'
                    '[fmus.controller]\nmodel = "ArmController"\n'
                    '[[connections]]\nfrom = "plant.theta_meas"\nto = "controller.theta_meas"\n'
                    '[[connections]]\nfrom = "plant.tau_meas"\nto = "controller.tau_meas"\n'
                    '[[connections]]\nfrom = "controller.u"\nto = "plant.u"\n')
    archive = write_ssp(scenario.load(pair), tmp_path / "pair.ssp", fmu_dir).path
    ours = simulate(str(archive), 1e-3, 2.0, ["plant.theta"], exchange="feedthrough")
    assert theirs["plant.theta"][0] == 0.1 and np.max(np.abs(theirs["plant.theta"])) > 0.01
    assert np.max(np.abs(theirs["plant.theta"] - ours["plant.theta"])) <= 1e-9
