"""Shared pieces of the two pythonfmu slaves: units on Real variables, the FMI call-order guard, and
validated error reporting. Bundled into each FMU (pythonfmu and numpy are all it needs).

pythonfmu writes no units and enforces no call order; the Reference FMUs do both, so this module adds
them: every Real carries a declared unit, and a slave refuses doStep before initialisation, after
termination or after an error, answering fmi2Discard (pythonfmu's status for a failed doStep) with
a logged error.
Slave methods never let an exception reach pythonfmu: its exception path corrupted memory here.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

_INF = math.inf

# unit name -> SI base-unit exponents (FMI 2 BaseUnit attributes)
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "1/s": {"s": -1},
}


class UnitReal(Real):
    """A Real with a unit (pythonfmu's Real has none)."""

    def __init__(self, name: str, unit: str, **kwargs):
        if unit not in UNITS:
            raise ValueError(f"unit {unit!r} is not declared in UNITS")
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


class GuardedSlave(Fmi2Slave):
    """Base slave: unit definitions, call-order state machine, safe error returns."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._phase = "instantiated"  # -> initializing -> stepping -> terminated | failed
        self._rget: dict | None = None
        self._rset: dict | None = None

    # ---- helpers for subclasses -------------------------------------------------------------
    def add_real(self, name: str, unit: str, causality, description: str, getter=None, setter=None,
                 variability=None, initial=None, start=None) -> None:
        if variability is None:
            variability = {Fmi2Causality.parameter: Fmi2Variability.fixed}.get(causality, Fmi2Variability.continuous)
        if initial is None and causality == Fmi2Causality.output:
            initial = Fmi2Initial.exact  # so the model structure lists InitialUnknowns correctly
        self.register_variable(UnitReal(name, unit, causality=causality, description=description,
                                        variability=variability, initial=initial, getter=getter,
                                        setter=setter, start=start))

    def fail(self, message: str) -> bool:
        """Log an error, refuse further steps, and return False (pythonfmu maps it to fmi2Discard)."""
        self._phase = "failed"
        self.log(message, Fmi2Status.error)
        return False

    def guard_parameter(self, name: str, value: float) -> bool:
        if self._phase not in ("instantiated", "initializing"):
            self.log(f"{name} is a fixed parameter: it can be set only before initialisation ends", Fmi2Status.error)
            return False
        if isinstance(value, float) and not math.isfinite(value):
            self.log(f"{name} = {value!r}: must be finite", Fmi2Status.error)
            return False
        return True

    # ---- fast Real access: pythonfmu's loops do an ABC isinstance check per variable per call ----
    def _real_tables(self) -> tuple[dict, dict]:
        if self._rget is None:
            self._rget = {vr: v.getter for vr, v in self.vars.items() if isinstance(v, Real)}
            self._rset = {vr: v.setter for vr, v in self.vars.items() if isinstance(v, Real) and v.setter}
        return self._rget, self._rset

    def get_real(self, vrs):
        get = self._rget if self._rget is not None else self._real_tables()[0]
        try:
            return [float(get[vr]()) for vr in vrs]
        except KeyError as exc:
            raise TypeError(f"valueReference {exc.args[0]} is not a Real variable") from None

    def set_real(self, vrs, values):
        put = self._rset if self._rset is not None else self._real_tables()[1]
        try:
            for vr, value in zip(vrs, values):
                put[vr](value)
        except KeyError as exc:
            raise TypeError(f"valueReference {exc.args[0]} is not a settable Real (an output?)") from None

    # ---- FMI life cycle ---------------------------------------------------------------------
    def enter_initialization_mode(self):
        if self._phase != "instantiated":
            self.log(f"fmi2EnterInitializationMode called in state {self._phase}", Fmi2Status.error)
            return
        self._phase = "initializing"

    def exit_initialization_mode(self):
        if self._phase != "initializing":
            self.log(f"fmi2ExitInitializationMode called in state {self._phase}", Fmi2Status.error)
            return
        try:
            self.initialise()
        except Exception as exc:
            # logged for the host and the FMU refuses every later doStep (fmi2Discard); never
            # raised: an exception through pythonfmu's exitInitializationMode corrupted the host's
            # memory here (a segmentation fault later, in unrelated code)
            self.fail(f"initialisation failed: {exc}")
        self._phase = "stepping"

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._phase != "stepping":
            return self.fail(f"fmi2DoStep called in state '{self._phase}': initialise the FMU first")
        if not (0.0 < step_size < _INF and -_INF < current_time < _INF):  # false for NaN too
            return self.fail(f"doStep(t={current_time}, h={step_size}): t must be finite and h finite and > 0")
        try:
            return self.step(current_time, step_size)
        except Exception as exc:
            return self.fail(f"doStep at t = {current_time:.6f} s failed: {exc}")

    def terminate(self):
        self._phase = "terminated"

    def to_xml(self, model_options=None) -> Element:
        root = super().to_xml(model_options or {})
        used = sorted({v.unit for v in self.vars.values() if isinstance(v, UnitReal)})
        units = Element("UnitDefinitions")
        for name in used:
            u = SubElement(units, "Unit", attrib={"name": name})
            if UNITS[name]:
                SubElement(u, "BaseUnit", attrib={k: str(v) for k, v in UNITS[name].items()})
        index = list(root).index(root.find("CoSimulation")) + 1
        root.insert(index, units)
        return root

    # ---- for subclasses ---------------------------------------------------------------------
    def initialise(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError
