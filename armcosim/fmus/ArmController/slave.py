"""The controller FMU: one of the laws in ``laws`` behind FMI 2.0 co-simulation (pythonfmu).

The slave only adapts: parameters -> law parameters, inputs -> ``law.step``, law outputs -> FMI
outputs. It samples its inputs at its own clock (``sample_period``) and holds u in between, like the
paper's 1 kHz Simulink Real-Time target. Gains default to the paper's case-1 design; a JSON file
written by ``armcosim design`` (parameter ``design_file``) or the individual parameters override them.
"""

from __future__ import annotations

from math import isfinite

from pythonfmu import Boolean, Fmi2Causality, Integer, String
from pythonfmu.enums import Fmi2Initial, Fmi2Variability

from armcosim.runtime import design_file, paper
from armcosim.runtime.fmi_base import GuardedSlave
from armcosim.runtime.laws import LAW_NAMES, make_law
from armcosim.runtime.laws.complementary import ComplementaryParams
from armcosim.runtime.laws.sampled import SampledLaw

NF_MAX = 12
SAMPLE_PERIOD_RANGE = (1e-5, 1.0)  # s; a shorter period would make a 1 ms step take 100+ law samples
PAR, INP, OUT = Fmi2Causality.parameter, Fmi2Causality.input, Fmi2Causality.output


