"""The native FMUs in ecos (Vico/ecos, C++, through ecospy): it loads them with its own FMI
loader and no Python in their way, connects them and steps them itself, and its run reproduces
armcosim's master run of the same loop (Jacobi order, as ecos transfers values after each step)."""

from __future__ import annotations

import numpy as np
import pytest
from loop_scenario import write_loop

from armcosim import scenario
from armcosim.cosim import master
from armcosim.mcaplog import read_log

try:
    from ecospy import EcosSimulation, EcosSimulationStructure
except (ImportError, OSError) as exc:  # its library needs libtbb.so.12 (Debian: apt-get install libtbb12)
    pytest.skip(f"ecospy cannot be loaded: {exc} (pip install ecospy; apt-get install libtbb12)",
                allow_module_level=True)

STEPS = 500
PUSH = '{ kind = "constant", value = 5.0 }'


def _ecos_run(natives) -> dict[str, np.ndarray]:
    """The controller-plant loop built with ecos' own calls: θ and u at t_k, k = 0..STEPS−1."""
    structure = EcosSimulationStructure()
    structure.add_model("controller", str(natives["ArmController"]))
    structure.add_model("plant", str(natives["ArmPlant"]))
    for src, dst in (("plant.theta_meas", "controller.theta_meas"), ("plant.tau_meas", "controller.tau_meas"),
                     ("controller.u", "plant.u")):
        structure.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))  # ecos: instance::variable
    structure.add_parameter_set("initial", {"plant::linear": True, "plant::tau": 5.0})
    out = {"plant.theta": [], "controller.u": [], "plant.u": []}
    with EcosSimulation(structure=structure, step_size=1e-3) as sim:
        sim.init(parameter_set="initial")
        for _ in range(STEPS):
            for ref in out:
                out[ref].append(sim.get_real(ref.replace(".", "::")))
            sim.step()
        sim.terminate()
    return {ref: np.array(v) for ref, v in out.items()}


def test_ecos_runs_the_native_fmus_as_the_master_does(natives, fmu_dir, tmp_path):
    path = write_loop(tmp_path, name="constant_push", duration=STEPS * 1e-3, algorithm="jacobi", design="",
                      rate="", extra="", human=PUSH)
    log = read_log(master.run(scenario.load(path), tmp_path, fmu_dir).log_path)
    theta = log.signal("plant.theta")
    assert theta.size == STEPS and theta[-1] > 0.3  # the arm moves (τ = 5 N·m towards τ / kd = 2.5 rad)
    other = _ecos_run(natives)
    assert np.max(np.abs(other["plant.theta"] - theta)) <= 1e-9
    # ecos reads a step's outputs after the step: the controller's u at t_k is the one it computed at t_(k−1)
    assert np.max(np.abs(other["controller.u"][1:] - log.signal("controller.u")[:-1])) <= 1e-9
