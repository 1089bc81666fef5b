"""Numbers computed from a run log: the admittance error per phase, peak torque, energies.

Shared by ``check`` (gates) and ``report`` (tables), so both judge the same numbers.
"""

from __future__ import annotations

import functools
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import RunLog
from ..scenario import Scenario, parse, with_duration
from ..scenario.model import CHECK_DEFAULTS, WORKLOAD_DEFAULTS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def log_scenario(log: RunLog) -> Scenario | None:
    """The scenario the log ran, rebuilt by the loader from the TOML the log carries (offline: no
    file it names is opened); None when there is none or it no longer parses (a damaged log
    already fails its integrity check). Computed once per log."""
    if "scenario" not in log.derived:
        try:
            text, bases = log.scenario_text, tuple(sorted(log.scenario_bases.items()))
        except ValueError:  # the scenario's or a base's bytes are no UTF-8 (a damaged log)
            text = bases = None
        log.derived["scenario"] = _scenario_of(text, log.info.get("scenario") or log.path.stem, bases,
                                               log.info.get("duration")) if text else None
    return log.derived["scenario"]


@functools.lru_cache(maxsize=8)
def _scenario_of(text: str, name: str, bases: tuple[tuple[str, str], ...], duration: str | None) -> Scenario | None:
    """The scenario of a log's TOML, parsed once per process for every log that carries the same
    text (a campaign's runs all do: 4 % of a run's cost was parsing it again). Read only, like
    the rest of what a log derives."""
    try:
        sc = parse(tomllib.loads(text), text, Path(f"{name}.toml"), check_parameters=False, offline=True,
                   bases=dict(bases))
        ran = float(sc.duration if duration is None else duration)
        if ran != sc.duration:  # run with --duration: its phases and checks as that run cut them
            sc = with_duration(sc, ran)
    except (ValueError, tomllib.TOMLDecodeError, RecursionError, ArmcosimError):  # ValueError: a bad duration
        sc = None
    return sc


def check_setting(log: RunLog, key: str):
    """A [checks] value of the log's scenario, or the evaluators' one default."""
    sc = log_scenario(log)
    return sc.check_setting(key) if sc else CHECK_DEFAULTS.get(key)


def workload_setting(log: RunLog, key: str):
    sc = log_scenario(log)
    return sc.workload_setting(key) if sc else WORKLOAD_DEFAULTS[key]


def report_table(log: RunLog) -> dict:
    """The log's scenario's [report] table ({} without one)."""
    sc = log_scenario(log)
    return sc.report if sc else {}


def expression(log: RunLog, expr: str) -> np.ndarray:
    """Evaluate 'a.b', 'a.b - c.d' or 'a.b + c.d' on the log's signals."""
    parts = re.split(r"\s*([+-])\s*", expr.strip())
    value = log.signal(parts[0]).copy()
    for op, ref in zip(parts[1::2], parts[2::2], strict=True):
        other = log.signal(ref)
        if other.shape != value.shape:
            raise ArmcosimError(f"{expr!r}: {parts[0]} has {value.size} samples and {ref} {other.size}")
        value = value - other if op == "-" else value + other
    return value


@dataclass
class PhaseStats:
    name: str
    start: float
    end: float
    max_error: float  # the worst of the error expressions (one per joint)
    rms_error: float  # that expression's RMS
    peak_u: float
    worst: str = ""  # the expression the two error figures are of


def phases(log: RunLog) -> list[dict]:
    """The scenario's phases with their ends; one phase over the samples for a log without one."""
    sc = log_scenario(log)
    if sc is not None:
        ph, duration = sc.phases, sc.duration
    else:  # a log without its scenario: the phases end with the last sample
        ends = [fields["time"][-1] for fields in log.topics.values() if fields["time"].size]
        ph, duration = [{"name": "run", "start": 0.0}], max(ends, default=0.0)
    return [{"name": p["name"], "start": float(p["start"]),
             "end": float(ph[i + 1]["start"]) if i + 1 < len(ph) else duration} for i, p in enumerate(ph)]


def error_expressions(log: RunLog, expr: str | list[str] | None = None) -> list[str]:
    """The tracking errors judged: the scenario's ``error``, one expression or one per joint."""
    expr = expr or check_setting(log, "error")
    return list(expr) if isinstance(expr, (list, tuple)) else [expr]


def error_signal(log: RunLog, expr: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(t, e) of one error expression (the first of the scenario's when none is given)."""
    expr = expr or error_expressions(log)[0]
    first = expr.split(".")[0].strip()
    return log.time(first), expression(log, expr)


def phase_stats(log: RunLog, settle: float | None = None, error: str | list[str] | None = None,
                torque: str | None = None) -> list[PhaseStats]:
    """Per phase: the worst error expression's max |e| and RMS (after ``settle``), and the true
    peak |u| (every sample: the settle time masks the tracking error only)."""
    settle = float(check_setting(log, "settle")) if settle is None else settle
    errors = [(expr, *error_signal(log, expr)) for expr in error_expressions(log, error)]
    u = log.signal(torque or check_setting(log, "torque"))
    tu = log.time((torque or check_setting(log, "torque")).split(".")[0])
    stats = []
    for p in phases(log):
        whole = (tu >= p["start"]) & (tu < p["end"])
        peak_u = float(np.max(np.abs(u[whole]))) if whole.any() else math.nan
        judged = []
        for expr, t, e in errors:
            m = (t >= p["start"] + settle) & (t < p["end"])
            if m.any():
                judged.append(PhaseStats(p["name"], p["start"], p["end"], float(np.max(np.abs(e[m]))),
                                         float(np.sqrt(np.mean(e[m] ** 2))), peak_u, expr))
        # the worst expression (a NaN error is the worst of all); NaN where the phase has no samples
        stats.append(max(judged, key=lambda st: math.inf if math.isnan(st.max_error) else st.max_error)
                     if judged else PhaseStats(p["name"], p["start"], p["end"], math.nan, math.nan, peak_u))
    return stats


def cumulative_work(t: np.ndarray, torque: np.ndarray, velocity: np.ndarray, t0: float = -math.inf) -> np.ndarray:
    """∫ from t0 of torque · velocity dt up to each sample: the trapezoids between samples at or
    after t0, as :func:`work` sums them (so its value at t1 is work's); 0 before t0."""
    power = torque * velocity
    segments = 0.5 * (power[1:] + power[:-1]) * np.diff(t) * (t[:-1] >= t0)
    return np.concatenate([[0.0], np.cumsum(segments)])


def work(log: RunLog, torque: str, velocity: str, t0: float = -math.inf, t1: float = math.inf) -> float:
    """∫ torque · velocity dt over [t0, t1] (trapezoid on the logged samples)."""
    t = log.time(torque.split(".")[0])
    m = (t >= t0) & (t <= t1)
    if m.sum() < 2:
        raise ArmcosimError(f"no samples between {t0} and {t1} s to integrate {torque} · {velocity}")
    return float(np.trapezoid(log.signal(torque)[m] * log.signal(velocity)[m], t[m]))
