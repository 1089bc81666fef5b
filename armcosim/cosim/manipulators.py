"""Manipulators, in libcosim's sense: what the master injects into a run. The injected signals
(the human torque, disturbances, noise, their tabulated part switched by the events) and the
state-dependent ones (``sin_of``, ``gain_of``, the operator model) as the loop evaluates them.

The signal kinds themselves live in ``scenario.signals`` and the operator in ``scenario.operator``:
a new kind is added there and reaches the loop through ``InjectedSignal``; the loop does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..scenario import Scenario
from ..scenario.operator import Operator
from ..scenario.signals import table


@dataclass
class InjectedSignal:
    """An injected signal: tabulated time terms, state-dependent terms, an optional operator.

    ``on``, ``values`` and ``rates`` hold the current block's rows (the master refills them from
    the ``Realisation`` each block): the tabulated part already switched by the events' enable
    and disable (0 while off); only the state-dependent part is evaluated step by step."""

    name: str
    on: list  # per row of the block: is the signal enabled
    values: list
    rates: np.ndarray | None
    state_terms: list  # (StateTerm, source column, read at this step?)
    operator: Operator | None
    operator_col: int
    operator_now: bool  # the operator's source is read at this step (a plant), else the step before
    late: bool  # written with the sweep (after the plants are read), not before the read
    reads: list  # the plants whose outputs at t_k it needs before the read (when not late)
    col: int  # the driven input's column
    rate_col: int  # the driven rate input's column, or -1

    @property
    def dynamic(self) -> bool:
        """Does the signal depend on a state (sin θ, an operator), so that it is evaluated in the loop, not drawn
        ahead?"""
        return bool(self.state_terms) or self.operator is not None


def switched_on(scenario: Scenario, name: str, enabled: bool, first: int = 0, count: int | None = None) -> np.ndarray:
    """Per step of [first, first + count), whether the injection ``name`` is on: its initial state,
    then the events in time order (the whole run by default)."""
    count = scenario.steps - first if count is None else count
    on = np.full(count, enabled)
    for ev in scenario.events:
        k = max(scenario.step_at(ev.time) - first, 0)
        if k >= count:
            continue
        if name in ev.enable:
            on[k:] = True
        if name in ev.disable:
            on[k:] = False
    return on


SKIP_CHUNK = 1 << 16  # normals drawn (and dropped) at a time while a stream is set to its place


@dataclass
class Block:
    """The realisation of steps [first, first + count): per noisy connection its noise, per
    injection its tabulated value and rate (switched by the events) and whether it is on."""

    noise: dict[int, np.ndarray]  # connection index -> noise
    values: dict[str, np.ndarray]
    rates: dict[str, np.ndarray]
    on: dict[str, np.ndarray]


class Realisation:
    """The seeded part of a run, exactly as the master has always drawn it from one generator
    (each noisy connection's N normals, then each white term's, in order), produced block by block.

    Each of those arrays gets its own copy of the generator, set to where the array starts (the
    normals before it drawn once and dropped, a chunk at a time): a block of any array is then
    drawn when it is needed, and a run holds a block's worth, whatever its duration. The shared
    generator is left where the arrays end, where the operators' tremor has always started."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator):
        self.scenario = scenario
        N = scenario.steps
        self.t_end = (N - 1) * scenario.step  # the last sample's time (a chirp's default duration)
        keys = [("connection", i) for i, c in enumerate(scenario.connections) if c.noise_psd > 0]
        keys += [(inj.name, j) for inj in scenario.injections for j, t in enumerate(inj.terms) if t.kind == "white"]
        self._streams: dict[tuple, np.random.Generator] = {}
        for key in keys:
            stream = np.random.Generator(type(rng.bit_generator)())
            stream.bit_generator.state = rng.bit_generator.state
            self._streams[key] = stream
            for done in range(0, N, SKIP_CHUNK):
                rng.standard_normal(min(SKIP_CHUNK, N - done))

    def block(self, first: int, count: int) -> Block:
        """Steps [first, first + count); blocks must be asked for in order (the streams move on)."""
        sc, h = self.scenario, self.scenario.step
        noise = {i: self._streams[("connection", i)].standard_normal(count) * math.sqrt(c.noise_psd / h)
                 for i, c in enumerate(sc.connections) if c.noise_psd > 0}
        t = np.arange(first, first + count) * h
        values, rates, on = {}, {}, {}
        for inj in sc.injections:
            streams = {j: self._streams[(inj.name, j)] for j, term in enumerate(inj.terms) if term.kind == "white"}
            value, rate = table(inj.terms, t, streams, h, self.t_end)
            on[inj.name] = switched_on(sc, inj.name, inj.enabled, first, count)
            values[inj.name] = np.where(on[inj.name], value, 0.0)
            rates[inj.name] = np.where(on[inj.name], rate, 0.0)
        return Block(noise, values, rates, on)


def realise(scenario: Scenario, rng: np.random.Generator) -> Block:
    """The whole run's realisation at once (what an SSP archive's signal table holds)."""
    return Realisation(scenario, rng).block(0, scenario.steps)


class SignalPlan(NamedTuple):
    """A state-dependent injected signal as the loop evaluates it."""

    on: list
    values: list
    terms: list  # (term, source column, read at this step?)
    operator: object
    operator_col: int
    operator_now: bool
    col: int


def evaluate(signals: list[SignalPlan], k: int, t: float, r, prev) -> None:
    """The state-dependent injected signals of the block's row k (time t) into row ``r``: tabulated
    part, terms and operator, reading each source at this step (a plant already read) or at the
    step before."""
    for on, values, terms, operator, operator_col, operator_now, col in signals:
        if on[k]:
            v = values[k]
            for term, src, now in terms:
                v += term.value((r if now else prev)[src], t)
            if operator is not None:
                v += operator.torque(t, (r if operator_now else prev)[operator_col])
            r[col] = v
        else:
            r[col] = 0.0
