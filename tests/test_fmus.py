"""The FMUs as other FMI tools see them: valid, self-contained, refusing bad calls without crashing."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from drive import Driver

from armcosim.builder.pythonfmu import FMUS, fmu_file, fmu_path, is_stale, validate
from armcosim.cosim.fmu_instance import FmuInstance
from armcosim.cosim.instance import FmuCallError


def test_fmpy_validation_reports_no_problem(fmu_dir):
    for spec in FMUS:
        assert validate(fmu_path(fmu_dir, spec)) == []
        assert not is_stale(fmu_dir, spec)


# an ArmSignal drives whatever a scenario connects it to (a torque, an angle): any one unit, "1"
# included, is wrong for most of its uses, and OMSimulator refused every such connection
UNITLESS = {("ArmSignal", name) for name in ("x", "link_in", "value", "rate", "state_amplitude")}


def test_every_variable_has_a_description_and_every_real_a_declared_unit(fmu_dir):
    for spec in FMUS:
        with zipfile.ZipFile(fmu_path(fmu_dir, spec)) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
        units = {u.get("name") for u in root.iter("Unit")}
        for sv in root.iter("ScalarVariable"):
            assert sv.get("description"), sv.get("name")
            real = sv.find("Real")
            if real is not None and (spec.model, sv.get("name")) not in UNITLESS:
                assert real.get("unit") in units, sv.get("name")
            elif real is not None:  # the signal source's: the unit of what it is connected to, so none
                assert real.get("unit") is None, sv.get("name")
        # pythonfmu writes no InitialUnknowns: every output must then be initial="exact" (FMI 2.0, 2.2.8)
        for sv in root.iter("ScalarVariable"):
            if sv.get("causality") == "output":
                assert sv.get("initial") == "exact", sv.get("name")


def test_bundled_packages_have_unique_names(fmu_dir):
    names = []
    for spec in FMUS:
        with zipfile.ZipFile(fmu_path(fmu_dir, spec)) as z:
            names.append(json.loads(z.read("resources/build_info.json"))["package"])
    assert len(set(names)) == len(names)


CLEAN = textwrap.dedent('''
    import importlib.abc, importlib.machinery, json, os, sys
    BLOCK = {"scipy", "control", "slycot", "cvxpy", "armcosim", "mcap", "matplotlib", "pythonfmu", "dask"}

    class Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            top = name.split(".")[0]
            if top not in BLOCK:
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path)
            if top == "pythonfmu" and spec is not None and "/resources/" in (spec.origin or ""):
                return spec  # the copy bundled inside the FMU
            raise ModuleNotFoundError(f"{name} is not available in a clean Python")

    sys.meta_path.insert(0, Blocker())
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def load(path, name):
        md = read_model_description(path)
        f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        f.instantiate()
        return f, {v.name: v.valueReference for v in md.modelVariables}

    c, cv = load(sys.argv[1], "c")
    p, pv = load(sys.argv[2], "p")
    p.setBoolean([pv["linear"]], [True])
    for f in (c, p):
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
    h, out = 1e-3, []
    for k in range(2000):
        tau = 10 * np.sin(np.pi * k * h)
        p.setReal([pv["tau"]], [tau])
        th, tm = p.getReal([pv["theta_meas"], pv["tau_meas"]])
        c.setReal([cv["theta_meas"], cv["tau_meas"]], [th, tm])
        c.doStep(k * h, h)
        u = c.getReal([cv["u"]])[0]
        p.setReal([pv["u"]], [u])
        p.doStep(k * h, h)
        out.append(th)
    print(json.dumps({"theta": out, "modules": sorted(m for m in sys.modules if m.split(".")[0] in BLOCK)}))
    # leave as the armcosim command does (README: pythonfmu's libraries can corrupt the heap while
    # the interpreter finalises, "corrupted double-linked list", about 1 exit in 330)
    sys.stdout.flush()
    os._exit(0)
''')


def test_fmus_run_in_a_clean_python_with_fmpy_and_numpy_only(fmu_dir, tmp_path):
    script = tmp_path / "clean.py"
    script.write_text(CLEAN)
    ctrl = str(fmu_path(fmu_dir, FMUS[0]))
    plant = str(fmu_path(fmu_dir, FMUS[1]))
    res = subprocess.run([sys.executable, str(script), ctrl, plant], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["modules"] == ["pythonfmu"] or all(m.startswith("pythonfmu") for m in data["modules"])
    # the same loop in process with the plain laws
    from armcosim.runtime.laws import make_law
    from armcosim.runtime.plant.arm import Arm1Dof, ArmParams

    law, arm = make_law("complementary", {}), Arm1Dof(ArmParams(linear=True))
    ref = []
    for k in range(2000):
        tau = 10 * np.sin(np.pi * k * 1e-3)
        ref.append(arm.theta)
        arm.step(law.step(arm.theta, tau, True), tau, 0.0, 1e-3)
    assert np.max(np.abs(np.array(data["theta"]) - ref)) < 1e-12


def _controller(fmus, name="c"):
    return FmuInstance(fmus["ArmController"], name)


def test_do_step_before_initialisation_is_refused_with_a_message(kind_fmus):
    c = _controller(kind_fmus)
    with pytest.raises(FmuCallError, match="initialise the FMU first"):
        Driver(c).step(0.0, 1e-3)
    c.close()


def test_nan_input_returns_an_error_status_and_a_logged_message(kind_fmus):
    c = _controller(kind_fmus)
    c.initialise(0.0, 1.0)
    inp, out = c.port(["theta_meas", "tau_meas"]), c.port(["u"])
    with pytest.raises(FmuCallError, match="non-finite input"):
        Driver(c).exchange(inp, [float("nan"), 0.0], out, 0.0, 1e-3)
    c.close()


def test_out_of_range_parameters_fail_initialisation_with_the_parameter_named(kind_fmus):
    c = _controller(kind_fmus)
    c.set_start({"md": -1.0})
    with pytest.raises(FmuCallError, match="md = -1"):
        c.initialise(0.0, 1.0)
    c.close()
    p = FmuInstance(kind_fmus["ArmPlant"], "p")
    with pytest.raises(FmuCallError, match="must be finite"):
        p.set_start({"b": float("inf")})
    p.close()


def test_parameters_cannot_change_after_initialisation(kind_fmus):
    c = _controller(kind_fmus)
    c.initialise(0.0, 1.0)
    with pytest.raises(FmuCallError, match="fixed parameter"):
        c.set_value("K3", 2.0)
    c.close()


def test_real_values_come_in_the_order_asked_and_outputs_cannot_be_set(kind_fmus):
    # the slaves answer their outputs from one list on the hot path; any other request, in any
    # order and mixed with parameters, goes through the getters and must give the same values
    p = FmuInstance(kind_fmus["ArmPlant"], "p")
    p.set_start({"linear": True, "theta0": 0.25, "omega0": -0.5, "tau_offset": 0.125})
    d = Driver(p)
    p.fmu.setupExperiment(startTime=0.0, stopTime=1.0)
    p.fmu.enterInitializationMode()  # values are readable from here on (FMI 2.0's state table)
    assert d.read(p.port(["omega", "b", "theta"])) == [-0.5, 7.232, 0.25]
    p.fmu.exitInitializationMode()
    inputs, outputs = p.port(["tau", "u"]), p.port(["theta", "omega", "theta_meas", "tau_meas", "u_applied"])
    theta, omega, theta_meas, tau_meas, u_applied = d.exchange(inputs, [2.0, 3.0], outputs, 0.0, 1e-3)
    mixed = d.read(p.port(["u_applied", "m", "tau_meas", "theta", "theta"]))
    assert mixed == [u_applied, 1.2, tau_meas, theta, theta]
    assert (theta_meas, tau_meas, u_applied) == (theta, 2.125, 3.0) and theta != 0.25
    p.close()


def test_a_bad_value_reference_is_an_error_not_a_crash(kind_fmus):
    # logged as an error (pythonfmu's exception path would leave the instance with freed objects);
    # the instance then refuses to step, naming the first error, and can still be freed
    p = FmuInstance(kind_fmus["ArmPlant"], "p")
    p.initialise(0.0, 1.0)
    d = Driver(p)
    with pytest.raises(FmuCallError, match="theta cannot be set"):
        d.write(p.port(["theta"]), [0.0])
    bogus = p.port(["theta"])
    bogus.vr[:] = 9999
    with pytest.raises(FmuCallError, match="valueReference 9999 is not a variable of type Real"):
        d.read(bogus)
    assert np.isnan(d.row[0, 32])
    with pytest.raises(FmuCallError, match=r"refused: the FMU failed earlier \(fmi2SetReal: theta cannot be set"):
        d.step(0.0, 1e-3)
    p.close()


def test_two_controller_instances_in_one_process_stay_independent(kind_fmus):
    a, b = _controller(kind_fmus, "a"), _controller(kind_fmus, "b")
    b.set_start({"K3": 0.0})
    for inst in (a, b):
        inst.initialise(0.0, 1.0)
    ia, oa = a.port(["theta_meas", "tau_meas"]), a.port(["u", "theta_d"])
    ib, ob = b.port(["theta_meas", "tau_meas"]), b.port(["u", "theta_d"])
    da, db = Driver(a), Driver(b)
    ua = da.exchange(ia, [0.0, 5.0], oa, 0.0, 1e-3)
    ub = db.exchange(ib, [0.0, 5.0], ob, 0.0, 1e-3)
    assert ua[0] == pytest.approx(20.0) and ub[0] == pytest.approx(0.0)  # u3 = K3 τ
    for k in range(1, 100):
        ua = da.exchange(ia, [0.0, 5.0], oa, k * 1e-3, 1e-3)
    ub = db.exchange(ib, [0.0, 5.0], ob, 1e-3, 1e-3)
    assert ua[1] > 10 * ub[1] > 0  # a's desired model advanced 100 samples, b's 2
    a.close()
    b.close()


def test_a_design_json_sets_the_controller_gains(kind_fmus, tmp_path):
    from armcosim.cli import main

    design = tmp_path / "case2.json"
    assert main(["design", "--ratios", "0.1", "0.5", "0.5", "--feedforward", "optimal", "-o", str(design)]) == 0
    K3 = json.loads(design.read_text())["gains"]["K3"]
    c = _controller(kind_fmus)
    c.set_start({"design_file": str(design)})
    c.initialise(0.0, 1.0)
    inp, out = c.port(["theta_meas", "tau_meas"]), c.port(["u", "u3"])
    u3 = Driver(c).exchange(inp, [0.0, 2.0], out, 0.0, 1e-3)[1]
    assert u3 == pytest.approx(K3 * 2.0, rel=1e-12) and K3 == pytest.approx(5.404, abs=1e-3)
    c.close()


def test_fmpy_simulate_fmu_drives_the_plant_fmu_alone(fmu_dir):
    """A tool other than our master: fmpy's own simulate_fmu with an input table."""
    import control as ct
    from fmpy import simulate_fmu

    t = np.array([0.0, 6.0])
    signals = np.array(list(zip(t, [3.0, 3.0], strict=True)), dtype=[("time", np.float64), ("u", np.float64)])
    res = simulate_fmu(str(fmu_path(fmu_dir, FMUS[1])), start_time=0.0, stop_time=5.0, step_size=1e-3,
                       output_interval=1e-3, start_values={"linear": True}, input=signals,
                       output=["theta", "omega"])
    sys = ct.ss([[0, 1], [-10 / 1.2, -7.232 / 1.2]], [[0], [1 / 1.2]], [[1, 0]], 0)
    ref = ct.forced_response(sys, res["time"], 3.0 * np.ones_like(res["time"])).outputs
    assert np.max(np.abs(res["theta"] - ref)) < 1e-6
    assert res["theta"][-1] == pytest.approx(0.3, rel=0.01)  # θ(∞) = u / k


