"""One FMU instance driven through fmpy, with preallocated value-reference arrays and raw C calls.

fmpy's convenience calls (``setReal``, ``getReal``) build ctypes arrays on every call; at 1 kHz
that allocation is most of a step's cost. A ``Port`` binds a fixed list of variables once; the hot
calls (:meth:`FmuInstance.calls`) take plain addresses, so the master can let ``fmi2GetReal`` write
straight into its log rows. They are loaded through ``ctypes.PyDLL``: the GIL stays held across
the call, which suits pythonfmu FMUs (they take it again at once to run their Python slave) and
saves its release and re-acquisition on every call. The library is the one fmpy loads: its path
is worked out here and handed to fmpy, so both load the same file (``dlopen`` returns one handle).
"""

from __future__ import annotations

import ctypes
import functools
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from fmpy import extract, platform, read_model_description, sharedLibraryExtension
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from ..errors import ArmcosimError
from ..filesystem import scratch
from ..filesystem.unpacking import check_room, unpack_error
from .instance import FMI_ERROR, FmuCallError, LoggedMessage, Port, RawCalls, errors

_UNPACKED: dict[str, str] = {}  # FMU file (path, size, mtime) -> where this process unpacked it
_DESCRIPTIONS: dict[str, object] = {}  # FMU file (path, size, mtime) -> its parsed model description
_IDLE: dict[str, list] = {}  # FMU library -> fmpy wrappers of it whose instance was freed
scratch.on_remove(_UNPACKED.clear)
scratch.on_remove(_IDLE.clear)


def wrapper(library: str, name: str, make: Callable):
    """fmpy's wrapper of an FMU's library for a new instance named ``name``: one whose instance
    was freed, else ``make()``. Making one binds every FMI function of the library anew (3.4 ms:
    a campaign's every run made two); the library itself stays loaded for the process either way."""
    idle = _IDLE.get(library)
    if idle:
        fmu = idle.pop()
        fmu.instanceName = name
        return fmu
    return make()


def release(library: str, fmu, free_call: str) -> None:
    """Free ``fmu``'s instance and keep the wrapper for the library's next instance (not fmpy's
    freeInstance: that unloads the library too). A wrapper whose free failed is not kept."""
    getattr(fmu, free_call)(fmu.component)
    fmu.component = None
    _IDLE.setdefault(library, []).append(fmu)


def _file_key(path: Path) -> str:
    """One FMU file as it is now: its path, size and modification time."""
    stat = path.stat()
    return f"{_resolved(os.path.abspath(path))}:{stat.st_size}:{stat.st_mtime_ns}"


@functools.lru_cache(maxsize=64)
def _resolved(path: str) -> str:
    """``path`` with its links resolved, once per process (a campaign's worker asks at every run)."""
    return str(Path(path).resolve())


