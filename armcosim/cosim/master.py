"""The co-simulation master: fixed-step Gauss-Seidel (default) or Jacobi over fmpy FMU instances.

Per communication step k (t_k = k·h):
1. events due at t_k are applied (set an FMU input, enable or disable an injected signal);
2. injected signals (human torque, disturbance, noise) are evaluated at t_k and written into the
   plants they drive, and the plants' outputs are read: a direct feedthrough such as the torque
   sensor then shows the torque of t_k. A state-dependent signal (30 sin θ, the operator model)
   sees its plant at t_k: into an input that no output follows (the FMUs declare their output
   dependencies) it is written with the sweep, after the read; into a feedthrough input, or into an
   FMU that declares nothing, its plant is read once more before the write. One that reads a
   controller sees that controller's latest outputs, those of t_{k−1};
3. Gauss-Seidel, in scenario order (controllers first): each FMU's connected inputs are gathered
   from the latest outputs of their sources (+ seeded noise on the connection), then it steps. A
   controller therefore samples the plant at t_k and the plant applies that very u[k] over
   [t_k, t_k+1): zero delay, as a digital controller with ZOH output sees it. Jacobi gathers every
   connected input before any FMU steps: the plant then applies u[k−1], one step of delay;
4. every FMI call reads or writes its values in the step's row of one preallocated frame, which
   is what gets logged: nothing is copied per step, and the frame goes to MCAP every ``flush_steps``.

Log times: a plant's outputs are logged at the time they refer to (state at t_k, read before its
step k); a sampled controller's outputs after its step k (u[k] holds over [t_k, t_k+1)). Inputs are
logged with the step whose interval they are applied over.

The loop's FMI calls are made from C where that applies (``native_loop``: every FMU through fmpy,
no operator model, no Integer/Boolean connection): the same calls in the same order on the same
frame, for the rows between two events; the Python loop below is the reference and the fallback.
Each block's noise and signals are drawn when the block starts (``manipulators.Realisation``), so a
run's memory is bounded by its block, not by its duration.

A run that fails (an FMU error, a non-finite or diverging value) stops at once, keeps its log up to
that step, and records the diagnosis in the log's ``result`` metadata. The master keeps the
algorithm (here), the wiring and frame (``wiring.py``), the plan of the calls per step
(``plan.py``), the observers (the MCAP logger) and the manipulators (signals, noise) apart.
"""

from __future__ import annotations

import json
import math
import platform
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__, provenance
from ..builder import folder as fmu_folder
from ..builder.native import scenario_fmus
from ..errors import ArmcosimError
from ..fmus import SAMPLED_MODELS
from ..mcaplog import BASE_ATTACHMENT, LogSelection, McapLogWriter
from ..scenario import Scenario, split_ref
from .fmu_open import open_instance
from .instance import FMI_WARNING, FmuCallError, column_offset, errors, row_addresses
from .manipulators import evaluate
from .native_loop import native_loop
from .observers import FoxgloveLayout, Observer, Observers
from .plan import Plan, build_plan
from .start_values import start_values
from .timing import PACED_ROWS, TOPIC, Pace, StepTiming, pace
from .wiring import Participant, Wiring


@dataclass
class RunResult:
    """What a run returns: its log, how far it got and why it stopped, and how long it took."""
    log_path: Path
    steps: int
    completed: bool
    diagnosis: str | None
    wall_seconds: float
    sim_seconds: float
    designs: dict = field(default_factory=dict)
    loop_seconds: float = math.nan  # the stepping loop alone (no FMU loading, no design)
    interrupted: bool = False  # stopped by SIGINT / SIGTERM
    realtime: dict = field(default_factory=dict)  # a paced run's summary (the log's 'realtime' metadata)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the stepping loop."""
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf


class Diverged(RuntimeError):
    """A plant output left its bound or became non-finite."""


class Interrupted(RuntimeError):
    """SIGINT or SIGTERM arrived: the run stops between two steps, never inside an FMU call."""


