"""The one-joint plant FMU: eq. (1) (or model (4) with ``linear``) with its sensors, via pythonfmu.

Inputs are held over each communication step, except the human torque, which may ramp with
``tau_rate`` (a first-order hold the master fills from its signal), so the plant sees a
continuous human torque while the digital controller samples it — the sampling effect is real.
``tau_meas`` is a direct feedthrough of ``tau`` (a torque sensor has no dynamics worth modelling
at 1 kHz) plus the sensor offset.
"""

from __future__ import annotations

import math
from dataclasses import fields

from pythonfmu import Boolean, Fmi2Causality, Integer
from pythonfmu.enums import Fmi2Variability

from armcosim.runtime.fmi_base import GuardedSlave
from armcosim.runtime.plant.arm import Arm1Dof, ArmParams
from armcosim.runtime.plant.sensors import quantise

PAR, OUT = Fmi2Causality.parameter, Fmi2Causality.output

PARAM_INFO = {
    "m": ("kg.m2", "robot inertia m1 (Table I)"),
    "b": ("N.m.s/rad", "viscous damping b"),
    "k": ("N.m/rad", "link gravity stiffness k = m̃1 g l1"),
    "load_mass": ("kg", "load mass m̃2 (nonlinear mode)"),
    "load_arm": ("m", "load position l2 (nonlinear mode)"),
    "load_inertia": ("kg.m2", "load inertia m2; < 0: point mass m̃2 l2²"),
    "coulomb": ("N.m", "Coulomb friction level (0 = none)"),
    "stribeck": ("N.m", "static (Stribeck) friction level (0 = none)"),
    "v_stribeck": ("rad/s", "Stribeck velocity"),
    "v_smooth": ("rad/s", "velocity scale of the smooth sign in the friction law"),
    "torque_limit": ("N.m", "motor torque limit at the joint (0 = none)"),
    "theta0": ("rad", "initial angle"),
    "omega0": ("rad/s", "initial velocity"),
}


class ArmPlant(GuardedSlave):
    """The 1-DOF plant FMU's slave: eq. (1) or (4) with the encoder and torque sensor."""
    author = "armcosim"
    description = "One-joint robot arm with load, eq. (1), or the linear model (4); sensors included"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params = ArmParams()
        self.encoder_resolution = 0.0
        self.tau_offset = 0.0
        self.arm: Arm1Dof | None = None
        for name, (unit, desc) in PARAM_INFO.items():
            self.add_real(name, unit, PAR, desc, getter=lambda n=name: getattr(self.params, n),
                          setter=lambda v, n=name: self._set(n, v))
        self.register_variable(Boolean("linear", causality=PAR, variability=Fmi2Variability.fixed,
                                       description="true: exactly model (4), m θ̈ + b θ̇ + k θ = u + τ + d",
                                       getter=lambda: self.params.linear,
                                       setter=lambda v: self._set("linear", bool(v))))
        self.register_variable(Integer("substeps", causality=PAR, variability=Fmi2Variability.fixed,
                                       description="RK4 sub-steps per communication step (nonlinear mode)",
                                       getter=lambda: self.params.substeps,
                                       setter=lambda v: self._set("substeps", int(v))))
        self.add_real("encoder_resolution", "rad", PAR, "encoder quantum at the joint (0 = ideal)",
                      getter=lambda: self.encoder_resolution,
                      setter=lambda v: self._set_sensor("encoder_resolution", v))
        self.add_real("tau_offset", "N.m", PAR, "torque-sensor offset",
                      getter=lambda: self.tau_offset, setter=lambda v: self._set_sensor("tau_offset", v))
        for name, unit, desc in (("u", "N.m", "motor torque command (saturated at torque_limit)"),
                                 ("tau", "N.m", "human interaction torque at the start of the step"),
                                 ("tau_rate", "N.m/s", "slope of the human torque over the step (first-order hold)"),
                                 ("d", "N.m", "external disturbance torque, held"),
                                 ("noise_torque", "N.m", "process-noise torque, held")):
            self.add_input(name, unit, desc)
        for name, unit, desc, get in (
            ("theta", "rad", "true joint angle", lambda: self.arm.theta if self.arm else self.params.theta0),
            ("omega", "rad/s", "true joint velocity", lambda: self.arm.omega if self.arm else self.params.omega0),
            ("theta_meas", "rad", "encoder reading of the angle", self._theta_meas),
            ("tau_meas", "N.m", "torque-sensor reading (feedthrough of tau + offset)",
             lambda: self.inp["tau"] + self.tau_offset),
            ("u_applied", "N.m", "torque the motor applied in the last step",
             lambda: self.arm.applied if self.arm else 0.0),
        ):
            self.add_real(name, unit, OUT, desc, getter=get)

    output_order = ("theta", "omega", "theta_meas", "tau_meas", "u_applied")
    output_dependencies = {"tau_meas": ("tau",)}  # the torque sensor; the rest follow the state

    def output_list(self) -> list | None:
        """All outputs at once, in ``output_order`` (before initialisation: the getters)."""
        arm = self.arm
        if arm is None:
            return None
        theta, resolution = arm.theta, self.encoder_resolution
        return [theta, arm.omega, quantise(theta, resolution) if resolution > 0 else theta,
                self.inp["tau"] + self.tau_offset, arm.applied]

    def _theta_meas(self) -> float:
        theta = self.arm.theta if self.arm else self.params.theta0
        return quantise(theta, self.encoder_resolution)

    def _set(self, name: str, v) -> None:
        if self.guard_parameter(name, float(v)):
            kind = {f.name: f.type for f in fields(ArmParams)}[name]
            setattr(self.params, name, v if kind in ("bool", "int") else float(v))

    def _set_sensor(self, name: str, v: float) -> None:
        if self.guard_parameter(name, v):
            setattr(self, name, float(v))

    def initialise(self) -> None:
        """Check the sensor parameters and build the arm from the parameters (the arm checks its own)."""
        if not (math.isfinite(self.encoder_resolution) and self.encoder_resolution >= 0):
            raise ValueError(f"encoder_resolution = {self.encoder_resolution!r}: must be finite and >= 0")
        self.arm = Arm1Dof(self.params)

    def step(self, current_time: float, step_size: float) -> bool:
        """Integrate eq. (1) over the step on its held inputs; a non-finite input fails the step, state kept."""
        i = self.inp
        if not math.isfinite(i["u"] + i["tau"] + i["tau_rate"] + i["d"] + i["noise_torque"]):
            bad = [n for n, v in i.items() if not math.isfinite(v)]
            return self.fail(f"t = {current_time:.6f} s: non-finite input {', '.join(bad)}; state kept")
        self.arm.step(i["u"], i["tau"], i["d"] + i["noise_torque"], step_size, i["tau_rate"])
        if not (math.isfinite(self.arm.theta) and math.isfinite(self.arm.omega)):
            return self.fail(f"t = {current_time + step_size:.6f} s: the arm state diverged (non-finite)")
        return True
