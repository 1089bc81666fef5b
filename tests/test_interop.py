"""The FMUs in another FMI tool: libcosim (Open Simulation Platform, C++, through libcosimpy) loads
them, connects them and steps them itself; its run must reproduce armcosim's master.

libcosim's fixed-step algorithm transfers outputs after every step (Jacobi): the plant applies the
controller's u of the step before. It is compared with the master run with ``algorithm = "jacobi"``.
"""

from __future__ import annotations

import numpy as np
import pytest
from loop_scenario import write_loop

from armcosim.orchestration import master, scenario
from armcosim.orchestration.mcaplog import read_log

libcosim = pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy has wheels for Linux x86_64 only")

STEPS = 500


def _libcosim_run(fmu_dir) -> dict[str, np.ndarray]:
    """The same system built and stepped by libcosim alone; samples at t_k = k ms, k = 0..STEPS−1."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(1_000_000)  # ns
    idx = {name: ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_dir / f"{model}.fmu"), instance_name=name))
           for name, model in (("controller", "ArmController"), ("plant", "ArmPlant"))}
    vr = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for name, i in idx.items()}
    ex.boolean_initial_value(idx["plant"], vr["plant"]["linear"], True)
    ex.real_initial_value(idx["plant"], vr["plant"]["tau"], 5.0)
    for src, dst in (("plant.theta_meas", "controller.theta_meas"), ("plant.tau_meas", "controller.tau_meas"),
                     ("controller.u", "plant.u")):
        (s, sv), (d, dv) = src.split("."), dst.split(".")
        assert ex.connect_real_variables(idx[s], vr[s][sv], idx[d], vr[d][dv]) == 0  # libcosim: 0 = success
    observer = CosimObserver.create_time_series()
    ex.add_observer(observer)
    signals = ("plant.theta", "plant.u", "controller.u", "controller.theta_d")
    for ref in signals:
        name, var = ref.split(".")
        observer.start_time_series(idx[name], vr[name][var], CosimVariableType.REAL)
    assert ex.simulate_until(STEPS * 1_000_000)
    out = {}
    for ref in signals:
        name, var = ref.split(".")
        times, _, values = observer.time_series_real_samples(idx[name], vr[name][var], from_step=0,
                                                             sample_count=STEPS + 1)
        assert times[:3] == [0, 1_000_000, 2_000_000]
        out[ref] = np.array(values)
    return out


def test_libcosim_runs_the_fmus_as_the_master_does(fmu_dir, tmp_path):
    # the FMUs' default gains (no design section), a constant push, no noise, libcosim's Jacobi order
    path = write_loop(tmp_path, name="constant_push", duration=STEPS * 1e-3, algorithm="jacobi", design="",
                      rate="", extra="", human='{ kind = "constant", value = 5.0 }')
    log = read_log(master.run(scenario.load(path), tmp_path, fmu_dir).log_path)
    other = _libcosim_run(fmu_dir)
    theta = log.signal("plant.theta")
    assert theta.size == STEPS and other["plant.theta"].size >= STEPS
    # the arm moves (τ = 5 N·m towards θ = τ / kd = 2.5 rad) and both tools agree on every sample
    assert theta[-1] > 0.3
    assert np.max(np.abs(other["plant.theta"][:STEPS] - theta)) < 1e-12
    # libcosim samples a step's outputs and the inputs it applied at the end of the step: one later
    for ref in ("plant.u", "controller.u", "controller.theta_d"):
        ours = log.signal(ref)
        assert np.max(np.abs(other[ref][1:STEPS] - ours[:STEPS - 1])) < 1e-9, ref
