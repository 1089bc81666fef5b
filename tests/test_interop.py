"""The FMUs in another FMI tool: libcosim (Open Simulation Platform, C++, through libcosimpy) loads
them, connects them and steps them itself, wired by hand or from armcosim's SSP export; its runs
must reproduce armcosim's master.

libcosim's fixed-step algorithm transfers outputs after every step (Jacobi): the plant applies the
controller's u of the step before. It is compared with the master run with ``algorithm = "jacobi"``.
"""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from loop_scenario import write_loop

from armcosim import scenario
from armcosim.cosim import master
from armcosim.exchange.ssp_export import SSD, SSV, write_ssp
from armcosim.mcaplog import read_log

pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy has wheels for Linux x86_64 only")

STEPS = 500
SIGNALS = ("plant.theta", "plant.u", "controller.u", "controller.theta_d")
PUSH = '{ kind = "constant", value = 5.0 }'


def _observe(ex, idx: dict[str, int]) -> dict[str, np.ndarray]:
    """Run ``ex`` for STEPS steps of 1 ms; SIGNALS sampled at t_k = k ms, k = 0..STEPS−1."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    vr = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for name, i in idx.items()}
    observer = CosimObserver.create_time_series()
    ex.add_observer(observer)
    for ref in SIGNALS:
        name, var = ref.split(".")
        observer.start_time_series(idx[name], vr[name][var], CosimVariableType.REAL)
    assert ex.simulate_until(STEPS * 1_000_000)
    out = {}
    for ref in SIGNALS:
        name, var = ref.split(".")
        times, _, values = observer.time_series_real_samples(idx[name], vr[name][var], from_step=0,
                                                             sample_count=STEPS + 1)
        assert times[:3] == [0, 1_000_000, 2_000_000]
        out[ref] = np.array(values)
    return out


def libcosim_loop(controller, plant):
    """(execution, slave indices): the loop built with libcosim's own calls — the two FMU files, a
    linear plant pushed by a constant 5 N·m, the three connections."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(1_000_000)  # ns
    idx = {name: ex.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
           for name, path in (("controller", controller), ("plant", plant))}
    vr = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for name, i in idx.items()}
    ex.boolean_initial_value(idx["plant"], vr["plant"]["linear"], True)
    ex.real_initial_value(idx["plant"], vr["plant"]["tau"], 5.0)
    for src, dst in (("plant.theta_meas", "controller.theta_meas"), ("plant.tau_meas", "controller.tau_meas"),
                     ("controller.u", "plant.u")):
        (s, sv), (d, dv) = src.split("."), dst.split(".")
        assert ex.connect_real_variables(idx[s], vr[s][sv], idx[d], vr[d][dv]) == 0  # libcosim: 0 = success
    return ex, idx


def _wired_by_hand(fmu_dir) -> dict[str, np.ndarray]:
    """The loop built with libcosim's own calls, run and observed."""
    return _observe(*libcosim_loop(fmu_dir / "python" / "ArmController.fmu", fmu_dir / "python" / "ArmPlant.fmu"))


def _from_ssp(path) -> dict[str, np.ndarray]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(path))
    return _observe(ex, {s.name.decode(): s.index for s in ex.slave_infos()})


def _assert_same_run(log, other) -> None:
    theta = log.signal("plant.theta")
    assert theta.size == STEPS and other["plant.theta"].size >= STEPS
    assert np.max(np.abs(other["plant.theta"][:STEPS] - theta)) < 1e-12
    # libcosim samples a step's outputs and the inputs it applied at the end of the step: one later
    for ref in ("plant.u", "controller.u", "controller.theta_d"):
        ours = log.signal(ref)
        assert np.max(np.abs(other[ref][1:STEPS] - ours[:STEPS - 1])) < 1e-9, ref


