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

    ``values`` and ``rates`` are the tabulated part already switched by the events' enable and
    disable (0 while off); only the state-dependent part is evaluated step by step."""

    name: str
    on: list  # per step: is the signal enabled
    values: np.ndarray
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
        return bool(self.state_terms) or self.operator is not None


def switched_on(scenario: Scenario, name: str, enabled: bool) -> np.ndarray:
    """Per step, whether the injection ``name`` is on: its initial state, then the events in time order."""
    on = np.full(scenario.steps, enabled)
    for ev in scenario.events:
        k = int(math.floor(ev.time / scenario.step + 1e-9))
        if name in ev.enable:
            on[k:] = True
        if name in ev.disable:
            on[k:] = False
    return on


@dataclass
class Realisation:
    """The seeded part of a run, exactly as the master draws it: per noisy connection its noise,
    per injection its tabulated value and rate (switched by the events), per step."""

    noise: dict[int, np.ndarray]  # connection index -> noise
    values: dict[str, np.ndarray]
    rates: dict[str, np.ndarray]
    on: dict[str, np.ndarray]


def realise(scenario: Scenario, rng: np.random.Generator) -> Realisation:
    """What ``rng`` gives the run, drawn in the master's order: the connections' noise, then each
    injection's table (the operators' tremor is drawn step by step later)."""
    N, h = scenario.steps, scenario.step
    noise = {i: rng.standard_normal(N) * math.sqrt(c.noise_psd / h)
             for i, c in enumerate(scenario.connections) if c.noise_psd > 0}
    values, rates, on = {}, {}, {}
    for inj in scenario.injections:
        value, rate = table(inj.terms, np.arange(N) * h, rng, h)
        on[inj.name] = switched_on(scenario, inj.name, inj.enabled)
        values[inj.name] = np.where(on[inj.name], value, 0.0)
        rates[inj.name] = np.where(on[inj.name], rate, 0.0)
    return Realisation(noise, values, rates, on)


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
    """The state-dependent injected signals of step k into row ``r``: tabulated part, terms and
    operator, reading each source at this step (a plant already read) or at the step before."""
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
