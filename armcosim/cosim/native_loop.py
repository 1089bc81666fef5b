"""The stepping loop in C (``native_loop.c``): the master's calls of a block's rows made from C, on
the FMUs' own function pointers and the same frame, instead of one ctypes call each from Python.

It is compiled once per source version with the host's C compiler (the one the native FMUs need)
into the FMU folder's ``stepper/`` (or this process's scratch folder when that is read-only), and
used where it applies: FMUs loaded through fmpy, no operator's tremor and no Integer/Boolean
connection in the run. Anywhere else, or with no compiler, or with ``ARMCOSIM_PYTHON_LOOP=1``, the
Python loop runs: it stays the reference, and the two give the same log bit for bit (tested).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
from pathlib import Path

import numpy as np

from ..filesystem import scratch
from .instance import column_offset
from .plan import Plan

SOURCE = Path(__file__).with_name("native_loop.c")
# the header it shares with the ArmOperator FMU: the human-operator model, once in C
OPERATOR = Path(__file__).parent.parent / "fmus" / "native" / "operator.h"
CALLS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep", "fmi2GetInteger/Boolean")

_VOID, _LONG, _DOUBLE = ctypes.c_void_p, ctypes.c_long, ctypes.c_double


class _Link(ctypes.Structure):
    _fields_ = [("dst", _LONG), ("this_step", _LONG), ("src", _LONG), ("gain", _DOUBLE), ("noise", _VOID)]


class _Part(ctypes.Structure):
    _fields_ = [("comp", _VOID), ("set_real", _VOID), ("get_real", _VOID), ("do_step", _VOID), ("sampled", _LONG),
                ("out_vr", _VOID), ("n_out", _LONG), ("out_col", _LONG),
                ("pre_vr", _VOID), ("n_pre", _LONG), ("pre_col", _LONG),
                ("sweep_vr", _VOID), ("n_sweep", _LONG), ("sweep_col", _LONG),
                ("conn_vr", _VOID), ("n_conn", _LONG), ("conn_col", _LONG),
                ("links", _VOID), ("n_links", _LONG),
                ("d_get", _VOID * 2), ("d_vr", _VOID * 2), ("d_n", _LONG * 2), ("d_col", _LONG * 2),
                ("n_discrete", _LONG), ("refresh", _VOID), ("n_refresh", _LONG),
                ("fmi3", _LONG), ("d_bool", _LONG * 2)]


class _Term(ctypes.Structure):
    _fields_ = [("src", _LONG), ("now", _LONG), ("amplitude", _DOUBLE), ("start", _DOUBLE), ("stop", _DOUBLE),
                ("sine", _LONG)]


class _Operator(ctypes.Structure):
    _fields_ = [("src", _LONG), ("now", _LONG), ("K", _DOUBLE), ("B", _DOUBLE), ("limit", _DOUBLE),
                ("ff_inertia", _DOUBLE), ("h", _DOUBLE), ("delay_steps", _LONG), ("n", _LONG), ("history", _VOID),
                ("count", _VOID), ("lift", _LONG), ("amplitude", _DOUBLE), ("frequency", _DOUBLE),
                ("ramp", _DOUBLE), ("lift_from", _DOUBLE), ("lift_to", _DOUBLE), ("lift_start", _DOUBLE),
                ("lift_duration", _DOUBLE)]


class _Signal(ctypes.Structure):
    _fields_ = [("col", _LONG), ("late", _LONG), ("values", _VOID), ("on", _VOID), ("terms", _VOID),
                ("n_terms", _LONG), ("op", _VOID)]


class _Plan(ctypes.Structure):
    _fields_ = [("parts", _VOID), ("n_parts", _LONG), ("pre", _VOID), ("n_pre", _LONG),
                ("state_reads", _VOID), ("n_state_reads", _LONG), ("signals", _VOID), ("n_signals", _LONG),
                ("jacobi", _LONG), ("width", _LONG), ("dwidth", _LONG), ("h", _DOUBLE),
                ("frame", _VOID), ("dframe", _VOID), ("rows", _LONG),
                ("timing", _VOID), ("twidth", _LONG), ("period_ns", _DOUBLE), ("t0_ns", ctypes.c_longlong)]


class _Failure(ctypes.Structure):
    _fields_ = [("part", _LONG), ("call", _LONG), ("status", _LONG), ("step", _LONG)]


STEPPER_FOLDER = "stepper"  # in the FMU folder: the compiled loop, beside the FMUs it steps


def library_stem() -> str:
    """The compiled loop's name before its content hash: it names the source's and the flags'
    version, so a library of another armcosim version is never taken for this one."""
    from ..builder.native import CFLAGS

    digest = hashlib.sha256(SOURCE.read_bytes() + OPERATOR.read_bytes() + " ".join(CFLAGS).encode()).hexdigest()[:16]
    return f"armcosim-loop-{digest}"


def _content(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def verified(path: Path) -> bool:
    """A cached library is used only if its bytes are the ones its name records (STEM-CONTENT.so):
    a file altered or cut short in a cache is never loaded (it could crash the process)."""
    try:
        return path.name == f"{library_stem()}-{_content(path)}.so"
    except OSError:
        return False


def library(fmu_dir: Path | None) -> Path | None:
    """The compiled loop, built if missing (with the native FMUs' compiler and flags); None when it
    cannot be built here (no compiler, or the compiler refuses). A campaign ships the client's
    library beside the FMUs, so a worker with no compiler finds it in the FMU folder."""
    from ..builder.native import CFLAGS, compile_library, compiler
    from ..errors import ArmcosimError

    stem = library_stem()
    places = ([Path(fmu_dir) / STEPPER_FOLDER] if fmu_dir else []) + [scratch.folder()]
    for place in places:
        for candidate in sorted(place.glob(f"{stem}-*.so")):
            if verified(candidate):
                return candidate
    try:
        cc = compiler()
    except ArmcosimError:
        return None
    for place in places:
        part = place / f".{stem}.{os.getpid()}.part"
        try:
            place.mkdir(parents=True, exist_ok=True)
            compile_library(cc, CFLAGS, [SOURCE], part, "the C stepper", "-lm", include=(OPERATOR.parent,))
            final = place / f"{stem}-{_content(part)}.so"
            os.replace(part, final)
            return final
        except (OSError, ArmcosimError):  # a read-only FMU folder (the compiler cannot write there): the next
            with contextlib.suppress(OSError):  # (even a missing file's unlink fails on a read-only mount)
                part.unlink(missing_ok=True)
    return None


def applies(wiring) -> bool:
    """Can this run's loop be made in C? (Every FMU through fmpy, FMI 2.0 or 3.0, no operator's
    tremor, no discrete link.)"""
    from .fmu_instance import FmuInstance

    if os.environ.get("ARMCOSIM_PYTHON_LOOP") == "1":
        return False
    if any(not isinstance(p.inst, FmuInstance) for p in wiring.order):
        return False
    if any(hasattr(p.inst, "raw_calls3") and len(p.inst.discrete_outputs()) > 64 for p in wiring.order):
        return False  # the C side widens at most 64 one-byte Booleans a call
    if any(j.operator is not None and j.operator.noise > 0 for j in wiring.injections):
        return False  # the tremor comes from the run's generator, step by step
    return not any(wiring.discrete.values())


class NativeLoop:
    """The plan of one run in C structures, and the call that steps a block's rows."""

    def __init__(self, lib: ctypes.PyDLL, wiring, plan: Plan, algorithm: str, h: float, timing=None):
        self._lib = lib
        # paced, the loop sleeps in C: called with the GIL released then (ctypes.CDLL), so that the
        # process's other threads (a live view's) run meanwhile; else the GIL stays held (PyDLL)
        paced = timing is not None and timing.pacing is not None
        self._run = (ctypes.CDLL(lib._name) if paced else self._lib).armcosim_loop
        self._run.argtypes = [_VOID, _LONG, _LONG, _LONG, _VOID]
        self._run.restype = _LONG
        pre, sweep, state_reads = plan.pre, plan.sweep, plan.state_reads
        self.keep: list = []  # every array and structure the C side points into
        w, B = wiring, wiring.rows
        index = {p.name: i for i, p in enumerate(w.order)}
        self.noise: dict[int, np.ndarray] = {}  # id(the Python loop's noise list) -> its array
        parts = (_Part * len(sweep))()
        reads = {r.p.name: r for r in pre}
        for i, step in enumerate(sweep):
            p, part = step.p, parts[i]
            calls = p.inst.calls()
            part.comp = calls.comp
            part.fmi3 = int(hasattr(p.inst, "raw_calls3"))  # an FMI 3.0 FMU: its own functions, not the wrappers
            functions = p.inst.raw_calls3() if part.fmi3 else (calls.set_real, calls.get_real, calls.do_step)
            part.set_real, part.get_real, part.do_step = (ctypes.cast(f, _VOID).value for f in functions)
            part.sampled = int(p.sampled)
            part.out_vr, part.n_out, part.out_col = p.out_port.handle, len(p.out_port.names), p.out_col
            part.pre_vr, part.n_pre, part.pre_col = p.pre_port.handle, len(p.pre_port.names), p.pre_col
            part.sweep_vr, part.n_sweep, part.sweep_col = p.sweep_port.handle, len(p.sweep_port.names), p.sweep_col
            part.conn_vr, part.n_conn, part.conn_col = p.conn_port.handle, len(p.conn_port.names), p.conn_col
            links = (_Link * max(1, len(p.connections)))()
            for j, link in enumerate(p.connections):
                noise = self.noise.setdefault(id(link.noise), np.zeros(B))
                links[j] = _Link(link.dst, int(link.this_step), link.src, link.gain, noise.ctypes.data)
            part.links, part.n_links = ctypes.addressof(links), len(p.connections)
            self.keep.append(links)
            discrete = reads[p.name].discrete_reads if p.name in reads else step.discrete_reads
            for j, d in enumerate(discrete):
                part.d_get[j] = ctypes.cast(getattr(d.d_get, "raw", d.d_get), _VOID).value
                part.d_bool[j] = int(getattr(d.d_get, "boolean", False))
                part.d_vr[j], part.d_n[j], part.d_col[j] = d.d_vrs, d.d_n, d.d_offset // 4
            part.n_discrete = len(discrete)
            refresh = np.array([index[q.q.name] for q in step.refresh] or [0], dtype=np.int64)
            self.keep.append(refresh)
            part.refresh, part.n_refresh = refresh.ctypes.data, len(step.refresh)
        pre_index = np.array([index[r.p.name] for r in pre] or [0], dtype=np.int64)
        state_index = np.array([index[r.p.name] for r in state_reads] or [0], dtype=np.int64)
        self.values: dict[str, np.ndarray] = {}
        self.on: dict[str, np.ndarray] = {}
        dynamic = [j for j in w.injections if j.dynamic]
        signals = (_Signal * max(1, len(dynamic)))()
        for i, j in enumerate(dynamic):
            terms = (_Term * max(1, len(j.state_terms)))()
            for n, (term, src, now) in enumerate(j.state_terms):
                terms[n] = _Term(src, int(now), term.amplitude, term.start, term.stop, int(term.sine))
            self.values[j.name], self.on[j.name] = np.zeros(B), np.zeros(B, dtype=np.uint8)
            op = self._operator(j) if j.operator is not None else None
            signals[i] = _Signal(j.col, int(j.late), self.values[j.name].ctypes.data, self.on[j.name].ctypes.data,
                                 ctypes.addressof(terms), len(j.state_terms), ctypes.addressof(op) if op else None)
            self.keep.append(terms)
        self.keep += [parts, pre_index, state_index, signals]
        self.plan = _Plan(ctypes.addressof(parts), len(sweep), pre_index.ctypes.data, len(pre),
                          state_index.ctypes.data, len(state_reads), ctypes.addressof(signals), len(dynamic),
                          int(algorithm == "jacobi"), w.frame.shape[1], w.discrete_frame.shape[1], h,
                          w.frame.ctypes.data, w.discrete_frame.ctypes.data, B,
                          timing.frame.ctypes.data if timing is not None else None,
                          timing.frame.shape[1] if timing is not None else 0,
                          timing.pacing.period_ns(h) if timing is not None and timing.pacing else 0.0, 0)
        self.parts = [s.p for s in sweep]
        self.failure = _Failure()
        assert column_offset(1) == 8  # the frame's columns are float64, as the C side indexes them

    def _operator(self, j) -> _Operator:
        """The operator of signal ``j`` for the C side, its ring starting from the Python one's state."""
        o, tg = j.operator, j.operator.target
        history = np.array(o.history, dtype=np.float64)
        count = np.array([o.count], dtype=np.int64)
        op = _Operator(j.operator_col, int(j.operator_now), o.K, o.B, o.limit, o.ff_inertia, o.h, o.delay_steps,
                       len(o.history), history.ctypes.data, count.ctypes.data, int(tg.kind == "lift"), tg.amplitude,
                       tg.frequency, tg.ramp, tg.lift_from, tg.lift_to, tg.lift_start, tg.lift_duration)
        self.keep += [history, count, op]
        return op

    def start(self, t0_ns: int) -> None:
        """Step 0 is released at ``t0_ns`` on the monotonic clock (what pacing counts from)."""
        self.plan.t0_ns = t0_ns

    def fill(self, wiring, block, m: int) -> None:
        """The block's noise and state-dependent signals where the C side reads them."""
        for index, noise in wiring.noise_buffers:
            if id(noise) in self.noise:
                self.noise[id(noise)][:m] = block.noise[index]
        for name, values in self.values.items():
            values[:m] = block.values[name]
            self.on[name][:m] = block.on[name]

    def step(self, first_row: int, end_row: int, k0: int):
        """Rows [first_row, end_row) from step k0: the rows done, and (participant, call, status, step)
        of a failure, else None."""
        done = self._run(ctypes.addressof(self.plan), first_row, end_row, k0, ctypes.addressof(self.failure))
        if done == end_row - first_row:
            return done, None
        f = self.failure
        return done, (self.parts[f.part], CALLS[f.call], int(f.status), int(f.step))


def native_loop(wiring, plan: Plan, algorithm: str, h: float, fmu_dir, timing=None) -> NativeLoop | None:
    """The C loop for this run, or None (the Python loop runs)."""
    if not applies(wiring):
        return None
    path = library(fmu_dir)
    if path is None:
        return None
    try:
        lib = ctypes.PyDLL(str(path))  # the GIL held, as the Python loop's calls hold it
        return NativeLoop(lib, wiring, plan, algorithm, h, timing)
    except (OSError, AttributeError):  # a library this machine cannot load, or one without the loop's entry
        return None
