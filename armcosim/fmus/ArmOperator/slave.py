"""The human-operator model as an FMU (pythonfmu), so an SSP archive carries the human who drives
Fig. 12-14: it wants the joint to follow a target motion and pushes through an arm impedance on
what it saw a reaction delay ago (``runtime.human``, the same arithmetic as armcosim's master).

A sampled participant, like the controller: doStep(t, h) samples ``theta`` (as set before the
step) and its output ``tau`` holds over [t, t + h); before its first step it pushes nothing. It
samples once per communication step, which must equal ``sample_period`` (the delay and the
backward difference are counted in samples), on its own clock t_k = start + k·h: a host that adds
up its time step by step (ecos) drifts off k·h by rounding, the operator does not.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Integer, String
from pythonfmu.enums import Fmi2Variability

from armcosim.runtime.fmi_base import GuardedSlave
from armcosim.runtime.human import MAX_DELAY_STEPS, TARGETS, HumanOperator, Target

PAR, OUT = Fmi2Causality.parameter, Fmi2Causality.output
SAMPLE_PERIOD_RANGE = (1e-5, 1.0)

PARAMS = {  # name: (unit, default, lower bound (inclusive) or None, description)
    "stiffness": ("N.m/rad", 8.0, 0.0, "arm impedance K_h"),
    "damping": ("N.m.s/rad", 1.0, 0.0, "arm impedance B_h"),
    "delay": ("s", 0.03, 0.0, "reaction delay T"),
    "torque_limit": ("N.m", 20.0, 0.0, "the most the operator pushes (0: no limit)"),
    "feedforward_inertia": ("kg.m2", 0.0, None, "feedforward of the target's acceleration"),
    "amplitude": ("rad", 0.5, None, "sine target: amplitude"),
    "frequency": ("1/s", 0.5, None, "sine target: frequency (Hz)"),
    "ramp": ("s", 1.0, 0.0, "sine target: the amplitude grows over this time"),
    "lift_from": ("rad", 0.0, None, "lift target: start angle"),
    "lift_to": ("rad", 0.0, None, "lift target: end angle"),
    "lift_start": ("s", 0.0, 0.0, "lift target: when the lift starts"),
    "lift_duration": ("s", 1.0, None, "lift target: how long it takes"),
    "sample_period": ("s", 1e-3, None, "the operator's sample period (= the communication step)"),
}


class ArmOperator(GuardedSlave):
    """The human-operator FMU's slave: runtime/human.py's model behind FMI variables, sampled at its own period."""
    author = "armcosim"
    description = "Human-operator model: an arm impedance on a delayed view of the joint, pushing towards a target"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.p = {name: default for name, (_, default, _, _) in PARAMS.items()}
        self.target = "sine"
        self.start_time = 0.0
        self.human: HumanOperator | None = None
        self.tau = 0.0
        for name, (unit, _, _, desc) in PARAMS.items():
            self.add_real(name, unit, PAR, desc, getter=lambda n=name: self.p[n],
                          setter=lambda v, n=name: self._set(n, v))
        self.register_variable(String("target", causality=PAR, variability=Fmi2Variability.fixed,
                                      description="the target motion: 'sine' or 'lift'",
                                      getter=lambda: self.target, setter=self._set_target))
        self.add_input("theta", "rad", "the joint angle the operator sees (e.g. plant.theta_meas)")
        self.add_real("tau", "N.m", OUT, "the operator's torque on the arm", getter=lambda: self.tau)
        # last, so that every other variable keeps its value reference
        self.register_variable(Integer("target_code", causality=PAR, variability=Fmi2Variability.fixed,
                                       description="the target as a number, for tools that set no String "
                                                   "(OMSimulator): " + ", ".join(f"{i} {n}" for i, n in
                                                                               enumerate(TARGETS)),
                                       getter=lambda: TARGETS.index(self.target) if self.target in TARGETS else -1,
                                       setter=self._set_target_code))

    output_order = ("tau",)
    output_dependencies: dict = {}  # sampled: tau changes only in doStep

    def output_list(self) -> list:
        """The one output, the operator's torque."""
        return [self.tau]

    def _set(self, name: str, v: float) -> None:
        if self.guard_parameter(name, float(v)):
            self.p[name] = float(v)

    def _set_target(self, v: str) -> None:
        if self.guard_parameter("target", 0.0):
            self.target = str(v)

    def _set_target_code(self, v: int) -> None:
        if (target := self.choice_of_code("target_code", v, TARGETS)) is not None:
            self.target = target

    def initialise(self) -> None:
        """Check the target and the parameters, and size the delay ring from delay / sample_period."""
        p = self.p
        if self.target not in TARGETS:
            raise ValueError(f"target = {self.target!r}: allowed values are {', '.join(TARGETS)}")
        for name, (_, _, low, _) in PARAMS.items():
            if low is not None and not p[name] >= low:
                raise ValueError(f"{name} = {p[name]!r}: must be finite and >= {low:g}")
        h = p["sample_period"]
        if not SAMPLE_PERIOD_RANGE[0] <= h <= SAMPLE_PERIOD_RANGE[1]:
            raise ValueError(f"sample_period = {h!r}: must be within {SAMPLE_PERIOD_RANGE[0]:g}.."
                             f"{SAMPLE_PERIOD_RANGE[1]:g} s")
        if self.target == "sine" and not p["frequency"] > 0:
            raise ValueError(f"frequency = {p['frequency']!r}: must be > 0")
        if self.target == "lift" and not p["lift_duration"] > 0:
            raise ValueError(f"lift_duration = {p['lift_duration']!r}: must be > 0")
        if not round(p["delay"] / h) <= MAX_DELAY_STEPS:
            raise ValueError(f"delay = {p['delay']!r}: allowed range is 0..{MAX_DELAY_STEPS * h:g} s "
                             f"({MAX_DELAY_STEPS} samples of {h:g} s)")
        target = Target(self.target, p["amplitude"], p["frequency"], p["ramp"], p["lift_from"], p["lift_to"],
                        p["lift_start"], p["lift_duration"])
        self.human = HumanOperator(p["stiffness"], p["damping"], p["delay"], p["torque_limit"],
                                   p["feedforward_inertia"], target, h)
        self.tau = 0.0

    def step(self, current_time: float, step_size: float) -> bool:
        """One sample: check h and t against the operator's own clock, see θ late, push toward the target."""
        h = self.p["sample_period"]
        if abs(step_size - h) > 1e-6 * h:  # 1e-6: a master that adds up its time (OMSimulator) is off by 1e-9
            return self.fail(f"doStep(h = {step_size!r}): the operator samples once per step of sample_period "
                             f"= {h!r} s")
        t = self.start_time + self.human.count * h  # its own clock: k·h exactly, however the host adds up time
        if abs(current_time - t) > 1e-6 * h:
            return self.fail(f"doStep(t = {current_time!r}): the operator samples every {h!r} s from the start "
                             f"time; its next sample is at t = {t!r}")
        theta = self.inp["theta"]
        if not math.isfinite(theta):
            return self.fail(f"t = {current_time:.6f} s: non-finite input theta = {theta}")
        self.tau = self.human.torque(t, theta)
        return True

    def setup_experiment(self, start_time, stop_time, tolerance):
        """Keep the start time: the operator's clock is start + k h."""
        super().setup_experiment(start_time, stop_time, tolerance)
        self.start_time = float(start_time)
