"""The same slaves without FMI: the pythonfmu slave classes driven directly, in this process.

Used as the reference that the FMU co-simulation must reproduce (it runs the very laws and plant
code, minus the FMI C layer, the bundling under unique names and the value-reference transport), and
to measure what FMI costs. Same interface as :class:`FmuInstance`.
"""

from __future__ import annotations

import numpy as np
from pythonfmu import Boolean, Integer, Real, String
from pythonfmu.enums import Fmi2Causality, Fmi2Status

from ..errors import ArmcosimError
from ..fmus.catalogue import new_slave
from .fmu_instance import FmuCallError, Port, RawCalls


class LocalInstance:
    def __init__(self, model: str, name: str):
        self.name = name
        self.slave = new_slave(model, name)
        self.variables = {v.name: v for v in self.slave.vars.values()}
        self.alive = True

    @property
    def messages(self) -> list[str]:
        return [f"[{m.status.value}] {m.msg.replace('%%', '%')}" for m in self.slave.log_queue]

    def _errors(self) -> list[str]:
        return [f"[{m.status.value}] {m.msg.replace('%%', '%')}" for m in self.slave.log_queue
                if m.status >= Fmi2Status.error]

    def real_outputs(self) -> list[str]:
        return [v.name for v in self.slave.vars.values() if v.causality == Fmi2Causality.output and isinstance(v, Real)]

    def set_start(self, values: dict) -> None:
        for name, value in values.items():
            self.check(name)
            var = self.variables[name]
            cast = {Real: float, Integer: int, Boolean: bool, String: str}[type(var)] if type(var) in (
                Real, Integer, Boolean, String) else float
            if var.setter is None:
                raise FmuCallError(self.name, f"set {name}", 3, [f"{name} cannot be set"])
            var.setter(cast(value))
            if self._errors():
                raise FmuCallError(self.name, f"set {name} = {value!r}", 3, self._errors())

    def set_value(self, name: str, value) -> None:
        self.set_start({name: value})

    def initialise(self, start_time: float, stop_time: float) -> None:
        self.slave.setup_experiment(start_time, stop_time, None)
        self.slave.enter_initialization_mode()
        self.slave.exit_initialization_mode()
        if self._errors():
            raise FmuCallError(self.name, "initialisation", 3, self._errors())

    def feedthrough(self) -> set[str] | None:
        deps = self.slave.output_dependencies
        return None if deps is None else {v for inputs in deps.values() for v in inputs}

    def check(self, name: str) -> None:
        if name not in self.variables:
            raise ArmcosimError(f"{self.name} has no variable {name!r}; see the README for the variable names")

    def causality(self, name: str) -> str:
        self.check(name)
        return self.variables[name].causality.name

    def port(self, names: list[str]) -> Port:
        vr = np.array([self.variables[n].value_reference for n in names], dtype=np.uint32)
        return Port(list(names), vr, np.zeros(len(names)), vr.tolist())

    def calls(self, frame: np.ndarray) -> RawCalls:
        """The FMU's raw calls, emulated on ``frame``: an address is turned back into its offset."""
        flat, base, slave = frame.reshape(-1), frame.ctypes.data, self.slave

        def set_real(_comp, vrs, n, address) -> int:
            i = (address - base) >> 3
            slave.set_real(vrs, flat[i:i + n].tolist())
            return 0

        def get_real(_comp, vrs, n, address) -> int:
            i = (address - base) >> 3
            flat[i:i + n] = slave.get_real(vrs)
            return 0

        def do_step(_comp, t, h, _new_step) -> int:
            return 0 if slave.do_step(t, h) else 3

        return RawCalls(set_real, get_real, do_step, None)

    def read(self, port: Port) -> None:
        port.values[:] = self.slave.get_real(port.handle)

    def write(self, port: Port) -> None:
        self.slave.set_real(port.handle, port.values.tolist())

    def exchange(self, inp: Port, out: Port, t: float, h: float, read: bool = True) -> None:
        self.write(inp)
        if not self.slave.do_step(t, h):
            raise FmuCallError(self.name, f"doStep(t={t:.6f})", 3, self._errors())
        if read:
            self.read(out)

    def close(self) -> None:
        self.alive = False