class ArmController(GuardedSlave):
    """The controller FMU's slave: every law of the paper from its parameters, sampled at sample_period, discretised
    at initialisation."""
    author = "armcosim"
    description = "Complementary admittance controller (LQG + feedforward + robust regulator) and the comparison laws"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        d = ComplementaryParams()
        self.law_name = "complementary"
        self.design_file = ""
        self.p = {
            "m": d.m, "b": d.b, "k": d.k, "md": d.md, "bd": d.bd, "kd": d.kd, "K3": d.K3,
            "Gv": paper.NAC_GV, "gv": paper.TDA_GV, "observer_pole": paper.ESO_POLE, "torque_limit": 0.0,
            "sample_period": 1e-3,
        }
        self.vec = {"K1": list(d.K1), "L": list(d.L), "K2": list(d.K2)}
        self.nf = len(d.Cf[0])
        self.Af = [[0.0] * NF_MAX for _ in range(NF_MAX)]
        self.Bf = [0.0] * NF_MAX
        self.Cf = [0.0] * NF_MAX
        for i in range(self.nf):
            self.Bf[i] = d.Bf[i][0]
            self.Cf[i] = d.Cf[0][i]
            for j in range(self.nf):
                self.Af[i][j] = d.Af[i][j]
        self.regulator_on = True
        self.held = [0.0] * len(SampledLaw.outputs)  # the last sample's outputs, held between samples
        self.fault = 0
        self.law = None
        self.start_time = 0.0
        self.samples = 0
        self._h = 1e-3

        self.register_variable(String("law", causality=PAR, variability=Fmi2Variability.fixed,
                                      description=f"control law: {', '.join(LAW_NAMES)}",
                                      getter=lambda: self.law_name, setter=self._set_law))
        self.register_variable(String("design_file", causality=PAR, variability=Fmi2Variability.fixed,
                                      description="optional JSON from 'armcosim design'; its gains override",
                                      getter=lambda: self.design_file, setter=self._set_design_file))
        info = {
            "m": ("kg.m2", "model inertia m (N.m.s2/rad)"), "b": ("N.m.s/rad", "model damping b"),
            "k": ("N.m/rad", "model stiffness k"), "md": ("kg.m2", "desired inertia md"),
            "bd": ("N.m.s/rad", "desired damping bd"), "kd": ("N.m/rad", "desired stiffness kd"),
            "K3": ("1", "feedforward gain on the measured torque"),
            "Gv": ("N.m.s/rad", "NAC velocity gain G_v (law = nac)"),
            "gv": ("1/s", "TDA bandwidth g_v (law = tda)"),
            "observer_pole": ("1/s", "ESO error pole, triple (law = eso), rad/s"),
            "torque_limit": ("N.m", "command limit known to the controller; 0 = none"),
            "sample_period": ("s", "controller sample period"),
        }
        for name, (unit, desc) in info.items():
            self.add_real(name, unit, PAR, desc, getter=lambda n=name: self.p[n],
                          setter=lambda v, n=name: self._set_param(n, v))
        for name, unit, desc in (("K1", "1", "LQG state-feedback gain K1 (u1 = K1 x̂)"),
                                 ("L", "1", "continuous observer gain L"),
                                 ("K2", "1", "feedforward gain on the desired state")):
            for i in range(2):
                self.add_real(f"{name}[{i + 1}]", unit, PAR, f"{desc}, entry {i + 1}",
                              getter=lambda n=name, i=i: self.vec[n][i],
                              setter=lambda v, n=name, i=i: self._set_vec(n, i, v))
        self.register_variable(Integer("nf", causality=PAR, variability=Fmi2Variability.fixed,
                                       description=f"robust regulator order, 0..{NF_MAX}",
                                       getter=lambda: self.nf, setter=self._set_nf))
        for i in range(NF_MAX):
            for j in range(NF_MAX):
                self.add_real(f"Af[{i + 1},{j + 1}]", "1/s", PAR, "regulator state matrix",
                              getter=lambda i=i, j=j: self.Af[i][j],
                              setter=lambda v, i=i, j=j: self._set_mat(self.Af[i], j, v, "Af"))
            self.add_real(f"Bf[{i + 1}]", "1/s", PAR, "regulator input matrix (residual in)",
                          getter=lambda i=i: self.Bf[i], setter=lambda v, i=i: self._set_mat(self.Bf, i, v, "Bf"))
            self.add_real(f"Cf[{i + 1}]", "N.m", PAR, "regulator output matrix (u2 out)",
                          getter=lambda i=i: self.Cf[i], setter=lambda v, i=i: self._set_mat(self.Cf, i, v, "Cf"))
        self.add_input("theta_meas", "rad", "measured joint angle")
        self.add_input("tau_meas", "N.m", "measured human interaction torque")
        self.register_variable(Boolean("regulator_on", causality=INP, start=True, variability=Fmi2Variability.discrete,
                                       description="adds the robust regulator output u2 to u",
                                       getter=lambda: self.regulator_on,
                                       setter=lambda v: setattr(self, "regulator_on", bool(v))))
        for name, unit, desc in (("u", "N.m", "motor torque command u = u1 + u2 + u3 (after the limit)"),
                                 ("u1", "N.m", "LQG part K1 x̂ (comparison laws: feedback path)"),
                                 ("u2", "N.m", "robust regulator part Cf xf (ESO: -ŵ1; TDA: integral)"),
                                 ("u3", "N.m", "feedforward part K2 xd + K3 τ"),
                                 ("theta_d", "rad", "desired angle of the admittance model (8)"),
                                 ("f", "rad", "observer residual f = θ − C3 x̂")):
            i = SampledLaw.outputs.index(name)
            self.add_real(name, unit, OUT, desc, getter=lambda i=i: self.held[i])
        self.register_variable(Integer("fault", causality=OUT, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact,
                                       description="0 ok; 1 non-finite input, 2 non-finite output "
                                                   "(u held at its last value)",
                                       getter=lambda: self.fault))
        # last, so that every other variable keeps its value reference
        self.register_variable(Integer("law_code", causality=PAR, variability=Fmi2Variability.fixed,
                                       description="the law as a number, for tools that set no String (OMSimulator): "
                                                   + ", ".join(f"{i} {n}" for i, n in enumerate(LAW_NAMES)),
                                       getter=lambda: LAW_NAMES.index(self.law_name), setter=self._set_law_code))

    output_order = SampledLaw.outputs
    output_dependencies: dict = {}  # a sampled controller: its outputs change only in doStep

    def output_list(self) -> list:
        """The held outputs; a law makes a new list every sample, so handing this one out is safe."""
        return self.held

    # ---- setters with validation ------------------------------------------------------------
    def _set_law(self, v: str) -> None:
        if self.guard_parameter("law", 0.0):
            if v not in LAW_NAMES:
                self.fail(f"law = {v!r}: allowed values are {', '.join(LAW_NAMES)}")
                return
            self.law_name = v

    def _set_law_code(self, v: int) -> None:
        if (law := self.choice_of_code("law_code", v, LAW_NAMES)) is not None:
            self.law_name = law

    def _set_design_file(self, v: str) -> None:
        if self.guard_parameter("design_file", 0.0):
            self.design_file = v

    def _set_param(self, name: str, v: float) -> None:
        if self.guard_parameter(name, v):
            self.p[name] = float(v)

    def _set_vec(self, name: str, i: int, v: float) -> None:
        if self.guard_parameter(f"{name}[{i + 1}]", v):
            self.vec[name][i] = float(v)

    def _set_mat(self, row: list, j: int, v: float, name: str) -> None:
        if self.guard_parameter(name, v):
            row[j] = float(v)

    def _set_nf(self, v: int) -> None:
        if self.guard_parameter("nf", float(v)):
            if not 0 <= int(v) <= NF_MAX:
                self.fail(f"nf = {v}: allowed range is 0..{NF_MAX}")
                return
            self.nf = int(v)

    # ---- life cycle -------------------------------------------------------------------------
    def _load_design_file(self) -> None:
        law = design_file.law_parameters(design_file.read(self.design_file))
        for name in ("K1", "L", "K2"):
            self.vec[name] = law[name]
        Af = law["Af"]
        if len(Af) > NF_MAX:
            raise ValueError(f"design_file regulator order {len(Af)} exceeds {NF_MAX}")
        self.nf = len(Af)
        for i in range(self.nf):
            self.Bf[i] = law["Bf"][i][0]
            self.Cf[i] = law["Cf"][0][i]
            for j in range(self.nf):
                self.Af[i][j] = Af[i][j]
        for key in ("K3", *design_file.MODEL_NAMES):
            if key in law:
                self.p[key] = law[key]

    def initialise(self) -> None:
        """Read the design file if one is named, check every parameter and build the chosen law (discretised here,
        as the native FMU does)."""
        if self.design_file:
            self._load_design_file()
        nf = self.nf
        values = dict(self.p)
        values.update(self.vec)
        values["Af"] = [self.Af[i][:nf] for i in range(nf)] if nf else [[-1.0]]
        values["Bf"] = [[self.Bf[i]] for i in range(nf)] if nf else [[0.0]]
        values["Cf"] = [self.Cf[:nf]] if nf else [[0.0]]
        h = self.p["sample_period"]
        if not SAMPLE_PERIOD_RANGE[0] <= h <= SAMPLE_PERIOD_RANGE[1]:
            raise ValueError(f"sample_period = {h}: must be within {SAMPLE_PERIOD_RANGE[0]:g}.."
                             f"{SAMPLE_PERIOD_RANGE[1]:g} s")
        self.law = make_law(self.law_name, values, h)
        self._h = h
        self.samples = 0
        self.fault = 0

    def setup_experiment(self, start_time, stop_time, tolerance):
        """Keep the start time: the controller samples at start + k h."""
        super().setup_experiment(start_time, stop_time, tolerance)
        self.start_time = float(start_time)

    def step(self, current_time: float, step_size: float) -> bool:
        """One sample of the law on the measured θ and τ; a non-finite input or output sets fault and fails the
        step."""
        theta, tau = self.inp["theta_meas"], self.inp["tau_meas"]
        if not (isfinite(theta) and isfinite(tau)):
            self.fault = 1
            return self.fail(f"t = {current_time:.6f} s: non-finite input (theta_meas = {theta}, "
                             f"tau_meas = {tau}); u is held at {self.held[0]}")
        h, law = self._h, self.law
        end = current_time + step_size - 1e-6 * h
        while self.start_time + self.samples * h < end:  # every sample instant inside this step
            law.step(theta, tau, self.regulator_on)
            self.samples += 1
        values = law.values
        if not isfinite(values[0]):  # an overflowing gain or state: never hand out NaN with OK
            self.fault = 2
            return self.fail(f"t = {current_time:.6f} s: the control law's output u = {values[0]} is not finite "
                             f"(theta_meas = {theta}, tau_meas = {tau}); u is held at {self.held[0]}")
        self.held = values
        return True
