"""What the master asks of an FMU instance, whichever way it is driven: the ``Instance`` protocol,
and the small types it speaks in (ports, raw calls, logged messages, call errors).

Two backends implement it: ``FmuInstance`` (a built FMU through fmpy and its C functions) and
``LocalInstance`` (the same slave classes in this process, the reference the FMU run must
reproduce bit for bit). The hot calls take memory addresses: the master lets ``fmi2GetReal``
write straight into the rows it logs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL = range(5)


class LoggedMessage(NamedTuple):
    """One message an instance logged, with its FMI status (``FMI_ERROR`` and up are errors)."""

    status: int
    text: str

    def __str__(self) -> str:
        return f"[{self.status}] {self.text}"


def errors(messages: list[LoggedMessage]) -> list[LoggedMessage]:
    """The messages at error status or worse: what makes a call a failure."""
    return [m for m in messages if m.status >= FMI_ERROR]


class FmuCallError(RuntimeError):
    """An FMU answered a failure status (discard, error, fatal) or logged an error; ``messages``
    holds what it logged, and the message names the instance, the call and the FMU's own reason."""

    def __init__(self, instance: str, call: str, status: int, messages: list[LoggedMessage]):
        # the FMU's own explanation, not pythonfmu's generic "Fatal py exception" that follows it
        ours = errors(messages)
        detail = str(ours[-1]) if ours else (str(messages[-1]) if messages else "no message")
        super().__init__(f"{instance}: {call} returned status {status}: {detail}")
        self.instance, self.call, self.status, self.messages = instance, call, status, messages


@dataclass
class Port:
    """A fixed set of Real variables read or written in one call: their value references, and the
    ``handle`` the raw calls take for them (an address for an FMU, a list for in-process slaves)."""

    names: list[str]
    vr: np.ndarray
    handle: object


@dataclass(frozen=True)
class RawCalls:
    """An instance's hot FMI functions, each returning the FMI status (> ``FMI_WARNING`` fails):
    ``set_real(comp, port.handle, n, address)``, ``get_real(comp, port.handle, n, address)`` with
    ``address`` that of n contiguous float64 values, and ``do_step(comp, t, h, 1)``."""

    set_real: Callable
    get_real: Callable
    do_step: Callable
    comp: object


class Instance(Protocol):
    """The calls the master makes on an FMU instance."""

    name: str
    messages: list[LoggedMessage]

    def real_outputs(self) -> list[str]:
        """The names of its Real outputs, in declaration order."""

    def check(self, name: str) -> None:
        """Raise ArmcosimError naming ``name`` unless it is one of its variables."""

    def causality(self, name: str) -> str:
        """'parameter', 'input', 'output', ... of a variable."""

    def unit(self, name: str) -> str:
        """The unit its model description declares for a variable ('' when none)."""

    def feedthrough(self) -> set[str] | None:
        """The inputs some output follows without a doStep; None when that is not declared."""

    def port(self, names: list[str]) -> Port:
        """A port over these Real variables."""

    def set_start(self, values: dict) -> None:
        """Start values by name, each set as its declared type; FmuCallError if refused."""

    def set_value(self, name: str, value) -> None:
        """One value of any type during the run (an event); FmuCallError if refused."""

    def discrete_outputs(self) -> list[str]:
        """The names of its Integer and Boolean outputs."""

    def discrete_reader(self, kind: str, names: list[str]) -> tuple[Callable, object]:
        """(call, handle): ``call(comp, handle, n, address)`` writes the n Integer or Boolean
        values of ``names`` as int32 at ``address``."""

    def value_type(self, name: str) -> str:
        """'Real', 'Integer', 'Boolean' or 'String'."""

    def get_value(self, name: str):
        """One value of any type but String, during the run."""

    def initialise(self, start_time: float, stop_time: float) -> None:
        """Set up the experiment and pass initialisation; FmuCallError naming the refusal."""

    def calls(self) -> RawCalls:
        """The raw hot calls."""

    def close(self) -> None:
        """Terminate and free; safe to call twice and after a failure."""


def row_addresses(frame: np.ndarray, dtype=np.float64) -> list[int]:
    """The address of each row of a frame, for the raw calls: which is only right for a C-ordered
    array of the type the calls write (float64 for Reals, int32 for Integers and Booleans), so that
    is asserted here, the one place the master turns arrays into addresses."""
    if frame.dtype != dtype or not frame.flags.c_contiguous or frame.ndim != 2:
        raise ValueError(f"the frame must be a C-contiguous 2-D {np.dtype(dtype).name} array")
    base, stride = frame.ctypes.data, frame.strides[0]
    return [base + r * stride for r in range(frame.shape[0])]


def column_offset(col: int) -> int:
    """Bytes from a row's address to its column ``col`` (float64 columns)."""
    return col * 8