class _StopSignals:
    """While a run lasts, SIGINT and SIGTERM only raise a flag that the loop reads between steps:
    a KeyboardInterrupt raised inside an FMU call would take pythonfmu's fatal-exception path
    (freed objects used later). Only in the main thread, where Python delivers signals."""

    SIGNALS = ("SIGINT", "SIGTERM")

    def __init__(self, external=None):
        self.received: str | None = None
        self.external = external  # a callable polled between blocks: True stops the run as a signal does
        self._previous: dict = {}

    def __enter__(self):
        # a campaign's worker leaves SIGINT and SIGTERM to the campaign (it ignores them): a run it
        # was given is finished and recorded, whatever reaches the process group
        ignored = all(signal.getsignal(getattr(signal, name)) is signal.SIG_IGN for name in self.SIGNALS)
        if threading.current_thread() is threading.main_thread() and not ignored:
            for name in self.SIGNALS:
                number = getattr(signal, name)
                self._previous[number] = signal.signal(number, self._on_signal)
        return self

    def _on_signal(self, number, frame) -> None:
        self.received = signal.Signals(number).name

    def __exit__(self, *exc) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)


def _describe(writer: Observer, scenario: Scenario, seed: int, parameters: dict | None, designs: dict,
              backend: str, paths: dict[str, Path]) -> None:
    """What every observer learns before the first step: the run's metadata and attachments.

    Besides the scenario's settings: what made the run (armcosim's version and commit, each FMU
    file's kind and SHA-256), where and when (host, UTC date)."""
    kinds = {name: e.kind if backend == "fmu" else "local" for name, e in scenario.fmus.items()}
    fmus = {name: {"kind": kinds[name], "file": path.name, "sha256": provenance.sha256(path)}
            for name, path in paths.items()}
    writer.add_metadata("run", {"scenario": scenario.name, "seed": seed, "step": scenario.step,
                                "duration": scenario.duration, "algorithm": scenario.algorithm,
                                "armcosim": __version__, "commit": provenance.commit() or "",
                                "date": provenance.now_utc(), "host": provenance.host(),
                                "python": platform.python_version(),
                                "numpy": np.__version__, "parameters": json.dumps(parameters or {}),
                                "kinds": json.dumps(kinds), "fmus": json.dumps(fmus),
                                "log": json.dumps(scenario.log)})  # what the file keeps ([log]; {}: all)
    writer.add_attachment("scenario.toml", scenario.text.encode(), "application/toml")
    for name, text in scenario.bases.items():  # what the scenario builds on, so the log stands alone
        writer.add_attachment(f"{BASE_ATTACHMENT}{name}", text.encode(), "application/toml")
    for name, design in designs.items():
        writer.add_attachment(f"design_{name}.json", json.dumps(design, indent=1).encode(), "application/json")