def test_libcosim_runs_the_fmus_as_the_master_does(fmu_dir, tmp_path):
    # the FMUs' default gains (no design section), a constant push, no noise, libcosim's Jacobi order
    path = write_loop(tmp_path, name="constant_push", duration=STEPS * 1e-3, algorithm="jacobi", design="",
                      rate="", extra="", human=PUSH)
    log = read_log(master.run(scenario.load(path), tmp_path, fmu_dir).log_path)
    assert log.signal("plant.theta")[-1] > 0.3  # the arm moves (τ = 5 N·m towards τ / kd = 2.5 rad)
    _assert_same_run(log, _wired_by_hand(fmu_dir))


def test_libcosim_loads_the_ssp_export_with_the_designed_gains(fmu_dir, tmp_path):
    # a design unlike the FMUs' defaults: the run only matches if the SSP's parameter set is applied
    path = write_loop(tmp_path, name="ssp_push", duration=STEPS * 1e-3, algorithm="jacobi", rate="", extra="",
                      design='design = { ratios = [0.4, 0.3, 0.5], lqg = "optimal", regulator = "synthesize" }',
                      human=PUSH)
    sc = scenario.load(path)
    export = write_ssp(sc, tmp_path / "ssp_push.ssp", fmu_dir)
    assert export.left_out == []  # the constant push is an ArmSignal component
    names = zipfile.ZipFile(export.path).namelist()
    assert sorted(names) == ["SystemStructure.ssd", "resources/ArmController.fmu", "resources/ArmPlant.fmu",
                            "resources/ArmSignal.fmu", "resources/armcosim-not-carried.txt",
                            "resources/armcosim-scenario.toml"]
    # the reference: armcosim's Jacobi run of the archive (the push is a source FMU there, one step
    # behind the injection as every FMU output is in a Jacobi master)
    from armcosim.cli import main

    assert main(["run", str(export.path), "-o", str(tmp_path / "archive"), "--algorithm", "jacobi",
                 "--no-report"]) == 0
    log = read_log(tmp_path / "archive" / "ssp_push.mcap")
    other = _from_ssp(export.path)
    _assert_same_run(log, other)
    defaults = _wired_by_hand(fmu_dir)
    assert np.max(np.abs(defaults["plant.theta"][:STEPS] - other["plant.theta"][:STEPS])) > 0.05


