"""The same slaves without FMI: the pythonfmu slave classes driven directly, in this process.

Used as the reference that the FMU co-simulation must reproduce (it runs the very laws and plant
code, minus the FMI C layer, the bundling under unique names and the value-reference transport), and
to measure what FMI costs. It implements the same ``Instance`` protocol as ``FmuInstance``, the
raw calls included: they take the same addresses, which are read and written through numpy views.
"""

from __future__ import annotations

import ctypes

import numpy as np
from pythonfmu import Boolean, Integer, Real, String
from pythonfmu.enums import Fmi2Causality

from ..errors import ArmcosimError
from ..fmus.catalogue import new_slave
from .instance import FMI_ERROR, FMI_OK, FmuCallError, LoggedMessage, Port, RawCalls, errors


class LocalInstance:
    """One slave of ``model`` in this process, named ``name``."""

    def __init__(self, model: str, name: str):
        self.name = name
        self.slave = new_slave(model, name)
        self.variables = {v.name: v for v in self.slave.vars.values()}
        self.alive = True

    @property
    def messages(self) -> list[LoggedMessage]:
        """What the slave logged, as the FMU's logger would have passed it on."""
        return [LoggedMessage(int(m.status.value), m.msg.replace("%%", "%")) for m in self.slave.log_queue]

    def real_outputs(self) -> list[str]:
        """The slave's Real outputs, in registration order, as the FMU declares them."""
        return [v.name for v in self.slave.vars.values() if v.causality == Fmi2Causality.output and isinstance(v, Real)]

    def set_start(self, values: dict) -> None:
        """Set start values through the slave's own setters; a refusal it logs raises FmuCallError,
        as the FMU's would."""
        for name, value in values.items():
            self.check(name)
            var = self.variables[name]
            cast = {Real: float, Integer: int, Boolean: bool, String: str}.get(type(var), float)
            if var.setter is None:
                raise FmuCallError(self.name, f"set {name}", FMI_ERROR,
                                   [LoggedMessage(FMI_ERROR, f"{name} cannot be set")])
            var.setter(cast(value))
            if errors(self.messages):
                raise FmuCallError(self.name, f"set {name} = {value!r}", FMI_ERROR, errors(self.messages))

    def set_value(self, name: str, value) -> None:
        """An occasional write (an event): the same path as a start value."""
        self.set_start({name: value})

    def value_type(self, name: str) -> str:
        """The variable's FMI type, as the FMU declares it."""
        self.check(name)
        return type(self.variables[name]).__name__.replace("UnitReal", "Real")

    def get_value(self, name: str):
        """One value of any type, straight from the slave's getter."""
        return self.variables[name].getter()

    def initialise(self, start_time: float, stop_time: float) -> None:
        """The slave's set-up and initialisation, as the FMU runs them; its logged refusals raise FmuCallError."""
        self.slave.setup_experiment(start_time, stop_time, None)
        self.slave.enter_initialization_mode()
        self.slave.exit_initialization_mode()
        if errors(self.messages):
            raise FmuCallError(self.name, "initialisation", FMI_ERROR, errors(self.messages))

    def feedthrough(self) -> set[str] | None:
        """The inputs some output follows without a step (the slave's declared dependencies), None when undeclared."""
        deps = self.slave.output_dependencies
        return None if deps is None else {v for inputs in deps.values() for v in inputs}

    def check(self, name: str) -> None:
        """Refuse, naming the instance, a variable the slave does not register."""
        if name not in self.variables:
            raise ArmcosimError(f"{self.name} has no variable {name!r}; see the README for the variable names")

    def causality(self, name: str) -> str:
        """The variable's causality, as registered by the slave."""
        self.check(name)
        return self.variables[name].causality.name

    def unit(self, name: str) -> str:
        """The variable's unit ('' when none)."""
        self.check(name)
        return getattr(self.variables[name], "unit", "") or ""

    def port(self, names: list[str]) -> Port:
        """A fixed set of Real variables; the handle is the list of their value references."""
        vr = np.array([self.variables[n].value_reference for n in names], dtype=np.uint32)
        return Port(list(names), vr, vr.tolist())

    def discrete_outputs(self) -> list[str]:
        """The slave's Integer and Boolean outputs."""
        return [v.name for v in self.slave.vars.values()
                if v.causality == Fmi2Causality.output and isinstance(v, (Integer, Boolean))]

    def discrete_reader(self, kind: str, names: list[str]):
        """The emulated fmi2GetInteger / fmi2GetBoolean: n int32 values written at an address."""
        slave = self.slave
        get = slave.get_integer if kind == "Integer" else slave.get_boolean

        def read(_comp, vrs, n, address) -> int:
            (ctypes.c_int32 * n).from_address(address)[:] = [int(v) for v in get(vrs)]
            return FMI_OK

        return read, [self.variables[n].value_reference for n in names]

    def calls(self) -> RawCalls:
        """The FMU's raw calls, emulated: ``n`` float64 values at ``address`` as a numpy view (one
        per address and length, made once: the master's addresses are fixed rows of its frame)."""
        slave, views = self.slave, {}

        def view(address: int, n: int) -> np.ndarray:
            key = (address, n)
            if key not in views:
                views[key] = np.ctypeslib.as_array((ctypes.c_double * n).from_address(address))
            return views[key]

        def set_real(_comp, vrs, n, address) -> int:
            slave.set_real(vrs, view(address, n).tolist())
            return FMI_OK

        def get_real(_comp, vrs, n, address) -> int:
            view(address, n)[:] = slave.get_real(vrs)
            return FMI_OK

        def do_step(_comp, t, h, _new_step) -> int:
            return FMI_OK if slave.do_step(t, h) else FMI_ERROR

        return RawCalls(set_real, get_real, do_step, None)

    def close(self) -> None:
        """Mark the instance closed (the slave needs no release)."""
        self.alive = False