class _Stepper:
    """The stepping loop; it keeps what it has done so that a failure still flushes every row."""

    def __init__(self, scenario: Scenario, wiring: Wiring, writer: Observer, rows: int, progress,
                 stop: _StopSignals | None = None, fmu_dir: Path | None = None, timing: StepTiming | None = None,
                 live=None):
        self.scenario, self.wiring, self.writer, self.rows, self.progress = scenario, wiring, writer, rows, progress
        self.timing = timing  # step times (and pacing) or None
        self.live = live  # a live.LiveView, handed the rows as they are computed, or None
        self.t0_ns = 0  # the monotonic clock at step 0's release
        self.wall_ns = 0  # from step 0's release to the last step's end
        self.stop = stop or _StopSignals()
        self.done = 0  # completed steps
        self.row = 0  # completed steps not yet flushed
        self.discrete_values: dict = {}  # (participant, variable) -> the Integer / Boolean input's value
        self.fmu_dir = fmu_dir  # where the C stepper is compiled to (else the scratch folder)
        self.loop_kind = "python"

    def flush(self) -> None:
        rows, h = self.row, self.scenario.step
        if rows:
            first = self.done - rows
            problem = self.wiring.divergence(rows, first, h)
            keep = rows if problem is None else problem[0] + 1  # nothing after the step that diverged
            t_ns = self._log_times(first, keep)
            self.row = 0
            blocks = self.wiring.blocks(keep)
            if self.timing is not None:
                blocks[TOPIC] = self.timing.block(keep)
            try:
                self.writer.write_block(t_ns, blocks)
            except OSError:
                self.done = first  # the log holds the steps before this block, and says so
                raise
            if problem:
                self.done = first + keep
                raise Diverged(problem[1])
            if self.stop.external is not None and not self.stop.received and self.stop.external():
                self.stop.received = "its caller"  # the loop stops at its next step, as for a signal

    def _log_times(self, first_step: int, n: int) -> np.ndarray:
        """The log times (ns) of ``n`` steps from ``first_step``: the log's and the live view's alike."""
        return np.round(np.arange(first_step, first_step + n) * self.scenario.step * 1e9).astype(np.uint64)

    def _publish(self, start_row: int, end_row: int, first_step: int) -> None:
        """Rows [start_row, end_row) of the block, from step ``first_step``, to the live view."""
        if end_row <= start_row:
            return
        blocks = self.wiring.blocks(end_row, start_row)
        if self.timing is not None:
            blocks[TOPIC] = self.timing.frame[start_row:end_row]
        self.live.publish(first_step, self._log_times(first_step, end_row - start_row), blocks)

    def _apply(self, event) -> None:
        for key, value in event.set.items():
            fmu, var = split_ref(key)
            self.wiring.participants[fmu].inst.set_value(var, value)
            if (fmu, var) in self.discrete_values:
                self.discrete_values[(fmu, var)] = int(value)
                self._hold(fmu, var, self.row)

    def _hold(self, fmu: str, var: str, row: int) -> None:
        """A discrete input changed at this row: its logged value holds from here to the block's end."""
        p = self.wiring.participants[fmu]
        self.wiring.discrete_frame[row:, p.dcol + p.discrete_in.index(var)] = self.discrete_values[(fmu, var)]

    def _tabulate(self, k: int, early_on: list, late_on: list):
        """The block starting at step k: its realisation drawn (noise, tabulated signals, their
        switching) and written where the loop reads it, the frame's columns and the plans' lists."""
        w = self.wiring
        m = min(self.rows, self.scenario.steps - k)
        block = w.realisation.block(k, m)
        for index, noise in w.noise_buffers:
            noise[:m] = block.noise[index].tolist()
        frame = w.frame
        early, late = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
        for j in w.injections:
            values, on = block.values[j.name], block.on[j.name]
            if j.dynamic:  # 0 until the loop evaluates it (only at the steps it is on)
                frame[:m, j.col] = 0.0
                j.values[:m] = values.tolist()
                j.on[:m] = on.tolist()
                (late if j.late else early)[:] |= on
            else:
                frame[:m, j.col] = values
            if j.rate_col >= 0:
                frame[:m, j.rate_col] = block.rates[j.name]
        early_on[:m], late_on[:m] = early.tolist(), late.tolist()
        return block

    def _begin_block(self, k: int, plan: Plan):
        """A block starts at step k: its realisation tabulated, and the discrete inputs' current
        values held over it (a change refills from its row on); the block's realisation."""
        block = self._tabulate(k, plan.early_on, plan.late_on)
        for dcol, key in plan.discrete_columns:
            self.wiring.discrete_frame[:, dcol] = self.discrete_values[key]
        return block

    def run(self) -> None:
        """Step the whole run: the plan bound, the initial outputs read, then the C stepper where
        it applies, else the Python loop."""
        sc, w = self.scenario, self.wiring
        calls = {p.name: p.inst.calls() for p in w.order}
        # the initial outputs go to the last row, the "previous step" of step 0
        last = row_addresses(w.frame)[self.rows - 1]
        for p in w.order:
            c = calls[p.name]
            if (status := c.get_real(c.comp, p.out_port.handle, len(p.out_port.names),
                                     last + column_offset(p.out_col))) > FMI_WARNING:
                self._failed(p, "fmi2GetReal", status, 0.0)
        plan = build_plan(sc, w, calls, self.rows)
        self.discrete_values = {(p.name, v): int(p.inst.get_value(v)) for p in w.order for v in p.discrete_in}
        if self.progress:
            self.progress(0.0)
        # the C stepper knows Gauss-Seidel and Jacobi; the feedthrough exchange runs in Python
        native = None if plan.resolved else native_loop(w, plan, sc.algorithm, sc.step, self.fmu_dir, self.timing)
        self.loop_kind = "native" if native else "python"
        if native:
            self._run_native(native, plan)
        else:
            self._run_python(plan)
        self.flush()
        self._final_state(calls, sc.steps * sc.step)

    def _run_python(self, plan: Plan) -> None:
        """The Python loop: per step, the events, (paced) the wait for its release, the plants'
        reads (``_read_plants``), the sweep (``_sweep``), the bookkeeping of the block."""
        sc, w = self.scenario, self.wiring
        h, N, B = sc.step, sc.steps, self.rows
        # one view per row, made once: memoryviews, whose items are Python floats (a numpy row's
        # are numpy scalars, slower to read, compute with and write back in the connections)
        rows = [memoryview(row) for row in w.frame]
        addresses = row_addresses(w.frame)
        daddresses = row_addresses(w.discrete_frame, np.int32)
        # discrete connections (a Boolean event switch): the latest value of each published output,
        # and what was last written into each input (written again only when it changes)
        self._latest = {(p.name, v): p.inst.get_value(v) for p in w.order for v in w.published[p.name]}
        self._written = {}
        events, event_steps, ev_i = plan.events, plan.event_steps, 0
        stop, progress, timing = self.stop, self.progress, self.timing
        timed = timing is not None
        trows = [memoryview(row) for row in timing.frame] if timed else []
        paced = timed and timing.pacing is not None
        period_ns = timing.pacing.period_ns(h) if paced else 0.0
        step_col, late_col = (timing.step_col, timing.late_col) if timed else (0, 0)
        clock, sleep = time.monotonic_ns, time.sleep
        live = self.live is not None
        read_plants, sweep = self._read_plants, self._sweep
        t0 = self.t0_ns = clock()
        trow = None
        for k in range(N):
            if stop.received:
                raise Interrupted(f"interrupted by {stop.received} at t = {k * h:.3f} s")
            row = self.row
            if row == 0:
                self._begin_block(k, plan)
            t = k * h
            # the previous step's row: the one before, or for the first row the block's last, which
            # still holds the step before this block (flush_steps >= 2 keeps the two apart)
            r, a, prev = rows[row], addresses[row], rows[row - 1 if row else B - 1]
            while event_steps[ev_i] <= k:
                self._apply(events[ev_i])
                ev_i += 1
            if timed:
                trow = trows[row]
                if paced:  # an absolute deadline: a late step does not shift the later ones
                    release = t0 + round(k * period_ns)
                    if (now := clock()) < release:
                        sleep((release - now) * 1e-9)
                        now = clock()
                    trow[late_col] = (now - release) * 1e-9
                row_start = clock()
            read_plants(plan, row, t, r, prev, a, daddresses[row])
            sweep(plan, row, t, r, prev, a, daddresses[row], trow)
            if timed:
                trow[step_col] = (clock() - row_start) * 1e-9
            self.row = row + 1
            self.done = k + 1
            if live and (self.row % PACED_ROWS == 0 or self.row == B or self.done == N):
                first = self.row - 1 - (self.row - 1) % PACED_ROWS
                self._publish(first, self.row, k + 1 - (self.row - first))
            if self.row == B:
                self.flush()
                if progress:
                    progress(self.done / N)
        self.wall_ns = clock() - t0

    # each record is unpacked into local names, exactly its NamedTuple's fields in their order
    # (tests/test_cosim.py checks that): locals are what keeps the loop at its speed
    def _read_plants(self, plan: Plan, row: int, t: float, r, prev, a: int, da: int) -> None:
        """Step k's start: the early signals (their plants read first), the feedthrough exchange's
        inputs, the plants' injected inputs and outputs, the late signals."""
        failing = FMI_WARNING
        if plan.early_on[row]:
            for p, get_real, comp, outputs, n_outputs, outputs_offset in plan.state_reads:
                if (status := get_real(comp, outputs, n_outputs, a + outputs_offset)) > failing:
                    self._failed(p, "fmi2GetReal", status, t)
            evaluate(plan.early, row, t, r, prev)
        for p, set_real, comp, inputs, n_inputs, inputs_offset, connections in plan.resolved:
            for dst, this_step, src, gain, noise in connections:
                r[dst] = (r if this_step else prev)[src] * gain + noise[row]
            if (status := set_real(comp, inputs, n_inputs, a + inputs_offset)) > failing:
                self._failed(p, "fmi2SetReal", status, t)
        for (p, set_real, get_real, comp, injected, n_injected, injected_offset, outputs, n_outputs,
             outputs_offset, discrete_reads) in plan.pre:
            if n_injected and (status := set_real(comp, injected, n_injected, a + injected_offset)) > failing:
                self._failed(p, "fmi2SetReal", status, t)
            if (status := get_real(comp, outputs, n_outputs, a + outputs_offset)) > failing:
                self._failed(p, "fmi2GetReal", status, t)
            for d_get, d_comp, d_vrs, d_n, d_offset in discrete_reads:
                if (status := d_get(d_comp, d_vrs, d_n, da + d_offset)) > failing:
                    self._failed(p, "fmi2GetInteger/Boolean", status, t)
        if plan.late_on[row]:
            evaluate(plan.late, row, t, r, prev)

    def _sweep(self, plan: Plan, row: int, t: float, r, prev, a: int, da: int, trow) -> None:
        """Step k's sweep: each participant's connected inputs gathered (Jacobi: all before any
        steps) and written, its doStep (timed into ``trow`` when there is one), its outputs read
        (sampled), the plants it feeds read once more."""
        failing, h, jacobi, latest = FMI_WARNING, self.scenario.step, plan.jacobi, self._latest
        before = dict(latest) if latest and jacobi else latest  # Jacobi: the step before's
        if jacobi:  # every connected input gathered before anything steps
            for step in plan.sweep:
                for dst, this_step, src, gain, noise in step.connections:
                    r[dst] = (r if this_step else prev)[src] * gain + noise[row]
        for (p, set_real, do_step, get_real, comp, inputs, n_inputs, inputs_offset, sampled, outputs, n_outputs,
             outputs_offset, connections, discrete_in, discrete_out, discrete_reads, refresh, timing_col) in plan.sweep:
            if not jacobi:  # Gauss-Seidel: each gathers what the earlier ones just computed
                for dst, this_step, src, gain, noise in connections:
                    r[dst] = (r if this_step else prev)[src] * gain + noise[row]
            if discrete_in:
                self._write_discrete(discrete_in, before, row)
            if n_inputs and (status := set_real(comp, inputs, n_inputs, a + inputs_offset)) > failing:
                self._failed(p, "fmi2SetReal", status, t)
            if trow is not None:
                t_call = time.monotonic_ns()
                status = do_step(comp, t, h, 1)
                trow[timing_col] = (time.monotonic_ns() - t_call) * 1e-9
            else:
                status = do_step(comp, t, h, 1)
            if status > failing:
                self._failed(p, f"fmi2DoStep(t={t:.6f})", status, t)
            if sampled and (status := get_real(comp, outputs, n_outputs, a + outputs_offset)) > failing:
                self._failed(p, "fmi2GetReal", status, t)
            for key, variable in discrete_out:
                latest[key] = p.inst.get_value(variable)
            for d_get, d_comp, d_vrs, d_n, d_offset in discrete_reads:
                if (status := d_get(d_comp, d_vrs, d_n, da + d_offset)) > failing:
                    self._failed(p, "fmi2GetInteger/Boolean", status, t)
            if refresh:
                self._refresh(refresh, row, t, r, prev, a)

    def _write_discrete(self, discrete_in: list, before: dict, row: int) -> None:
        """A participant's Integer / Boolean inputs from the latest published values (Gauss-Seidel:
        an earlier one's of this step), written only when they change, and logged from this row."""
        for source, target, variable in discrete_in:
            value = before[source]
            if self._written.get((target, variable), not value) != value:
                target.set_value(variable, value)
                self._written[(target, variable)] = value
                self.discrete_values[(target.name, variable)] = int(value)
                self._hold(target.name, variable, row)

    def _refresh(self, refresh: list, row: int, t: float, r, prev, a: int) -> None:
        """The plants a sampled participant just fed, read once more (their feedthrough outputs)."""
        failing = FMI_WARNING
        for (q, q_set, q_get, q_comp, q_inputs, q_n_inputs, q_inputs_offset, q_outputs, q_n_outputs,
             q_outputs_offset, q_connections) in refresh:
            for dst, this_step, src, gain, noise in q_connections:
                r[dst] = (r if this_step else prev)[src] * gain + noise[row]
            if (status := q_set(q_comp, q_inputs, q_n_inputs, a + q_inputs_offset)) > failing:
                self._failed(q, "fmi2SetReal", status, t)
            if (status := q_get(q_comp, q_outputs, q_n_outputs, a + q_outputs_offset)) > failing:
                self._failed(q, "fmi2GetReal", status, t)

    def _run_native(self, native, plan: Plan) -> None:
        """The loop with the C stepper (``native_loop``): Python draws each block, applies the
        events between the stepper's calls and flushes; C makes every FMI call of the rows between."""
        sc, w = self.scenario, self.wiring
        h, N, B = sc.step, sc.steps, self.rows
        events, event_steps = plan.events, plan.event_steps
        k, ev_i = 0, 0
        # paced: a few rows per call, so that a signal (or a viewer) is served within milliseconds
        most = PACED_ROWS if (self.timing is not None and self.timing.pacing) or self.live is not None else B
        self.t0_ns = time.monotonic_ns()
        native.start(self.t0_ns)
        while k < N:
            if self.stop.received:
                raise Interrupted(f"interrupted by {self.stop.received} at t = {k * h:.3f} s")
            row = self.row
            if row == 0:
                native.fill(w, self._begin_block(k, plan), min(B, N - k))
            while event_steps[ev_i] <= k:
                self._apply(events[ev_i])
                ev_i += 1
            end_row = min(B, row + (event_steps[ev_i] - k), row + most)
            done, failure = native.step(row, end_row, k)
            if self.live is not None:
                self._publish(row, row + done, k)
            self.row, self.done = row + done, k + done
            k += done
            if failure:
                p, call, status, step = failure
                t = step * h
                self._failed(p, f"fmi2DoStep(t={t:.6f})" if call == "fmi2DoStep" else call, status, t)
            if self.row == B:
                self.flush()
                if self.progress:
                    self.progress(self.done / N)
        self.wall_ns = time.monotonic_ns() - self.t0_ns

    def _final_state(self, calls: dict, t_end: float) -> None:
        """The plants' outputs at the final time (after the last step, which no row logs): the
        log's ``final`` metadata, one entry per output."""
        final = {"time": repr(t_end)}
        for p in self.wiring.order:
            if p.sampled:
                continue
            n = len(p.out_port.names)
            values, c = np.zeros(max(1, n)), calls[p.name]
            if (status := c.get_real(c.comp, p.out_port.handle, n, values.ctypes.data)) > FMI_WARNING:
                self._failed(p, "fmi2GetReal", status, t_end)
            names = p.out_port.names
            final.update({f"{p.name}.{name}": repr(float(v)) for name, v in zip(names, values, strict=False)})
        self.writer.add_metadata("final", final)

    @staticmethod
    def _failed(p: Participant, call: str, status: int, t: float):
        raise FmuCallError(p.name, call if "t=" in call else f"{call} at t = {t:.6f} s", status, p.inst.messages)


