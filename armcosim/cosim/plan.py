"""The run plan: everything the stepping loop calls, bound once before step 0, as one typed object.

``build_plan`` makes a ``Plan`` from the wiring (``wiring.py``: the frame's columns, the
connections, the injected signals) and each FMU's bound calls, by one small function per part of a
step: the plants' reads before the sweep, the sweep, the state-dependent signals before and after
the reads (and the extra reads they need), the feedthrough exchange, the events' schedule, the
discrete inputs. The Python loop (``master.py``) unpacks its records into locals (its speed); the C
stepper (``native_loop.py``) copies the same records into C structures. Each record is a NamedTuple
whose fields the Python loop unpacks by name (``tests/test_cosim.py`` checks that).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from ..scenario import Scenario
from .instance import column_offset
from .manipulators import SignalPlan
from .wiring import Participant, Wiring


class PlantRead(NamedTuple):
    """A plant at the start of step k: its injected inputs written, then its outputs read."""

    p: Participant
    set_real: object
    get_real: object
    comp: object
    injected: object  # port handle of the injected inputs
    n_injected: int
    injected_offset: int  # bytes from the row's address
    outputs: object
    n_outputs: int
    outputs_offset: int
    discrete_reads: list  # of DiscreteRead, after its Real outputs


class DiscreteRead(NamedTuple):
    """A participant's Integer or Boolean outputs read into its discrete-frame row (int32)."""

    d_get: object
    d_comp: object
    d_vrs: object
    d_n: int
    d_offset: int


class SweepStep(NamedTuple):
    """One participant's turn in the sweep: its connected inputs gathered and written, doStep,
    and (a sampled controller) its outputs read."""

    p: Participant
    set_real: object
    do_step: object
    get_real: object
    comp: object
    inputs: object
    n_inputs: int
    inputs_offset: int
    sampled: bool
    outputs: object
    n_outputs: int
    outputs_offset: int
    connections: list  # of wiring.Link
    discrete_in: list  # of wiring.DiscreteLink into it (Boolean, Integer)
    discrete_out: list  # of (key, variable) it publishes after its step
    discrete_reads: list  # of DiscreteRead, after its step (a sampled participant)
    refresh: list  # of Refresh: plants whose feedthrough inputs it feeds (Gauss-Seidel)
    timing_col: int  # its doStep time's column in the timing frame (timing.StepTiming)


class ResolvedInputs(NamedTuple):
    """jacobi-feedthrough: a plant's connected inputs, set before its outputs are read, so that an
    output that follows one of them shows this exchange's value (OMSimulator's exchange)."""

    p: Participant
    set_real: object
    comp: object
    inputs: object  # port handle of its connected inputs
    n_inputs: int
    inputs_offset: int  # bytes from the row's address
    connections: list  # of wiring.Link


class Refresh(NamedTuple):
    """A plant read once more after a sampled participant earlier in the sweep wrote one of its
    feedthrough inputs (a source FMU's torque into a torque sensor): later readers see t_k's value."""

    q: Participant  # the fields are named as the loop's locals, apart from the sweep's own
    q_set: object
    q_get: object
    q_comp: object
    q_inputs: object
    q_n_inputs: int
    q_inputs_offset: int
    q_outputs: object
    q_n_outputs: int
    q_outputs_offset: int
    q_connections: list


class StateRead(NamedTuple):
    """A plant read once more before a state-dependent signal into a feedthrough input."""

    p: Participant
    get_real: object
    comp: object
    outputs: object
    n_outputs: int
    outputs_offset: int


@dataclass
class Plan:
    """What the loop does at every step, in the order it does it; built by ``build_plan``.

    The lists of records are the loop's calls in their order; ``early_on`` and ``late_on`` say per
    row of the current block whether any state-dependent signal is on (the loop skips them where
    none is), refilled when a block starts."""

    pre: list[PlantRead]  # plants: injected inputs written, outputs read, at t_k
    sweep: list[SweepStep]  # every participant in scenario order: inputs, doStep, (sampled) outputs
    early: list[SignalPlan]  # state-dependent signals written with the sweep (after the reads)
    late: list[SignalPlan]  # state-dependent signals into a feedthrough input (before the reads)
    state_reads: list[StateRead]  # the plants the early signals read, read once more first
    resolved: list[ResolvedInputs]  # jacobi-feedthrough: connected inputs set before the reads
    events: list  # the scenario's events that set values, in time order
    event_steps: list[int]  # the step of each event, then the run's step count (a sentinel)
    discrete_columns: list[tuple[int, tuple[str, str]]]  # (discrete-frame column, (FMU, input))
    jacobi: bool  # every connected input gathered before anything steps
    early_on: list[bool]
    late_on: list[bool]