def test_the_ssp_export_of_fig10_carries_the_gains_and_what_drives_it(fmu_dir, tmp_path):
    sc = scenario.load("fig10")
    export = write_ssp(sc, tmp_path / "fig10.ssp", fmu_dir)
    root = ElementTree.fromstring(zipfile.ZipFile(export.path).read("SystemStructure.ssd"))
    ns = {"ssd": SSD, "ssv": SSV}
    values = {(comp.get("name"), par.get("name")): (par[0].tag.split("}")[1], par[0].get("value"))
              for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", ns)
              for par in comp.iterfind(".//ssv:Parameter", ns)}
    starts, _ = master.start_values(sc, None)
    for name in ("K2[1]", "K2[2]", "Af[1,2]", "Cf[3]", "K3"):
        kind, text = values[("controller", name)]
        assert kind == "Real" and float(text) == starts["controller"][name], name
    # the default law is left out, another one goes as its Integer twin: OMSimulator reads no ssv:String
    assert ("controller", "law") not in values and ("controller", "law_code") not in values
    nac = write_ssp(scenario.load("fig12_nac"), tmp_path / "nac.ssp", fmu_dir)
    text = zipfile.ZipFile(nac.path).read("SystemStructure.ssd").decode()
    law = ElementTree.fromstring(text).find(".//ssv:Parameter[@name='law_code']/ssv:Integer", {"ssv": SSV})
    assert "ssv:String" not in text and law.get("value") == "2"  # nac
    assert values[("plant", "linear")] == ("Boolean", "true")
    assert values[("disturbance", "state_sine")] == ("Boolean", "true")  # its 30 sin θ
    assert values[("disturbance", "state_amplitude")] == ("Real", "30.0")
    connections = {(c.get("startElement") + "." + c.get("startConnector"), c.get("endElement") + "." +
                    c.get("endConnector")) for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", ns)}
    assert connections >= {("human.value", "plant.tau"), ("human.rate", "plant.tau_rate"),
                           ("disturbance.value", "plant.d"), ("plant.theta", "disturbance.x"),
                           ("process_noise.value", "plant.noise_torque"),
                           ("controller_regulator_on.flag", "controller.regulator_on"),
                           ("plant.theta_meas", "controller_theta_meas_noise.link_in"),
                           ("controller_theta_meas_noise.value", "controller.theta_meas")}
    # every input listed is connected (fmpy's simulate_ssp miswires an unconnected one)
    listed = {(comp.get("name") + "." + c.get("name"))
              for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", ns)
              for c in comp.iterfind("ssd:Connectors/ssd:Connector", ns) if c.get("kind") == "input"}
    assert listed == {end for _, end in connections}
    assert len(export.left_out) == 1 and "Gauss-Seidel" in export.left_out[0]  # the algorithm alone


FORMAT_PROBE = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimSlave import CosimLocalSlave

log_output_level(CosimLogLevel.TRACE)
ex = CosimExecution.from_step_size(1_000_000)
i = ex.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[1], instance_name="controller"))
vr = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
ex.string_initial_value(i, vr["law"], sys.argv[2])
ok = ex.simulate_until(10_000_000)
print("simulated:", ok)
"""


@pytest.mark.parametrize("text", ["%s%n%s%s%s%s%s%s", "%999999999s%n", "100% %x %p %%"])
def test_a_user_string_with_printf_conversions_does_not_crash_libcosim(fmu_dir, tmp_path, text):
    """The controller logs the bad ``law`` it was given; libcosim formats log messages with printf,
    so an unescaped '%n' would write through a garbage pointer. It must fail the run, not the host."""
    import subprocess
    import sys

    script = tmp_path / "probe.py"
    script.write_text(FORMAT_PROBE)
    res = subprocess.run([sys.executable, str(script), str(fmu_dir / "python" / "ArmController.fmu"), text],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert "simulated: False" in res.stdout  # the FMU refused the law and the run
    assert f"law = '{text}'" in res.stdout + res.stderr  # libcosim printed the message, '%' intact


def test_the_archive_says_what_it_does_not_carry_and_names_its_parameter_set(fmu_dir, tmp_path):
    """What the terminal prints is in the archive too: a text file and the SSD's own annotation,
    with the name of the parameter set that holds every start value (ecos applies a set only by name)."""
    from armcosim.exchange.ssp_export import ARMCOSIM, NOT_CARRIED

    export = write_ssp(scenario.load("fig10"), tmp_path / "fig10.ssp", fmu_dir)
    assert any("Gauss-Seidel" in line for line in export.left_out)
    with zipfile.ZipFile(export.path) as z:
        text = z.read(NOT_CARRIED).decode().splitlines()
        root = ElementTree.fromstring(z.read("SystemStructure.ssd"))
    assert text[2:] == export.left_out and "'scenario'" in text[0]
    # beside OSP's, in the DefaultExperiment: OMSimulator refuses Annotations at the root
    own = root.find(f"{{{SSD}}}DefaultExperiment/{{{SSD}}}Annotations/*/{{{ARMCOSIM}}}Export")
    assert own.get("parameterSet") == "scenario" and own.get("notCarried") == NOT_CARRIED
    assert (own.get("stepSize"), own.get("algorithm"), own.get("seed")) == ("0.001", "gauss-seidel", "1")
    assert "step is 0.001 s" in text[0] and "40.0 s" in text[0]
    assert [e.text for e in own] == export.left_out
    sets = {p.get("name") for p in root.iter(f"{{{SSV}}}ParameterSet")}
    assert sets == {"scenario"}