ODD_CHARACTERS = "@ü#%?'\";,$![+&=日 "
UNDER_ODD_TMPDIR = """
import sys, tempfile
from pathlib import Path
from armcosim import scenario
from armcosim.cosim import master
sc = scenario.load(sys.argv[1])
for i, char in enumerate(sys.argv[3]):
    odd = Path(sys.argv[2]) / f"tmp{char}dir"
    odd.mkdir()
    tempfile.tempdir = str(odd)  # as TMPDIR would set it
    res = master.run(sc, odd.parent / "o", sys.argv[4], log_name=f"{i}.mcap")
    left = [p.name for p in odd.iterdir()]
    print(repr(char), res.steps, res.completed, left)
"""


def test_a_run_under_a_temp_folder_that_needs_percent_encoding_works_and_leaves_nothing(fmu_dir, tmp_path):
    """pythonfmu decodes no URI escape but %20 and crashed its host (rc 139) on the rest: the master
    unpacks where no escape is needed, and removes what it unpacked. One process for every
    character, so that a crash shows as its return code."""
    import subprocess
    import sys

    from loop_scenario import write_loop

    script = tmp_path / "odd.py"
    script.write_text(UNDER_ODD_TMPDIR)
    scenario_file = write_loop(tmp_path, duration=0.2)
    res = subprocess.run([sys.executable, str(script), str(scenario_file), str(tmp_path), ODD_CHARACTERS,
                          str(fmu_dir)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-800:]
    lines = res.stdout.strip().splitlines()
    assert lines == [f"{char!r} 200 True []" for char in ODD_CHARACTERS]


def test_instances_leave_sys_path_as_they_found_it_and_share_one_unpacked_copy(fmu_dir):
    import sys

    from armcosim.cosim import fmu_instance

    before_path = list(sys.path)
    for i in range(20):
        for model in FMUS:
            inst = FmuInstance(fmu_path(fmu_dir, model), f"i{i}")
            inst.close()
    assert sys.path == before_path
    python = str((fmu_dir / "python").resolve()) + "/"
    folders = {v for k, v in fmu_instance._UNPACKED.items() if k.startswith(python)}
    assert len(folders) == len(FMUS)  # one copy per FMU for the whole process, so one library each


@pytest.mark.parametrize("entry", [["-m", "armcosim", "run"], ["-c", "import sys; from armcosim.cli import main; "
                                                                     "sys.exit(main(['run'] + sys.argv[1:]))"]])
def test_a_process_removes_what_it_unpacked(fmu_dir, tmp_path, entry):
    """The console entry (which skips finalisation) and a plain Python exit (atexit) both clean up."""
    import os
    import subprocess
    import sys

    from loop_scenario import write_loop

    own_tmp = tmp_path / "tmp"
    own_tmp.mkdir()
    res = subprocess.run([sys.executable, *entry, str(write_loop(tmp_path, duration=0.1)), "-o", str(tmp_path / "o"),
                          "--fmus", str(fmu_dir), "--no-report"], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "TMPDIR": str(own_tmp)})
    assert res.returncode == 0, res.stderr[-500:]
    assert list(own_tmp.iterdir()) == []