def discrete_reads(p: Participant, comp) -> list[DiscreteRead]:
    """A participant's Integer and Boolean outputs, one read per type, into its discrete columns."""
    out = []
    for kind in ("Integer", "Boolean"):
        names = [n for n in p.discrete_out if p.inst.value_type(n) == kind]
        if names:
            get, vrs = p.inst.discrete_reader(kind, names)
            first = p.dcol + len(p.discrete_in) + p.discrete_out.index(names[0])
            out.append(DiscreteRead(get, comp, vrs, len(names), 4 * first))
    return out


def plant_reads(w: Wiring, calls: dict) -> list[PlantRead]:
    """The plants (not sampled) at the start of a step: injected inputs, then outputs (feedthrough)."""
    return [PlantRead(p, calls[p.name].set_real, calls[p.name].get_real, calls[p.name].comp, p.pre_port.handle,
                      len(p.pre_port.names), column_offset(p.pre_col), p.out_port.handle, len(p.out_port.names),
                      column_offset(p.out_col), discrete_reads(p, calls[p.name].comp))
            for p in w.order if not p.sampled]


def refreshes(w: Wiring, calls: dict, p: Participant) -> list[Refresh]:
    """The plants read once more after ``p`` steps, since it feeds their feedthrough inputs."""
    return [Refresh(q, calls[q.name].set_real, calls[q.name].get_real, calls[q.name].comp, q.conn_port.handle,
                    len(q.conn_port.names), column_offset(q.conn_col), q.out_port.handle, len(q.out_port.names),
                    column_offset(q.out_col), q.connections)
            for q in w.refresh[p.name]]


def sweep_steps(w: Wiring, calls: dict, gauss_seidel: bool) -> list[SweepStep]:
    """Every participant's turn in the sweep, in scenario order."""
    out = []
    for i, p in enumerate(w.order):
        c = calls[p.name]
        out.append(SweepStep(p, c.set_real, c.do_step, c.get_real, c.comp, p.sweep_port.handle,
                             len(p.sweep_port.names), column_offset(p.sweep_col), p.sampled, p.out_port.handle,
                             len(p.out_port.names), column_offset(p.out_col), p.connections, w.discrete[p.name],
                             [((p.name, v), v) for v in w.published[p.name]],
                             discrete_reads(p, c.comp) if p.sampled else [],
                             refreshes(w, calls, p) if gauss_seidel else [], i))
    return out


def signal_plans(signals: list) -> list[SignalPlan]:
    """What the loop evaluates of each state-dependent signal."""
    return [SignalPlan(j.on, j.values, j.state_terms, j.operator, j.operator_col, j.operator_now, j.col)
            for j in signals]


def state_reads(w: Wiring, calls: dict, early_signals: list) -> list[StateRead]:
    """The plants an early signal reads: read once more before it (a feedthrough output then shows
    the step before; one into an input no output follows is written after the read instead)."""
    read_first = [w.participants[n] for n in sorted({n for j in early_signals for n in j.reads})]
    return [StateRead(p, calls[p.name].get_real, calls[p.name].comp, p.out_port.handle, len(p.out_port.names),
                      column_offset(p.out_col)) for p in read_first]


def resolved_inputs(w: Wiring, calls: dict, algorithm: str) -> list[ResolvedInputs]:
    """jacobi-feedthrough only: the plants' connected inputs, set before their outputs are read."""
    if algorithm != "jacobi-feedthrough":
        return []
    return [ResolvedInputs(p, calls[p.name].set_real, calls[p.name].comp, p.conn_port.handle,
                           len(p.conn_port.names), column_offset(p.conn_col), p.connections)
            for p in w.order if not p.sampled and p.connections]


def build_plan(scenario: Scenario, w: Wiring, calls: dict, rows: int) -> Plan:
    """The plan of one run: its records bound to the FMUs' calls (``Instance.calls``), for blocks of
    ``rows`` rows."""
    early_signals = [j for j in w.injections if j.dynamic and not j.late]
    events = [e for e in scenario.events if e.set]
    return Plan(
        pre=plant_reads(w, calls),
        sweep=sweep_steps(w, calls, scenario.algorithm == "gauss-seidel"),
        early=signal_plans(early_signals),
        late=signal_plans([j for j in w.injections if j.dynamic and j.late]),
        state_reads=state_reads(w, calls, early_signals),
        resolved=resolved_inputs(w, calls, scenario.algorithm),
        events=events,
        event_steps=[scenario.step_at(ev.time) for ev in events] + [scenario.steps],
        discrete_columns=[(p.dcol + i, (p.name, v)) for p in w.order for i, v in enumerate(p.discrete_in)],
        jacobi=scenario.algorithm.startswith("jacobi"),
        early_on=[False] * rows,
        late_on=[False] * rows,
    )