def model_description(path: Path, name: str):
    """The FMU's model description (fmpy's, read-only), parsed once per process per file, as
    ``unpacked`` unpacks it once: a campaign's worker instantiates the same FMUs at every run.
    Not validated again: the FMUs are validated by fmpy where they are built (validation loads
    the XSDs and lark, a sixth of a short run's whole process); a file that is not a model
    description at all is refused, naming the instance."""
    key = _file_key(path)
    if key not in _DESCRIPTIONS:
        try:
            _DESCRIPTIONS[key] = read_model_description(str(path), validate=False)
        except Exception as exc:  # lxml's XMLSyntaxError, a zip without modelDescription.xml, ...
            raise ArmcosimError(f"{name}: {path.name} has no readable modelDescription.xml "
                                f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
    return _DESCRIPTIONS[key]


def unpacked(path: Path) -> str:
    """The folder this process unpacked ``path`` into, unpacking it the first time: every run and
    instance of one FMU shares one copy, so its library is loaded once (a new copy per run would be
    a new library in memory each time). It lies in this process's scratch folder (``scratch``),
    removed when the process ends."""
    key = _file_key(path)
    if key not in _UNPACKED:
        folder = tempfile.mkdtemp(prefix=f"{path.stem}-", dir=scratch.folder())
        try:
            with zipfile.ZipFile(path) as z:
                check_room(path, z.infolist(), folder)
            _UNPACKED[key] = extract(str(path), unzipdir=folder)
        except OSError as exc:
            raise unpack_error(path, folder, exc) from None
    return _UNPACKED[key]



_VOID, _SIZE, _DOUBLE, _INT = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double, ctypes.c_int


def _raw_functions(library_path: str) -> tuple[Callable, Callable, Callable]:
    lib = ctypes.PyDLL(library_path)  # the same library fmpy loaded: dlopen returns its handle
    set_real, get_real, do_step = lib.fmi2SetReal, lib.fmi2GetReal, lib.fmi2DoStep
    for f in (set_real, get_real):
        f.argtypes, f.restype = [_VOID, _VOID, _SIZE, _VOID], _INT
    do_step.argtypes, do_step.restype = [_VOID, _DOUBLE, _DOUBLE, _INT], _INT
    return set_real, get_real, do_step


class FmuInstance:
    """One instance of an FMI 2.0 FMU, unpacked once per process (see :func:`unpacked`).
    ``fmu_open.open_instance`` picks this class or ``Fmu3Instance`` by the FMU's version."""

    # the FMI 2.0 type names the master speaks in, by the FMU's own (an FMI 3.0 FMU's Float64 is a Real)
    TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"}
    FREE_CALL = "fmi2FreeInstance"

    def __init__(self, path: str | Path, name: str):
        path = Path(path)
        self.name = name
        self.path = path
        self.md = model_description(path, name)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[LoggedMessage] = []
        folder, identifier = unpacked(path), self.md.coSimulation.modelIdentifier
        self._library = os.path.join(os.path.abspath(folder), "binaries", self._platform(), identifier +
                                     sharedLibraryExtension)
        self.fmu = self._instantiate(folder, identifier)
        self._comp = self.fmu.component
        self._set, self._get, self._do_step = self._raw_functions(self._library)
        self._ports: list[np.ndarray] = []
        self.alive = True

    def _platform(self) -> str:
        return platform

    def _instantiate(self, folder: str, identifier: str):
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        from fmpy.fmi2 import calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, free

        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # no fmpy logger proxy: it keeps one global callback, so every instance's messages would land
        # with the last instance created (pythonfmu passes plain strings, no printf arguments)
        try:
            fmu = wrapper(self._library, self.name, lambda: FMU2Slave(
                guid=self.md.guid, unzipDirectory=folder, modelIdentifier=identifier, instanceName=self.name,
                libraryPath=self._library))
        except Exception as exc:  # no binary for this platform, or one this machine cannot load
            raise ArmcosimError(f"{self.name}: {self.path.name} cannot be loaded here: {exc}") from None
        try:
            fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception:  # fmi2Instantiate returned NULL: a changed GUID, say
            said = "; ".join(m.text for m in self.messages) or "no message"
            raise ArmcosimError(f"{self.name}: {self.path.name} refused to be instantiated ({said})") from None
        return fmu

    def _raw_functions(self, library_path: str) -> tuple[Callable, Callable, Callable]:
        return _raw_functions(library_path)

    def type_of(self, name: str) -> str:
        """The variable's type in FMI 2.0's names (Real, Integer, Boolean, String)."""
        kind = self.variables[name].type
        if kind not in self.TYPES:
            raise ArmcosimError(f"{self.name}.{name} is of type {kind}, which armcosim does not exchange "
                                f"({', '.join(self.TYPES)})")
        return self.TYPES[kind]

    def _on_log(self, env, instance, status, category, message) -> None:
        # the FMUs send printf format strings with '%' doubled (see fmi_base.GuardedSlave.log)
        text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
        self.messages.append(LoggedMessage(int(status), text))

    def real_outputs(self) -> list[str]:
        """The names of its Real outputs, in declaration order (what the master logs)."""
        return [v.name for v in self.md.modelVariables if v.causality == "output" and self.type_of(v.name) == "Real"]

    def check(self, name: str) -> None:
        """Refuse, in one line naming the instance, a variable the FMU does not declare."""
        if name not in self.variables:
            raise ArmcosimError(f"{self.name} ({self.md.modelName}) has no variable {name!r}; see "
                                f"'fmpy info' of its FMU or the README for the variable names")

    def set_start(self, values: dict) -> None:
        """Set parameters/inputs before initialisation, each by its declared type."""
        for name, value in values.items():
            self.check(name)
            self._guarded(f"set {name}", f"set {name} = {value!r}", self._set_one, name, value)

    def _guarded(self, call: str, refused: str, fn, *args) -> None:
        """``fn(*args)``, a call into the FMU: an exception is FmuCallError naming ``call``, an error
        the FMU logged one naming ``refused`` (with the FMU's own message)."""
        try:
            fn(*args)
        except Exception as exc:
            raise FmuCallError(self.name, call, FMI_ERROR,
                               self.messages or [LoggedMessage(FMI_ERROR, str(exc))]) from None
        if errors(self.messages[-1:]):
            raise FmuCallError(self.name, refused, FMI_ERROR, self.messages)

    def _set_one(self, name: str, value) -> None:
        kind, vr = self.type_of(name), [self.variables[name].valueReference]
        if kind == "Real":
            self.fmu.setReal(vr, [float(value)])
        elif kind == "Integer":
            self.fmu.setInteger(vr, [int(value)])
        elif kind == "Boolean":
            self.fmu.setBoolean(vr, [bool(value)])
        elif kind == "String":
            self.fmu.setString(vr, [str(value)])

    def _enter_initialisation(self, start_time: float, stop_time: float) -> None:
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.fmu.enterInitializationMode()

    def initialise(self, start_time: float, stop_time: float) -> None:
        """Set up the experiment and leave initialisation; the FMU's own refusal (a parameter out of range) raises
        FmuCallError with its message."""
        try:
            self._enter_initialisation(start_time, stop_time)
        except Exception:
            raise FmuCallError(self.name, "initialisation", FMI_ERROR, self.messages) from None
        if errors(self.messages[-1:]):
            raise FmuCallError(self.name, "initialisation", FMI_ERROR, self.messages)
        try:
            self.fmu.exitInitializationMode()
        except Exception:
            raise FmuCallError(self.name, "initialisation", FMI_ERROR, self.messages) from None
        if errors(self.messages):
            raise FmuCallError(self.name, "initialisation", FMI_ERROR, self.messages)

    def port(self, names: list[str]) -> Port:
        """A fixed set of Real variables for the hot calls: their value references in an array kept alive with the
        instance, handed over by address."""
        for n in names:
            self.check(n)
            if self.type_of(n) != "Real":
                raise TypeError(f"{self.name}.{n} is {self.type_of(n)}; ports carry Reals")
        vr = np.array([self.variables[n].valueReference for n in names], dtype=np.uint32)
        self._ports.append(vr)  # the handle is its address: keep the array alive with the instance
        return Port(list(names), vr, vr.ctypes.data)

    def discrete_outputs(self) -> list[str]:
        """The names of its Integer and Boolean outputs (logged into the discrete frame)."""
        return [v.name for v in self.md.modelVariables
                if v.causality == "output" and self.type_of(v.name) in ("Integer", "Boolean")]

    def discrete_reader(self, kind: str, names: list[str]) -> tuple[Callable, int]:
        """(fmi2GetInteger or fmi2GetBoolean, the handle of ``names``): the call writes their n
        int32 values at an address, as get_real does float64 ones."""
        lib = ctypes.PyDLL(self._library)
        get = getattr(lib, f"fmi2Get{kind}")
        get.argtypes, get.restype = [_VOID, _VOID, _SIZE, _VOID], _INT
        vr = np.array([self.variables[n].valueReference for n in names], dtype=np.uint32)
        self._ports.append(vr)
        return get, vr.ctypes.data

    def calls(self) -> RawCalls:
        """The FMU's own fmi2SetReal, fmi2GetReal and fmi2DoStep, on its component."""
        return RawCalls(self._set, self._get, self._do_step, self._comp)

    def feedthrough(self) -> set[str] | None:
        """The inputs some output follows without a doStep, from ModelStructure; None when an
        output declares no dependencies (it may then depend on every input)."""
        out: set[str] = set()
        for unknown in self.md.outputs:
            if unknown.dependencies is None:
                return None
            out.update(v.name for v in unknown.dependencies)
        return out

    def causality(self, name: str) -> str:
        """The variable's causality as the modelDescription declares it."""
        self.check(name)
        return self.variables[name].causality

    def unit(self, name: str) -> str:
        """The variable's unit, its declared type's where it names none ('' when neither does)."""
        self.check(name)
        var = self.variables[name]
        declared = var.declaredType.unit if var.declaredType is not None else None
        return var.unit or declared or ""

    def set_value(self, name: str, value) -> None:
        """Occasional writes (events): any type."""
        self.set_start({name: value})

    def value_type(self, name: str) -> str:
        """The variable's type in FMI 2.0's names, after checking it exists."""
        self.check(name)
        return self.type_of(name)

    def _get_one(self, name: str):
        vr = [self.variables[name].valueReference]
        get = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}
        return get[self.type_of(name)](vr)[0]

    def get_value(self, name: str):
        """One value of any type but String (a Boolean connection, each step)."""
        try:
            return self._get_one(name)
        except Exception:
            raise FmuCallError(self.name, f"get {self.type_of(name)} {name}", FMI_ERROR, self.messages) from None

    def close(self) -> None:
        """Terminate and free the instance once; a failing FMU's refusals here are not errors."""
        if not self.alive:
            return
        self.alive = False
        try:
            self.fmu.terminate()
        except Exception:
            pass
        try:
            release(self._library, self.fmu, self.FREE_CALL)
        except Exception:
            pass

