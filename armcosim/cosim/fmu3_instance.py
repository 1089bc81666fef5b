"""One instance of an FMI 3.0 co-simulation FMU, behind the same interface as an FMI 2.0 one.

The master speaks FMI 2.0's names (Real, Integer, Boolean, String) and scalar variables; an FMI 3.0
FMU has Float64, Int32, ... and array variables. Here the two meet: the types are mapped, an
element name such as ``Af[2,3]`` (the FMI 2.0 interface's scalar) is set as its place in the array
``Af`` (row-major, as FMI 3.0 serialises arrays), and the hot calls keep the FMI 2.0 shapes the
Python loop makes (``set_real(comp, vr, n, address)``), adding the value count and the step's
out-arguments of FMI 3.0; the C stepper calls the FMU's own FMI 3.0 functions (``raw_calls3``).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable

import numpy as np
from fmpy import platform_tuple
from fmpy.fmi3 import FMU3Slave

from ..errors import ArmcosimError
from .fmu_instance import FmuInstance, wrapper
from .instance import LoggedMessage

_VOID, _SIZE, _DOUBLE, _INT, _BOOL = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double, ctypes.c_int, ctypes.c_bool


def _array_starts(var) -> list:
    """The start values of an array variable, row-major (its declared size of zeros when it has none)."""
    size = math.prod(int(d.start) for d in var.dimensions)
    values = str(var.start).split() if var.start is not None else []
    if var.type == "Boolean":
        values = [v in ("true", "1") for v in values]
    else:
        values = [float(v) if var.type == "Float64" else int(v) for v in values]
    return values + [0] * (size - len(values)) if len(values) < size else values


_CASTS = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


def element_places(md) -> dict[str, tuple[str, int]]:
    """Each element of an FMI 3.0 description's arrays, by its FMI 2.0 name (``Af[2,3]``, from 1), as
    (the array's name, its row-major place)."""
    out = {}
    for var in md.modelVariables:
        if var.dimensions:
            shape = [int(d.start) for d in var.dimensions]
            for flat, index in enumerate(np.ndindex(*shape)):
                out[f"{var.name}[{','.join(str(i + 1) for i in index)}]"] = (var.name, flat)
    return out


class Fmu3Instance(FmuInstance):
    """One instance of an FMI 3.0 FMU (see the module's docstring)."""

    TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
    FREE_CALL = "fmi3FreeInstance"

    def __init__(self, path, name: str):
        super().__init__(path, name)
        # each element of an array, by its FMI 2.0 name, as (the array, its row-major place)
        self.elements = {name: (self.variables[array], flat) for name, (array, flat) in element_places(self.md).items()}
        self._arrays = {v.name: _array_starts(v) for v in self.md.modelVariables if v.dimensions}

    def _platform(self) -> str:
        return platform_tuple

    def _instantiate(self, folder: str, identifier: str):
        try:
            fmu = wrapper(self._library, self.name, lambda: FMU3Slave(
                guid=self.md.guid, unzipDirectory=folder, modelIdentifier=identifier, instanceName=self.name))
        except Exception as exc:  # no binary for this platform, or one this machine cannot load
            raise ArmcosimError(f"{self.name}: {self.path.name} cannot be loaded here: {exc}") from None
        try:
            fmu.instantiate(loggingOn=True, logMessage=self._on_log3)
        except Exception:  # fmi3InstantiateCoSimulation returned NULL: a changed token, say
            said = "; ".join(m.text for m in self.messages) or "no message"
            raise ArmcosimError(f"{self.name}: {self.path.name} refused to be instantiated ({said})") from None
        return fmu

    def _on_log3(self, env, status, category, message) -> None:
        # FMI 3.0 messages are plain text, not printf formats
        self.messages.append(LoggedMessage(int(status), message.decode("utf-8", "replace") if message else ""))

    def _raw_functions(self, library_path: str) -> tuple[Callable, Callable, Callable]:
        lib = ctypes.PyDLL(library_path)  # the library fmpy loaded (dlopen returns its handle)
        set_f, get_f, step_f = lib.fmi3SetFloat64, lib.fmi3GetFloat64, lib.fmi3DoStep
        for f in (set_f, get_f):
            f.argtypes, f.restype = [_VOID, _VOID, _SIZE, _VOID, _SIZE], _INT
        step_f.argtypes, step_f.restype = [_VOID, _DOUBLE, _DOUBLE, _BOOL, _VOID, _VOID, _VOID, _VOID], _INT
        flags = (_BOOL * 3)()
        last = _DOUBLE()
        out = [ctypes.addressof(flags) + i for i in range(3)] + [ctypes.addressof(last)]
        self._step_out = (flags, last)  # kept alive with the instance
        self._raw3 = (set_f, get_f, step_f)

        def set_real(comp, vr, n, address) -> int:
            return set_f(comp, vr, n, address, n)

        def get_real(comp, vr, n, address) -> int:
            return get_f(comp, vr, n, address, n)

        def do_step(comp, t, h, no_set_prior) -> int:
            return step_f(comp, t, h, bool(no_set_prior), *out)

        return set_real, get_real, do_step

    def raw_calls3(self) -> tuple[Callable, Callable, Callable]:
        """The FMU's own fmi3SetFloat64, fmi3GetFloat64 and fmi3DoStep (for the C stepper)."""
        return self._raw3

    def type_of(self, name: str) -> str:
        """An array element's type is its array's; the rest as in FMI 2.0."""
        if name in self.elements:
            return self.TYPES[self.elements[name][0].type]
        return super().type_of(name)

    def check(self, name: str) -> None:
        """An element of an array (Af[2,3]) is a variable too."""
        if name not in self.elements:
            super().check(name)

    def causality(self, name: str) -> str:
        """An array element's causality is its array's."""
        return self.elements[name][0].causality if name in self.elements else super().causality(name)

    def unit(self, name: str) -> str:
        """An array element's unit is its array's."""
        if name in self.elements:
            return self.elements[name][0].unit or ""
        return super().unit(name)

    def set_start(self, values: dict) -> None:
        """As FMI 2.0's, with the elements of one array gathered into one call (``Af``'s 144
        elements set one by one would send the whole array 144 times)."""
        arrays: dict[str, None] = {}  # the arrays to send, in the order first named
        scalars = {}
        for name, value in values.items():
            self.check(name)
            if name in self.elements:
                var, flat = self.elements[name]
                self._arrays[var.name][flat] = _CASTS[self.type_of(name)](value)
                arrays[var.name] = None
            else:
                scalars[name] = value
        super().set_start(scalars)
        for array in arrays:
            self._guarded(f"set {array}", f"set {array}", self._send_array, array)

    def _send_array(self, array: str) -> None:
        """The whole of an array, as this instance holds it, in one set call."""
        setter = self._setters()[self.TYPES[self.variables[array].type]]
        setter([self.variables[array].valueReference], list(self._arrays[array]))

    def _setters(self) -> dict:
        return {"Real": self.fmu.setFloat64, "Integer": self.fmu.setInt32, "Boolean": self.fmu.setBoolean,
                "String": self.fmu.setString}

    def _set_one(self, name: str, value) -> None:
        cast = _CASTS[self.type_of(name)]
        if name in self.elements:  # the whole array, with this element changed
            var, flat = self.elements[name]
            self._arrays[var.name][flat] = cast(value)
            self._send_array(var.name)
            return
        self._setters()[self.type_of(name)]([self.variables[name].valueReference], [cast(value)])

    def _enter_initialisation(self, start_time: float, stop_time: float) -> None:
        self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)

    def _get_one(self, name: str):
        get = {"Real": self.fmu.getFloat64, "Integer": self.fmu.getInt32, "Boolean": self.fmu.getBoolean}
        if name in self.elements:
            var, flat = self.elements[name]
            return get[self.type_of(name)]([var.valueReference], len(self._arrays[var.name]))[flat]
        return get[self.type_of(name)]([self.variables[name].valueReference])[0]

    def discrete_reader(self, kind: str, names: list[str]) -> tuple[Callable, int]:
        """(a getter, the handle of ``names``): the call writes their n values as int32 at an
        address, as FMI 2.0's fmi2GetInteger and fmi2GetBoolean do (an FMI 3.0 Boolean is one byte:
        read into a buffer, then widened)."""
        lib = ctypes.PyDLL(self._library)
        get = getattr(lib, "fmi3GetInt32" if kind == "Integer" else "fmi3GetBoolean")
        get.argtypes, get.restype = [_VOID, _VOID, _SIZE, _VOID, _SIZE], _INT
        vr = np.array([self.variables[n].valueReference for n in names], dtype=np.uint32)
        self._ports.append(vr)
        if kind == "Integer":
            def read(comp, handle, n, address) -> int:
                return get(comp, handle, n, address, n)
            read.raw, read.boolean = get, False  # for the C stepper: the function and how it writes
            return read, vr.ctypes.data
        buffer = (_BOOL * len(names))()
        self._ports.append(buffer)

        def read_booleans(comp, handle, n, address) -> int:
            status = get(comp, handle, n, buffer, n)
            (ctypes.c_int32 * n).from_address(address)[:] = [int(b) for b in buffer[:n]]
            return status

        read_booleans.raw, read_booleans.boolean = get, True
        return read_booleans, vr.ctypes.data
