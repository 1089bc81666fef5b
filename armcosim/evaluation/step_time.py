"""Each FMU's doStep time against the sample period: the budget a real-time target must keep.

The log's ``/step_time`` channel (``cosim.timing``) holds, per step, each participant's
``fmi2DoStep`` wall time, the whole step's, and in a paced run how late the step began. The check
judges a quantile of every participant's doStep time (0.99 by default: one preempted call in a
hundred is the machine's, not the controller's) against a limit in seconds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..mcaplog import DO_STEP_SUFFIX as DO_STEP
from ..mcaplog import STEP_TIME_TOPIC, RunLog
from .results import CheckResult

NAME = STEP_TIME_TOPIC.lstrip("/")  # as RunLog.topics names it


class Spread(NamedTuple):
    """The distribution of one timed field over a run (s)."""

    field: str
    p50: float
    p99: float
    max: float
    samples: int


def spreads(log: RunLog) -> list[Spread]:
    """p50, p99 and max of every field of ``/step_time`` (none when the log has no step times)."""
    fields = log.topics.get(NAME, {})
    out = []
    for name, values in fields.items():
        if name == "time" or not values.size:
            continue
        p50, p99 = np.quantile(values, [0.5, 0.99])
        out.append(Spread(name, float(p50), float(p99), float(values.max()), int(values.size)))
    return out


def participant(field: str) -> str:
    """'controller_do_step' -> 'controller'."""
    return field.removesuffix(DO_STEP)


def step_time_check(log: RunLog, limit: float, quantile: float = 0.99) -> CheckResult:
    """The ``quantile`` of every FMU's doStep time ≤ ``limit`` s; the message names the worst FMU
    with its p50/p99/max. A log without step times fails: the limit would bound nothing."""
    name = "step time"
    fields = {f: v for f, v in log.topics.get(NAME, {}).items() if f.endswith(DO_STEP) and v.size}
    if not fields:
        return CheckResult(name, False, math.nan, limit, "the log has no step times (/step_time): run it again "
                           "without --no-step-times", judged=False)
    at = {f: float(np.quantile(v, quantile)) for f, v in fields.items()}
    worst = max(at, key=lambda f: at[f])
    ok = all(value <= limit for value in at.values())
    v = fields[worst] * 1e6  # µs
    share = float(np.mean(v > limit * 1e6))
    return CheckResult(name, ok, at[worst], limit,
                       f"{', '.join(participant(f) for f in fields)}: q{quantile:g} of {participant(worst)}'s doStep "
                       f"= {at[worst] * 1e6:.3g} µs (p50 {np.quantile(v, 0.5):.3g} µs, max {v.max():.3g} µs; "
                       f"{share:.2%} of steps over {limit * 1e6:g} µs) (limit {limit * 1e6:g} µs)")
