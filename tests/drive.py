"""Drive one instance through the very calls the master makes: its raw ``calls()`` on addresses of
a row of float64 memory, statuses checked as the master checks them, plus the errors an FMU logs
during a call (pythonfmu's fmi2SetReal cannot return fmi2Error; our slaves log one instead)."""

from __future__ import annotations

import numpy as np

from armcosim.cosim.instance import FMI_WARNING, FmuCallError, Port, column_offset, errors, row_addresses


class Driver:
    def __init__(self, inst):
        self.inst, self.c = inst, inst.calls()
        self.row = np.zeros((1, 64))
        self.address = row_addresses(self.row)[0]

    def _checked(self, call: str, status: int, logged_before: int) -> None:
        if status > FMI_WARNING or errors(self.inst.messages[logged_before:]):
            raise FmuCallError(self.inst.name, call, max(status, 3), self.inst.messages)

    def write(self, port: Port, values, col: int = 0) -> None:
        n = len(port.names)
        self.row[0, col:col + n] = values
        before = len(self.inst.messages)
        self._checked("fmi2SetReal", self.c.set_real(self.c.comp, port.handle, n, self.address + column_offset(col)),
                      before)

    def read(self, port: Port, col: int = 32) -> list[float]:
        n = len(port.names)
        before = len(self.inst.messages)
        self._checked("fmi2GetReal", self.c.get_real(self.c.comp, port.handle, n, self.address + column_offset(col)),
                      before)
        return self.row[0, col:col + n].tolist()

    def step(self, t: float, h: float) -> None:
        before = len(self.inst.messages)
        self._checked(f"fmi2DoStep(t={t:.6f})", self.c.do_step(self.c.comp, t, h, 1), before)

    def exchange(self, inp: Port, values, out: Port, t: float, h: float) -> list[float]:
        self.write(inp, values)
        self.step(t, h)
        return self.read(out)