FLUSH_STEPS = 1000  # steps per MCAP chunk and frame block: one simulated second at 1 kHz
# paced: the master's work between two blocks (the next block's noise, writing this one) takes
# 1-4 ms per 1000 rows, which made the first steps of every second start late; per 100 rows it
# fits the slack of a 1 ms step (block-start lateness p50 3.2 -> 0.35 ms here; a writer thread
# gained nothing measurable on top, so there is none)
PACED_FLUSH_STEPS = 100


def run(scenario: Scenario, out_dir: str | Path, fmu_dir: str | Path | None = None, progress=None,
        seed: int | None = None, parameters: dict | None = None, log_name: str | None = None,
        flush_steps: int | None = None, backend: str = "fmu", observers: list[Observer] | None = None,
        build: bool = True, realtime: float | None = None, step_times: bool = True,
        live: str | None = None, layout: bool = True, stop_when=None) -> RunResult:
    """Co-simulate one scenario at its fixed step and log every step to MCAP.

    SIGINT and SIGTERM stop the run between two steps; its log is closed with what was done and
    the result says so. A failing FMU call or a diverging plant stops it too, keeping its log.

    Parameters
    ----------
    scenario : Scenario
        What to run, from ``armcosim.scenario.load``.
    out_dir : str or Path
        Folder of the log (created if missing).
    fmu_dir : str or Path, optional
        Folder of the built FMUs; missing or stale ones are built first. Default: the user's FMU
        folder (``$ARMCOSIM_FMUS``, else ``fmus-<version>`` in the user cache folder).
    progress : callable, optional
        Called with the fraction done (0..1) after every flushed block.
    seed : int, optional
        Seed of every injected noise; the scenario's own by default.
    parameters : dict, optional
        FMU parameters that override the scenario's, as ``{"controller.K3": 4.0}``.
    log_name : str, optional
        File name of the log; ``<scenario name>.mcap`` by default.
    flush_steps : int, optional
        Steps per MCAP chunk (and per row block of the frame), at least 2; 1000 by default, 100
        in a paced or live run (the work between two blocks then fits in a step's slack).
    backend : {'fmu', 'local'}
        'fmu' loads the built FMUs through fmpy; 'local' drives the same slave classes in this
        process (the reference the FMU run must reproduce bit for bit).
    observers : list of Observer, optional
        More observers beside the MCAP log (see ``cosim.observers``): each gets the run's
        channels, metadata, attachments and every flushed block, as the log does.
    build : bool
        Build missing or stale FMUs first; False runs the FMUs in ``fmu_dir`` as they are (a
        campaign worker runs the FMUs the client sent) and refuses to start if one is missing.
    realtime : float, optional
        Pace the steps to the wall clock at this speed (1: real time; > 0); each step's lateness
        goes to ``/step_time`` and a summary (overruns, lateness quantiles, wall against simulated
        time) to the log's ``realtime`` metadata. None (the default) runs as fast as it can.
    step_times : bool
        Time each FMU's doStep and each whole step into the ``/step_time`` channel (on by
        default; a paced run always logs them).
    live : str, optional
        Serve the run over Foxglove's WebSocket protocol at ``'[HOST:]PORT'`` (a bare port binds
        to 127.0.0.1; ``cosim.live``), with the log's channels; pace it with ``realtime``.
    layout : bool
        Write the run's Foxglove layout beside its log (``NAME.layout.json``: ``scenario.layout``);
        a campaign's runs write none.
    stop_when : callable, optional
        Polled after every flushed block: True stops the run as SIGINT would (``interrupted by
        its caller``); a Dask campaign stops its runs on the workers so.

    Returns
    -------
    RunResult
        The log's path, the steps done, whether it completed, the diagnosis and the timings.

    Raises
    ------
    ArmcosimError
        A bad scenario value or start value, before anything is loaded.
    OSError
        The log could not be written (full or read-only disk); the log keeps the steps before.
    """
    with _StopSignals(stop_when) as stop:
        if flush_steps is None:  # paced: the work between two blocks fits in a step's slack
            flush_steps = PACED_FLUSH_STEPS if realtime is not None or live is not None else FLUSH_STEPS
        return _run(scenario, out_dir, fmu_dir, progress, seed, parameters, log_name, flush_steps, backend, stop,
                    observers or [], build, pace(realtime), step_times, live, layout)


