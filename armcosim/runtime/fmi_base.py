"""Shared pieces of the two pythonfmu slaves: units on Real variables, the FMI call-order guard, and
validated error reporting. Bundled into each FMU (pythonfmu and numpy are all it needs).

pythonfmu writes no units and enforces no call order; the Reference FMUs do both, so this module adds
them: every Real carries a declared unit, and a slave refuses doStep before initialisation, after
termination or after an error, answering fmi2Discard (pythonfmu's status for a failed doStep) with
a logged error.
Slave methods never let an exception reach pythonfmu: its exception path releases the slave's
Python objects without forgetting them (``cleanPyObject``), so the instance's next call, even
fmi2FreeInstance, uses freed memory. A bad value reference or a failing getter or setter is logged
as an error instead, and the instance refuses every later doStep.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

_INF = math.inf
_UNSEEN = object()
MAX_STEP = 1.0  # s: the longest communication step a slave takes (a longer one is refused, not guessed)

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
    """A Real with a unit (pythonfmu's Real has none). ``unit = ""`` declares none: for a
    variable whose unit is that of whatever it is connected to (a signal source's value), where
    any one unit, "1" included, would be wrong (an SSP tool that checks units refuses the link)."""

    def __init__(self, name: str, unit: str, **kwargs):
        if unit and unit not in UNITS:
            raise ValueError(f"unit {unit!r} is not declared in UNITS")
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        """The variable's XML with its unit, which pythonfmu's Real does not write."""
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


class GuardedSlave(Fmi2Slave):
    """Base slave: unit definitions, call-order state machine, safe error returns."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._phase = "instantiated"  # -> initializing -> stepping -> terminated | failed
        self._failure = ""  # the first error, repeated when a later doStep is refused
        self._t_next = -_INF  # where the last step ended: time may not go backwards
        self.inp: dict[str, float] = {}  # the Real inputs declared with add_input
        self._input_keys: dict[int, str] = {}  # their value references
        self._picks: dict[tuple, tuple | list | None] = {}  # get_real requests answered by output_list

    # ---- helpers for subclasses -------------------------------------------------------------
    def add_real(self, name: str, unit: str, causality, description: str, getter=None, setter=None,
                 variability=None, initial=None, start=None) -> None:
        """Register a Real with its unit, description, getter and setter (the one place the FMU's Reals are
        declared)."""
        if variability is None:
            variability = {Fmi2Causality.parameter: Fmi2Variability.fixed}.get(causality, Fmi2Variability.continuous)
        if initial is None and causality == Fmi2Causality.output:
            initial = Fmi2Initial.exact  # so the model structure lists InitialUnknowns correctly
        self.register_variable(UnitReal(name, unit, causality=causality, description=description,
                                        variability=variability, initial=initial, getter=getter,
                                        setter=setter, start=start))

    def add_input(self, name: str, unit: str, description: str, start: float = 0.0) -> None:
        """A Real input kept in ``self.inp[name]``, which ``set_real`` fills without a setter call."""
        self.inp[name] = start
        self.add_real(name, unit, Fmi2Causality.input, description, start=start,
                      getter=lambda: self.inp[name], setter=lambda v: self.inp.__setitem__(name, float(v)))
        self._input_keys[next(vr for vr, v in self.vars.items() if v.name == name)] = name

    def fail(self, message: str) -> bool:
        """Log an error, refuse further steps, and return False (pythonfmu maps it to fmi2Discard)."""
        if self._phase != "failed":
            self._failure = message
        self._phase = "failed"
        self.log(message, Fmi2Status.error)
        return False

    def log(self, msg: str, status=Fmi2Status.ok, category=None, debug=None) -> None:
        """Log with every '%' doubled: pythonfmu hands the text to the host's logger as its printf
        format string (FMI 2 says it is one), so a user's '%s%n' in, say, ``law`` must not become a
        conversion that reads or writes the host's memory."""
        super().log(str(msg).replace("%", "%%"), status, category)

    def guard_parameter(self, name: str, value: float) -> bool:
        """May this parameter take ``value`` now? Not after initialisation, never non-finite; a refusal fails the
        instance with a message naming it."""
        if self._phase not in ("instantiated", "initializing"):
            self.fail(f"{name} is a fixed parameter: it can be set only before initialisation ends")
            return False
        if isinstance(value, float) and not math.isfinite(value):
            self.fail(f"{name} = {value!r}: must be finite")
            return False
        return True

    def choice_of_code(self, name: str, value, choices: tuple[str, ...]) -> str | None:
        """The choice an Integer twin ``name`` (``law_code``, ``target_code``: a String parameter
        as a number, for tools that set no String) stands for; None, after failing the instance
        with the allowed range, when it is out of range or set too late."""
        if not self.guard_parameter(name, float(value)):
            return None
        if not 0 <= int(value) < len(choices):
            self.fail(f"{name} = {value}: allowed range is 0..{len(choices) - 1} "
                      f"({', '.join(f'{i} {c}' for i, c in enumerate(choices))})")
            return None
        return choices[int(value)]

    # ---- Real access: inputs and outputs without a getter or setter call each on the hot path ----
    # the Real outputs a subclass can give as one list (``output_list``), in this order
    output_order: tuple[str, ...] = ()

    def output_list(self) -> list | None:
        """All of ``output_order`` at once (the 1 kHz hot path), or None to use the getters."""
        return None

    def _pick(self, vrs) -> tuple | list | None:
        """Positions in ``output_list`` of a request, () for all of them in order, None if it asks
        for anything else."""
        index = {v.value_reference: self.output_order.index(v.name) for v in self.vars.values()
                 if v.name in self.output_order}
        idx = [index.get(vr) for vr in vrs]
        picks = None if None in idx else (() if idx == list(range(len(self.output_order))) else idx)
        self._picks[tuple(vrs)] = picks
        return picks

    def get_real(self, vrs):
        """From ``output_list`` when the request is for outputs only; otherwise by the getters."""
        picks = self._picks.get(tuple(vrs), _UNSEEN)
        if picks is _UNSEEN:
            picks = self._pick(vrs)
        if picks is not None:
            values = self.output_list()
            if values is not None:  # the whole list as it is: pythonfmu only reads it
                return values if not picks else [values[i] for i in picks]
        return self._get_values(vrs, Real, float, math.nan)

    def set_real(self, vrs, values):
        """Inputs declared with add_input straight into ``self.inp``; the rest through their checked setters."""
        keys, inp = self._input_keys, self.inp
        # pythonfmu builds both lists from one nvr; strict=True could only raise into its exception path
        for vr, value in zip(vrs, values, strict=False):
            key = keys.get(vr)
            if key is None:
                self._set_values([vr], [value], Real)
            else:
                inp[key] = value

    def get_integer(self, vrs):
        """Integer values by reference, refusals logged (never an exception through pythonfmu)."""
        return self._get_values(vrs, Integer, int, 0)

    def get_boolean(self, vrs):
        """Boolean values by reference, refusals logged."""
        return self._get_values(vrs, Boolean, bool, False)

    def get_string(self, vrs):
        """String values by reference, refusals logged."""
        return self._get_values(vrs, String, str, "")

    def set_integer(self, vrs, values):
        """Set Integer values by reference, refusals logged."""
        self._set_values(vrs, values, Integer)

    def set_boolean(self, vrs, values):
        """Set Boolean values by reference, refusals logged."""
        self._set_values(vrs, values, Boolean)

    def set_string(self, vrs, values):
        """Set String values by reference, refusals logged."""
        self._set_values(vrs, values, String)

    def _get_values(self, vrs, kind, cast, placeholder) -> list:
        """Values by their getters; a wrong reference or a failing getter is logged, never raised,
        and answers ``placeholder`` so pythonfmu still gets one value per reference."""
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            try:
                if not isinstance(var, kind):
                    raise TypeError(f"valueReference {vr} is not a variable of type {kind.__name__}")
                out.append(cast(var.getter()))
            except Exception as exc:
                self.fail(f"fmi2Get{kind.__name__}: {exc}")
                out.append(placeholder)
        return out

    def _set_values(self, vrs, values, kind) -> None:
        """Values through their setters; a wrong reference, an output or a failing setter is logged,
        never raised."""
        for vr, value in zip(vrs, values, strict=False):  # equal lengths by construction (see set_real)
            var = self.vars.get(vr)
            try:
                if not isinstance(var, kind):
                    raise TypeError(f"valueReference {vr} is not a variable of type {kind.__name__}")
                if var.setter is None or var.causality == Fmi2Causality.output:
                    raise TypeError(f"{var.name} cannot be set (causality {var.causality.name})")
                var.setter(value)
            except Exception as exc:
                self.fail(f"fmi2Set{kind.__name__}: {exc}")

    # ---- FMI life cycle ---------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        """Note the experiment's start (the sampled slaves keep their clock from it)."""
        self._start_time = float(start_time)

    def enter_initialization_mode(self):
        """Enter initialisation: parameters may still be set."""
        if self._phase != "instantiated":
            if self._phase != "failed":  # a failed instance has said why already
                self.fail(f"fmi2EnterInitializationMode called in state {self._phase}")
            return
        self._phase = "initializing"

    def exit_initialization_mode(self):
        """Run the model's initialise; a parameter it refuses fails the instance with the model's message, so every
        later step is refused."""
        if self._phase != "initializing":
            if self._phase != "failed":
                self.fail(f"fmi2ExitInitializationMode called in state {self._phase}")
            return
        try:
            self.initialise()
        except Exception as exc:  # logged, never raised (see the module's docstring)
            self.fail(f"initialisation failed: {exc}")
            return
        self._phase = "stepping"
        self._t_next = getattr(self, "_start_time", 0.0)  # the first step starts at the experiment's start

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step through the model's step, refused (and logged) after a failure or before
        initialisation; never raises into pythonfmu."""
        if self._phase != "stepping":
            if self._phase == "failed":
                return self.fail(f"fmi2DoStep refused: the FMU failed earlier ({self._failure})")
            return self.fail(f"fmi2DoStep called in state '{self._phase}': initialise the FMU first")
        if not (0.0 < step_size <= MAX_STEP and -_INF < current_time < _INF):  # false for NaN too
            return self.fail(f"doStep(t={current_time}, h={step_size}): t must be finite and h within "
                             f"(0, {MAX_STEP:g}] s")
        if current_time < self._t_next - 1e-9 * max(1.0, abs(self._t_next)):
            return self.fail(f"doStep(t={current_time}): time went backwards (the last step ended at "
                             f"t = {self._t_next}); FMUstate rollback is not supported")
        if current_time > self._t_next + 1e-9 * max(1.0, abs(self._t_next)):
            return self.fail(f"doStep(t={current_time!r}): the last step ended at t = {self._t_next!r}; a step "
                             f"starts where the last one ended (FMI 2.0), so the {current_time - self._t_next:g} s "
                             "between would go unsimulated")
        try:
            ok = self.step(current_time, step_size)
        except Exception as exc:
            return self.fail(f"doStep at t = {current_time:.6f} s failed: {exc}")
        self._t_next = current_time + step_size
        return ok

    def terminate(self):
        """End the run: no step after this."""
        self._phase = "terminated"

    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's modelDescription with the outputs' declared dependencies (which inputs each follows without a
        step)."""
        root = super().to_xml(model_options or {})
        used = sorted({v.unit for v in self.vars.values() if isinstance(v, UnitReal) and v.unit})
        units = Element("UnitDefinitions")
        for name in used:
            u = SubElement(units, "Unit", attrib={"name": name})
            if UNITS[name]:
                SubElement(u, "BaseUnit", attrib={k: str(v) for k, v in UNITS[name].items()})
        index = list(root).index(root.find("CoSimulation")) + 1
        root.insert(index, units)
        self._declare_dependencies(root)
        return root

    # outputs -> the inputs they follow without a doStep (a sensor's feedthrough); every output not
    # listed depends on none. None: not declared, so hosts must assume every output depends on every input
    output_dependencies: dict[str, tuple[str, ...]] | None = None

    def _declare_dependencies(self, root: Element) -> None:
        """Exact ``dependencies`` in ModelStructure/Outputs: hosts then know that, say, the
        controller's u changes only in doStep (no algebraic loop) and what a feedthrough is."""
        if self.output_dependencies is None:
            return
        names = [sv.get("name") for sv in root.find("ModelVariables")]
        position = {name: i + 1 for i, name in enumerate(names)}  # FMI indices start at 1
        for unknown in root.find("ModelStructure/Outputs"):
            name = names[int(unknown.get("index")) - 1]
            inputs = self.output_dependencies.get(name, ())
            unknown.set("dependencies", " ".join(str(position[v]) for v in inputs))

    # ---- for subclasses ---------------------------------------------------------------------
    def initialise(self) -> None:  # pragma: no cover - abstract
        """The model's own initialisation: check its parameters (ValueError names the bad one) and build its state."""
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> bool:  # pragma: no cover - abstract
        """The model's own step over [current_time, current_time + step_size]; False (after logging why) on failure."""
        raise NotImplementedError