def _fmutool_check(path) -> str:
    """fmu-manipulation-toolbox's conformity and semantic checks of one FMU, as its CLI prints them."""
    import shutil

    tool = shutil.which("fmutool", path=str(Path(sys.executable).parent)) or shutil.which("fmutool")
    if tool is None:
        pytest.skip("fmutool is not installed (pip install fmu-manipulation-toolbox; it is in the test extra)")
    res = subprocess.run([tool, "-input", str(path), "-check"], capture_output=True, text=True, timeout=120)
    return res.stdout + res.stderr


def test_fmutool_finds_no_problem_in_any_fmu_of_either_kind(kind_fmus):
    for model, path in kind_fmus.items():
        out = _fmutool_check(path)
        assert "compliant with FMI-2.0" in out and "No semantic error" in out, (model, out[-600:])
        assert "ERROR" not in out, (model, out[-600:])
        assert validate(path) == [], model  # and fmpy's own validation


def test_fmutool_does_find_a_broken_model_description(kind_fmus, tmp_path):
    """The check above can fail: one causality misspelt is reported as an error."""
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(kind_fmus["ArmPlant"]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'causality="input"', b'causality="inputt"', 1)
            dst.writestr(item, data)
    out = _fmutool_check(broken)
    assert "unknown causality 'inputt'" in out and "ERROR" in out


