"""The two-joint plant FMU (Fig. 8 right, Fig. 14): coupled links, load at the end, via pythonfmu."""

from __future__ import annotations

import math
from dataclasses import fields

from pythonfmu import Fmi2Causality, Integer
from pythonfmu.enums import Fmi2Variability

from armcosim.runtime.fmi_base import GuardedSlave
from armcosim.runtime.plant.arm import Arm2Dof, Arm2Params
from armcosim.runtime.plant.sensors import quantise

PAR, OUT = Fmi2Causality.parameter, Fmi2Causality.output

PARAM_INFO = {
    "m": ("kg.m2", "each joint's own inertia about its axis (Table I)"),
    "b": ("N.m.s/rad", "viscous damping of each joint"),
    "k": ("N.m/rad", "gravity stiffness of each link, m̃ g lc"),
    "lc": ("m", "centre of mass of each link from its joint"),
    "link1": ("m", "length of link 1 (shoulder to elbow)"),
    "link2": ("m", "length of link 2 (elbow to load)"),
    "load_mass": ("kg", "point load at the end of link 2"),
    "coulomb": ("N.m", "Coulomb friction level per joint"),
    "stribeck": ("N.m", "static friction level per joint"),
    "v_stribeck": ("rad/s", "Stribeck velocity"),
    "v_smooth": ("rad/s", "velocity scale of the smooth sign"),
    "torque_limit": ("N.m", "motor torque limit per joint (0 = none)"),
    "theta1_0": ("rad", "initial angle of joint 1"),
    "theta2_0": ("rad", "initial angle of joint 2 (relative)"),
}


class ArmPlant2Dof(GuardedSlave):
    """The 2-DOF plant FMU's slave: the coupled joints of Fig. 8 with their sensors."""
    author = "armcosim"
    description = "Two-joint robot arm with the load at the end of link 2; sensors included"
    output_dependencies = {"tau1_meas": ("tau1",), "tau2_meas": ("tau2",)}  # the torque sensors

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params = Arm2Params()
        self.encoder_resolution = 0.0
        self.arm: Arm2Dof | None = None
        for name, (unit, desc) in PARAM_INFO.items():
            self.add_real(name, unit, PAR, desc, getter=lambda n=name: getattr(self.params, n),
                          setter=lambda v, n=name: self._set(n, v))
        self.register_variable(Integer("substeps", causality=PAR, variability=Fmi2Variability.fixed,
                                       description="RK4 sub-steps per communication step",
                                       getter=lambda: self.params.substeps,
                                       setter=lambda v: self._set("substeps", int(v))))
        self.add_real("encoder_resolution", "rad", PAR, "encoder quantum at each joint (0 = ideal)",
                      getter=lambda: self.encoder_resolution, setter=self._set_resolution)
        units = {"u": "N.m", "tau": "N.m", "tau_rate": "N.m/s", "d": "N.m", "noise_torque": "N.m"}
        for name in (f"{n}{j}" for n in units for j in (1, 2)):
            self.add_input(name, units[name[:-1]], f"{name[:-1]} at joint {name[-1]} (see the 1-DOF plant)")
        for j in (0, 1):
            for i, (name, unit, desc) in enumerate((
                    (f"theta{j + 1}", "rad", f"true angle of joint {j + 1}"),
                    (f"omega{j + 1}", "rad/s", f"true velocity of joint {j + 1}"),
                    (f"theta{j + 1}_meas", "rad", f"encoder reading of joint {j + 1}"),
                    (f"tau{j + 1}_meas", "N.m", f"torque-sensor reading at joint {j + 1}"),
                    (f"u{j + 1}_applied", "N.m", f"torque applied at joint {j + 1}"))):
                self.add_real(name, unit, OUT, desc, getter=lambda k=5 * j + i: self.output_list()[k])

    output_order = tuple(f"{n}{j}{s}" for j in (1, 2) for n, s in (("theta", ""), ("omega", ""), ("theta", "_meas"),
                                                                    ("tau", "_meas"), ("u", "_applied")))

    def output_list(self) -> list:
        """All outputs, in ``output_order`` (before initialisation: the initial angles, at rest)."""
        arm, r = self.arm, self.encoder_resolution
        q = (arm.q1, arm.q2) if arm else (self.params.theta1_0, self.params.theta2_0)
        w = (arm.w1, arm.w2) if arm else (0.0, 0.0)
        applied = arm.applied if arm else (0.0, 0.0)
        out = []
        for j in (0, 1):
            out += [q[j], w[j], quantise(q[j], r), self.inp[f"tau{j + 1}"], applied[j]]
        return out

    def _set(self, name: str, v) -> None:
        if self.guard_parameter(name, float(v)):
            kind = {f.name: f.type for f in fields(Arm2Params)}[name]
            setattr(self.params, name, v if kind == "int" else float(v))

    def _set_resolution(self, v: float) -> None:
        if self.guard_parameter("encoder_resolution", v):
            self.encoder_resolution = float(v)

    def initialise(self) -> None:
        """Check the encoder and build the two-joint arm at its initial angles (the arm checks its own
        parameters), as the 1-DOF plant does."""
        if not (math.isfinite(self.encoder_resolution) and self.encoder_resolution >= 0):
            raise ValueError(f"encoder_resolution = {self.encoder_resolution!r}: must be finite and >= 0")
        self.arm = Arm2Dof(self.params)  # starts at theta1_0, theta2_0

    def step(self, current_time: float, step_size: float) -> bool:
        """Integrate both joints over the step on their held inputs; a non-finite input fails the step, state kept."""
        bad = [n for n, v in self.inp.items() if not math.isfinite(v)]
        if bad:
            return self.fail(f"t = {current_time:.6f} s: non-finite input {', '.join(bad)}; state kept")
        i = self.inp
        self.arm.step([i["u1"], i["u2"]], [i["tau1"], i["tau2"]],
                      [i["d1"] + i["noise_torque1"], i["d2"] + i["noise_torque2"]], step_size,
                      [i["tau_rate1"], i["tau_rate2"]])
        if not all(math.isfinite(x) for x in self.arm.x):
            return self.fail(f"t = {current_time + step_size:.6f} s: the arm state diverged (non-finite)")
        return True
