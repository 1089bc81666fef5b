"""A scenario's manipulators as FMUs: its injected signals, the noise on its connections, its events
and its human operators become ArmSignal and ArmOperator components, so that the whole scenario
is a system of FMUs (what an SSP archive carries to another master).

The signals are not re-implemented: the ArmSignal FMU plays the master's own tabulation
(``manipulators.realise``: the same seeded generator, drawn as the master draws it, with the
events' enable and disable applied), and evaluates the state-dependent terms (``sin_of``,
``gain_of``) from its input. Every source is sampled, like the controller: it comes first in a
Gauss-Seidel sweep, reads the plants at t_k and hands its values of [t_k, t_k+1) on, so armcosim's
master gives the same log either way. A Jacobi master (libcosim, ecos) hands every output on one
step later, the sources' too: there the plant feels the signals of the step before.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..runtime import signal_table
from ..scenario import Scenario, split_ref
from ..scenario.model import Connection, Event, FmuEntry
from ..scenario.operator import impedance_of, target_of
from ..scenario.signals import STATE_KINDS
from .manipulators import realise

SIGNAL, OPERATOR = "ArmSignal", "ArmOperator"


@dataclass
class SourceSystem:
    """A scenario rewritten as FMUs only, with the table its ArmSignal components play."""

    scenario: Scenario
    table: np.ndarray  # (steps + 1, columns): the last row held for a step at the stop time
    columns: list[str]  # what each column is
    left_out: list[str] = field(default_factory=list)  # what the FMUs cannot carry, one line each


def _name(taken: set, *parts: str) -> str:
    base = re.sub(r"\W", "_", "_".join(parts)).strip("_")
    name, i = base, 2
    while name in taken:
        name, i = f"{base}_{i}", i + 1
    taken.add(name)
    return name


def _operator_parameters(spec: dict, h: float) -> dict:
    """The ArmOperator FMU's parameters for an ``operator`` table: the scenario's own reading of it
    (``scenario.operator``), the target's fields of its kind only."""
    target = target_of(spec)
    fields = ("amplitude", "frequency", "ramp") if target.kind == "sine" else \
        ("lift_from", "lift_to", "lift_start", "lift_duration")
    return {**impedance_of(spec), "target": target.kind, "sample_period": h,
            **{name: getattr(target, name) for name in fields}}