def test_a_killed_process_leaves_its_scratch_folder_to_the_next_armcosim_process(tmp_path):
    """A process killed before it could clean up (a Dask worker stopped by a signal) leaves its
    folder; the next process that makes one removes every folder whose process is gone."""
    import os

    own_tmp = tmp_path / "tmp"
    own_tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(own_tmp)}
    killed = subprocess.run([sys.executable, "-c", "import os, signal; from armcosim.filesystem import scratch; "
                             "print(scratch.folder(), flush=True); os.kill(os.getpid(), signal.SIGKILL)"],
                            capture_output=True, text=True, env=env, timeout=60)
    assert killed.returncode == -9
    left = Path(killed.stdout.strip())
    assert left.parent == own_tmp and left.is_dir()
    (left / "ArmPlant-x").mkdir()  # as an unpacked FMU would be
    res = subprocess.run([sys.executable, "-c", "from armcosim.filesystem import scratch; print(scratch.folder())"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode == 0, res.stderr
    assert list(own_tmp.iterdir()) == []  # the stale one swept, its own removed at exit
    other_host = own_tmp / "armcosim-p999999-elsewhere-abc123"  # a container's, sharing the folder
    other_host.mkdir()
    res = subprocess.run([sys.executable, "-c", "from armcosim.filesystem import scratch; scratch.folder()"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode == 0 and list(own_tmp.iterdir()) == [other_host]  # another host's is left alone


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_a_campaign_leaves_nothing_of_armcosim_in_the_temp_folder(fmu_dir, tmp_path, engine):
    """The client's and the workers' unpacked FMUs, and on Dask the bundles the workers were sent
    (Dask's own dask-scratch-space is Dask's)."""
    import os

    from loop_scenario import write_loop

    own_tmp = tmp_path / "tmp"
    own_tmp.mkdir()
    path = write_loop(tmp_path, name="mini", duration=0.2, seed=3, noise=1e-10, design="", rate="")
    res = subprocess.run([sys.executable, "-m", "armcosim", "campaign", str(path), "--monte-carlo", "4",
                          "--workers", "2", "--engine", engine, "-o", str(tmp_path / "c"), "--fmus", str(fmu_dir)],
                         capture_output=True, text=True, timeout=300, env={**os.environ, "TMPDIR": str(own_tmp)})
    assert res.returncode == 0, res.stderr[-800:]
    assert [p.name for p in own_tmp.iterdir() if p.name.startswith("armcosim")] == []


def _response(fmus, model: str, starts: dict) -> list[float]:
    """The model's output over 200 steps of 1 ms from the same inputs (a sine angle, a push)."""
    inst = FmuInstance(fmus[model], "twin")
    inst.set_start(starts)
    inst.initialise(0.0, 1.0)
    names = ["theta_meas", "tau_meas"] if model == "ArmController" else ["theta"]
    out = inst.port(["u"] if model == "ArmController" else ["tau"])
    drive, got = Driver(inst), []
    for k in range(200):
        t = k * 1e-3
        got += drive.exchange(inst.port(names), [0.2 * np.sin(3 * t), 2.0][:len(names)], out, t, 1e-3)
    inst.close()
    return got


@pytest.mark.parametrize("model, twin, values", [("ArmController", "law", ("complementary", "pd", "nac", "tda", "eso")),
                                                 ("ArmOperator", "target", ("sine", "lift"))])
def test_a_string_parameters_integer_twin_sets_it_for_tools_without_strings(kind_fmus, model, twin, values):
    """OMSimulator sets no String parameter: law_code and target_code carry the choice as a
    number, in both kinds: each code runs exactly as its String does (and the choices differ);
    out of range it is refused, naming the range."""
    extra = {"lift_to": 0.5, "lift_duration": 0.1} if model == "ArmOperator" else {}
    by_string = [_response(kind_fmus, model, {twin: value, **extra}) for value in values]
    by_code = [_response(kind_fmus, model, {f"{twin}_code": code, **extra}) for code in range(len(values))]
    assert by_code == by_string
    assert len({tuple(r) for r in by_string}) == len(values)
    inst = FmuInstance(kind_fmus[model], "twin")
    with pytest.raises(FmuCallError, match=rf"{twin}_code = {len(values)}: allowed range is 0\.\.{len(values) - 1}"):
        inst.set_start({f"{twin}_code": len(values)})  # refused when set (native) or at initialisation
        inst.initialise(0.0, 1.0)
    inst.close()


@pytest.mark.parametrize("kind", ["python", "native"])
def test_a_freed_instance_leaves_its_fmpy_wrapper_to_the_next_instance_of_that_fmu(fmu_dir, natives, kind):
    """Making fmpy's wrapper binds every FMI function anew (3.4 ms; a campaign's every run made two):
    a freed instance's wrapper is reused by the next instance of the same FMU, which then runs
    exactly as a first instance does; two instances open at once have a wrapper each."""
    path = fmu_file(fmu_dir, "ArmPlant", "python") if kind == "python" else natives["ArmPlant"]

    def run(inst) -> list[float]:
        inst.set_start({"tau": 2.0})
        inst.initialise(0.0, 1.0)
        out = []
        for k in range(5):
            inst.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            out.append(inst.get_value("theta"))
        return out

    first = FmuInstance(path, "first")
    wrapper, reference = first.fmu, run(first)
    first.close()
    second = FmuInstance(path, "second")
    assert second.fmu is wrapper and second.fmu.instanceName == "second"
    other = FmuInstance(path, "other")  # opened while the second one is in use
    assert other.fmu is not wrapper
    assert run(second) == reference and run(other) == reference
    assert reference[-1] != 0.0  # the arm moved: the comparison compares something
    second.close()
    other.close()
