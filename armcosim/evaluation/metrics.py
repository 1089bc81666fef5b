"""Numbers computed from a run log: the admittance error per phase, peak torque, energies.

Shared by ``check`` (gates) and ``report`` (tables), so both judge the same numbers.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import RunLog

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def scenario_tables(log: RunLog) -> dict:
    """The tables of the scenario attached to the log; {} when there is none or it is damaged
    (a damaged log already fails its integrity check)."""
    try:
        text = log.scenario_text
        return tomllib.loads(text) if text else {}
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return {}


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
    max_error: float
    rms_error: float
    peak_u: float


def phases(log: RunLog) -> list[dict]:
    sc = scenario_tables(log)
    ph = sc.get("phases") or [{"name": "run", "start": 0.0}]
    if "duration" in sc:
        duration = float(sc["duration"])
    else:  # a log without its scenario: the phases end with the last sample
        ends = [fields["time"][-1] for fields in log.topics.values() if fields["time"].size]
        duration = max(ends, default=0.0)
    out = []
    for i, p in enumerate(ph):
        end = float(ph[i + 1]["start"]) if i + 1 < len(ph) else duration
        out.append({"name": p.get("name", f"phase {i + 1}"), "start": float(p["start"]), "end": end})
    return out


def error_signal(log: RunLog, expr: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    sc = scenario_tables(log)
    expr = expr or sc.get("checks", {}).get("error", "controller.theta_d - plant.theta")
    first = expr.split(".")[0].strip()
    return log.time(first), expression(log, expr)


def phase_stats(log: RunLog, settle: float | None = None, error: str | None = None,
                torque: str | None = None) -> list[PhaseStats]:
    sc = scenario_tables(log)
    checks = sc.get("checks", {})
    settle = float(checks.get("settle", 0.0)) if settle is None else settle
    t, e = error_signal(log, error)
    u = log.signal(torque or checks.get("torque", "controller.u"))
    stats = []
    for p in phases(log):
        m = (t >= p["start"] + settle) & (t < p["end"])
        if not m.any():
            stats.append(PhaseStats(p["name"], p["start"], p["end"], math.nan, math.nan, math.nan))
            continue
        stats.append(PhaseStats(p["name"], p["start"], p["end"], float(np.max(np.abs(e[m]))),
                                float(np.sqrt(np.mean(e[m] ** 2))), float(np.max(np.abs(u[m])))))
    return stats


def work(log: RunLog, torque: str, velocity: str, t0: float = -math.inf, t1: float = math.inf) -> float:
    """∫ torque · velocity dt over [t0, t1] (trapezoid on the logged samples)."""
    t = log.time(torque.split(".")[0])
    m = (t >= t0) & (t <= t1)
    if m.sum() < 2:
        raise ArmcosimError(f"no samples between {t0} and {t1} s to integrate {torque} · {velocity}")
    return float(np.trapezoid(log.signal(torque)[m] * log.signal(velocity)[m], t[m]))