def with_sources(scenario: Scenario, seed: int | None = None, kind: str | None = None) -> SourceSystem:
    """The scenario with its injections, connection noise, events and operators as FMU components.

    Parameters
    ----------
    scenario : Scenario
        From ``armcosim.scenario.load``.
    seed : int, optional
        The seed of the noise; the scenario's own by default.
    kind : {'native', 'python'}, optional
        The kind of the source FMUs; that of the scenario's first FMU by default.

    Returns
    -------
    SourceSystem
        The rewritten scenario (its ArmSignal components still need the table in their FMU:
        ``signal_fmu``), the table and what could not be carried.
    """
    seed = scenario.seed if seed is None else seed
    kind = kind or next(iter(scenario.fmus.values())).kind
    real = realise(scenario, np.random.default_rng(seed))
    N = scenario.steps
    taken = set(scenario.fmus)
    sources: dict[str, FmuEntry] = {}
    connections: list[Connection] = []
    columns: list[str] = []
    data: list[np.ndarray] = []
    left_out: list[str] = []

    def column(label: str, values: np.ndarray) -> int:
        columns.append(label)
        data.append(np.asarray(values, dtype=float))
        return len(columns) - 1

    def signal(name: str, parameters: dict) -> None:
        sources[name] = FmuEntry(name, SIGNAL, parameters, None, kind)

    for i, c in enumerate(scenario.connections):
        if i not in real.noise:
            connections.append(c)
            continue
        name = _name(taken, *split_ref(c.target), "noise")
        signal(name, {"column": column(f"noise on {c.source} -> {c.target}", real.noise[i]),
                      "link_gain": float(c.gain)})
        connections += [Connection(c.source, f"{name}.link_in"), Connection(f"{name}.value", c.target)]
    for inj in scenario.injections:
        if inj.operator and inj.operator.get("tremor_std", 0.0) > 0:
            left_out.append(f"the tremor of the operator {inj.name!r} (drawn step by step from the run's generator)")
        states = [t for t in inj.terms if t.kind in STATE_KINDS]
        if len(states) > 1:
            left_out.append(f"{len(states) - 1} of the state-dependent terms of {inj.name!r} (an ArmSignal "
                            "evaluates one)")
        timed = any(t.kind not in STATE_KINDS for t in inj.terms)
        if inj.operator and (states or timed):
            left_out.append(f"the signal terms of {inj.name!r} besides its operator (one of the two drives an input)")
        if inj.operator:
            sources[inj.name] = FmuEntry(inj.name, OPERATOR, _operator_parameters(inj.operator, scenario.step),
                                         None, kind)
            connections += [Connection(inj.operator["source"], f"{inj.name}.theta"),
                            Connection(f"{inj.name}.tau", inj.target)]
            continue
        name = _name(taken, inj.name) if inj.name in taken else (taken.add(inj.name) or inj.name)
        params = {"column": column(f"{inj.name} (value)", real.values[inj.name])}
        if inj.rate_target:
            params["rate_column"] = column(f"{inj.name} (rate)", real.rates[inj.name])
            connections.append(Connection(f"{name}.rate", inj.rate_target))
        if states:
            term = states[0]
            params["on_column"] = column(f"{inj.name} (on)", real.on[inj.name].astype(float))
            params.update(state_amplitude=float(term.spec["amplitude"]), state_sine=term.kind == "sin_of",
                          state_start=float(term.spec.get("start", 0.0)),
                          state_stop=min(float(term.spec.get("stop", math.inf)), 1e300))
            connections.append(Connection(term.spec["of"], f"{name}.x"))
        signal(name, params)
        connections.append(Connection(f"{name}.value", inj.target))
    set_keys = sorted({key for ev in scenario.events for key in ev.set})
    events = []
    for key in set_keys:
        fmu, var = split_ref(key)
        at = {scenario.step_at(ev.time): ev.set[key] for ev in scenario.events if key in ev.set}
        first = min(at)
        if first == 0 and len(at) == 1:
            events.append(Event(0.0, {key: at[0]}))
            continue
        values = np.empty(N)
        # an event's target is an input: its start value is the entry's, else the FMU's own (a
        # design's gains are parameters, never inputs: no design needs computing for it)
        current = float(scenario.fmus[fmu].parameters.get(var, _declared_start(scenario, fmu, var)))
        k0 = 0
        for k in sorted(at):
            values[k0:k] = current
            current, k0 = float(at[k]), k
        values[k0:] = current
        name = _name(taken, fmu, var)
        boolean = isinstance(next(iter(at.values())), bool)
        col = column(f"{key} (events)", values)
        signal(name, {"flag_column" if boolean else "column": col})
        connections.append(Connection(f"{name}.{'flag' if boolean else 'value'}", key))
    # the links read the plants' outputs: after the sources that drive the plants' feedthrough inputs
    links = [n for n, e in sources.items() if "link_gain" in e.parameters]
    first = [n for n in sources if n not in links] + links
    fmus = {**{n: sources[n] for n in first}, **scenario.fmus}
    order = [*first, *scenario.order]
    system = replace(scenario, fmus=fmus, order=order, connections=connections, injections=[], events=events,
                     seed=seed)
    values = np.column_stack(data) if data else np.zeros((N, 0))
    # one row more, the last one held: a master that adds up its time (OMSimulator) can end a hair
    # short of the stop time and make one more step there; without the row that step was refused
    values = np.vstack([values, values[-1:]])
    return SourceSystem(system, values, columns, left_out)


def _declared_start(scenario: Scenario, fmu: str, var: str):
    """The start value an FMU declares for ``var`` (what it holds until the first event)."""
    from ..fmus.catalogue import new_slave

    slave = new_slave(scenario.fmus[fmu].model)
    variable = next(v for v in slave.vars.values() if v.name == var)
    return variable.getter()


def signal_fmu(system: SourceSystem, generic: Path, dest: Path) -> Path:
    """A copy of the generic ArmSignal FMU with the system's table in its resources."""
    import zipfile

    from ..filesystem.writes import replacing

    dest.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(generic) as src, replacing(dest) as part, \
            zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            if item.filename != f"resources/{signal_table.FILE_NAME}":
                out.writestr(item, src.read(item))
        out.writestr(f"resources/{signal_table.FILE_NAME}", signal_table.encode(system.table, system.scenario.step))
    return dest