def _initialise(scenario: Scenario, participants: dict[str, Participant]) -> None:
    """Every FMU initialised; one that refuses its start values (a rule that ties parameters
    together, checked by the FMU alone) stops the run before its first step, with its message."""
    for p in participants.values():
        try:
            p.inst.initialise(0.0, scenario.duration)
        except FmuCallError as exc:
            said = [m.text.removeprefix("initialisation failed: ") for m in errors(exc.messages)]
            detail = "; ".join(dict.fromkeys(said)) or str(exc)
            raise ArmcosimError(f"{scenario.path}: fmus.{p.name} ({scenario.fmus[p.name].model}) refused its start "
                                f"values: {detail}") from None


def _run(scenario, out_dir, fmu_dir, progress, seed, parameters, log_name, flush_steps, backend,
         stop: _StopSignals, extra_observers: list, build: bool, pacing: Pace | None, step_times: bool,
         live: str | None, layout: bool) -> RunResult:
    if backend not in ("fmu", "local"):
        raise ArmcosimError(f"backend = {backend!r}: allowed values are 'fmu' and 'local'")
    if isinstance(flush_steps, bool) or not isinstance(flush_steps, int) or flush_steps < 2:
        raise ArmcosimError(f"flush_steps = {flush_steps!r}: must be an integer >= 2 (a block holds the step "
                            "before its first row in its last)")
    seed = scenario.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ArmcosimError(f"seed = {seed!r}: must be an integer >= 0")
    out_dir, fmu_dir = Path(out_dir), fmu_folder.chosen(fmu_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = scenario_fmus(scenario, fmu_dir, build) if backend == "fmu" else {}
    log_path = out_dir / (log_name or f"{scenario.name}.mcap")
    starts, designs = start_values(scenario, parameters)
    viewer = None
    if live is not None:  # a port that cannot be served is refused before any log is written
        from .live import LiveView

        viewer = LiveView(live, scenario.step)
        extra_observers = [*extra_observers, viewer]
    keep = LogSelection(tuple(scenario.log["channels"]) if "channels" in scenario.log else None,
                        scenario.log.get("every", 1))  # what the log file keeps ([log])
    if layout:
        extra_observers = [*extra_observers, FoxgloveLayout(scenario, log_path.with_suffix(".layout.json"), keep)]
    writer = log = None
    try:
        log = McapLogWriter(log_path, keep=keep)
        writer = Observers([log, *extra_observers])  # the log first: a full disk stops the run
        _describe(writer, scenario, seed, parameters, designs, backend, paths)
    except OSError as exc:  # not even the log's beginning could be written: no torso is left
        if writer is not None:
            log.discard()
            writer.abandon()
        raise OSError(exc.errno, f"{exc.strerror or exc}: the run did not start; no log was left",
                      str(log_path)) from None
    participants: dict[str, Participant] = {}
    stepper = None
    completed, diagnosis, loop_seconds, interrupted, realtime = False, None, math.nan, False, {}
    disk_error: OSError | None = None
    t_wall = time.perf_counter()
    try:
        for name in scenario.order:
            entry = scenario.fmus[name]
            if backend == "fmu":
                inst = open_instance(paths[name], name)
            else:  # imported here: it loads pythonfmu, which a run of the FMUs does not need
                from .local_instance import LocalInstance

                inst = LocalInstance(entry.model, name)
            participants[name] = Participant(name, inst, entry.model in SAMPLED_MODELS)
            inst.set_start(starts[name])
        wiring = Wiring(scenario, participants, np.random.default_rng(seed), writer, flush_steps)
        timing = StepTiming(scenario.order, flush_steps, pacing) if step_times or pacing else None
        if timing is not None:
            timing.describe(writer)
        _initialise(scenario, participants)
        stepper = _Stepper(scenario, wiring, writer, flush_steps, progress, stop, fmu_dir if backend == "fmu" else None,
                           timing, viewer)
        t_loop = time.perf_counter()
        stepper.run()
        loop_seconds = time.perf_counter() - t_loop
        completed = True
    except (Diverged, FmuCallError, Interrupted, KeyboardInterrupt) as exc:
        diagnosis = str(exc) if not isinstance(exc, KeyboardInterrupt) else "interrupted"
        interrupted = isinstance(exc, (Interrupted, KeyboardInterrupt))
        if stepper is not None:
            try:
                stepper.flush()  # keep every completed step
            except Diverged as first:
                diagnosis = str(first)
            except OSError as exc:
                disk_error = exc
    except OSError as exc:  # the log cannot be written (full or read-only disk): stop, keep what is there
        disk_error = exc
        diagnosis = f"the log could not be written ({exc.strerror or exc})"
    except ArmcosimError:  # the run could not be set up (an FMU that cannot be loaded): it leaves no log
        for p in participants.values():
            p.inst.close()
        participants = {}
        log.discard()
        writer.abandon()
        raise
    finally:
        done = stepper.done if stepper is not None else 0
        wall = time.perf_counter() - t_wall
        try:
            if not log.discarded and stepper is not None and stepper.timing is not None and pacing:
                ns = stepper.wall_ns or time.monotonic_ns() - stepper.t0_ns  # stopped early: until now
                realtime = stepper.timing.realtime_summary(scenario.step, ns * 1e-9)
                writer.add_metadata("realtime", realtime)
            if not log.discarded:
                writer.add_metadata("result", {"completed": str(completed).lower(), "steps": str(done),
                                               "diagnosis": diagnosis or "", "wall_seconds": f"{wall:.3f}",
                                               "loop": stepper.loop_kind if stepper is not None else ""})
                writer.close()
        except OSError as exc:
            if done == 0:  # not even its header could be closed, and it holds no step: leave no torso
                log.discard()
            writer.abandon()
            disk_error = disk_error or exc
        for p in participants.values():
            p.inst.close()
    if disk_error is not None:
        kept = "no log was left" if log.discarded else f"the log keeps the {done} steps before it"
        raise OSError(disk_error.errno, f"{disk_error.strerror or disk_error}: the run stopped at "
                      f"t = {done * scenario.step:.3f} s; {kept}", str(log_path))
    return RunResult(log_path, done, completed, diagnosis, wall, done * scenario.step, designs, loop_seconds,
                     interrupted, realtime)
