"""Checks on a run log that a CI pipeline gates on: admittance error per phase, stability,
saturation (and the passivity observer). Each check is a (name, passed, value, limit, message);
the command exits 1 if any fails and can write JUnit XML."""

from __future__ import annotations

import math
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring

import numpy as np

from ..errors import ArmcosimError
from ..files import write_bytes
from ..mcaplog import RunLog
from .identify import identify
from .metrics import check_setting, log_scenario, phase_stats
from .passivity import passivity_check
from .results import EVALUATION_ERRORS, CheckResult


def run_checks(log: RunLog, max_error: list[float] | float | None = None, max_torque: float | None = None,
               theta_bound: float | None = None, settle: float | None = None,
               passivity_tolerance: float | None = None, admittance_gap_db: float | None = None) -> list[CheckResult]:
    """The checks a CI pipeline gates on, judged from a log alone.

    Every limit comes from the argument when given, else from the scenario's ``[checks]`` table
    (the scenario travels in the log). Log integrity, completion, finite and bounded signals and
    the presence of samples are always checked.

    Parameters
    ----------
    log : RunLog
        From ``armcosim.mcaplog.read_log``.
    max_error : float or list of float, optional
        Limit on max |θd − θ| (rad): one for every phase, or one per phase.
    max_torque : float, optional
        Limit on the peak |u| (N·m).
    theta_bound : float, optional
        Bound on every angle (rad); 10 by default.
    settle : float, optional
        Seconds at the start of each phase left out of the error check.
    passivity_tolerance : float, optional
        How far below zero the passivity observer's energy may go (J).
    admittance_gap_db : float, optional
        Limit on the identified admittance's gap to the design's Z̄2 (dB).

    Returns
    -------
    list of CheckResult
        One per check, failed ones included (a check that cannot be evaluated fails, saying why).
    """
    sc = log_scenario(log)
    cfg = sc.checks if sc else {}  # what the scenario asks to check; defaults from check_setting
    results: list[CheckResult] = [integrity_check(log)]
    info = log.metadata.get("result", {})
    completed = info.get("completed", "false") == "true" and log.complete
    results.append(CheckResult("run completed", completed, float(info.get("steps", "nan") or "nan"), math.nan,
                               "run finished" if completed else
                               f"run stopped early: {info.get('diagnosis') or 'log has no footer (killed?)'}"))
    # stability: everything finite and bounded
    bound = float(theta_bound if theta_bound is not None else check_setting(log, "theta_bound"))
    worst, worst_name = 0.0, ""
    finite = True
    for topic, fields in log.topics.items():
        for name, values in fields.items():
            if name == "time" or values.size == 0:
                continue
            if not np.all(np.isfinite(values)):
                finite = False
                worst_name = f"{topic}.{name}"
    results.append(CheckResult("finite signals", finite, math.nan, math.nan,
                               "all logged signals finite" if finite else f"{worst_name} has NaN/Inf"))
    for topic, fields in log.topics.items():
        if "theta" in fields and fields["theta"].size:
            peak = float(np.nanmax(np.abs(fields["theta"])))
            if peak > worst:
                worst, worst_name = peak, f"{topic}.theta"
    results.append(CheckResult("bounded angle", worst <= bound, worst, bound,
                               f"max |{worst_name or 'theta'}| = {worst:.4g} rad (limit {bound:g})"))
    # admittance error per phase
    limits = max_error if max_error is not None else cfg.get("max_error")
    samples = sum(fields["time"].size for fields in log.topics.values())
    results.append(CheckResult("messages logged", samples > 0, float(samples), math.nan,
                               f"{samples} messages" if samples else "the log holds no messages"))
    try:
        stats = phase_stats(log, settle=settle)
    except EVALUATION_ERRORS as exc:
        stats = []
        results.append(CheckResult("admittance error", False, math.nan, math.nan, _reason(exc)))
    if limits is not None and stats:
        limits = per_phase(limits, [st.name for st in stats])
        for st, lim in zip(stats, limits, strict=True):
            ok = math.isfinite(st.max_error) and st.max_error <= float(lim)
            results.append(CheckResult(f"error: {st.name}", ok, st.max_error, float(lim),
                                       f"max |e| = {st.max_error:.4g} rad, RMS {st.rms_error:.3g} (limit {lim:g})"))
    # saturation / peak torque
    torque_limit = max_torque if max_torque is not None else cfg.get("max_torque")
    if torque_limit is not None and stats:
        peak = max(s.peak_u for s in stats)
        results.append(CheckResult("peak torque", peak <= float(torque_limit), peak, float(torque_limit),
                                   f"max |u| = {peak:.4g} N·m (limit {float(torque_limit):g})"))
    gap_limit = admittance_gap_db if admittance_gap_db is not None else cfg.get("admittance_gap_db")
    if gap_limit is not None:
        try:
            data = identify(log)
            gap = float(np.max(np.abs(data["gap_db"])))
            results.append(CheckResult("identified admittance", gap <= float(gap_limit), gap, float(gap_limit),
                                       f"max |identified / Z̄2| = {gap:.3f} dB over {data['frequency_hz'][0]:g}–"
                                       f"{data['frequency_hz'][-1]:g} Hz (limit {float(gap_limit):g} dB)"))
        except EVALUATION_ERRORS as exc:
            results.append(CheckResult("identified admittance", False, math.nan, float(gap_limit), _reason(exc)))
    tol = passivity_tolerance if passivity_tolerance is not None else cfg.get("passivity_tolerance")
    if tol is not None:
        try:
            results.append(passivity_check(log, float(tol)))
        except EVALUATION_ERRORS as exc:
            results.append(CheckResult("passivity observer", False, math.nan, -float(tol), _reason(exc)))
    return results


def _reason(exc: Exception) -> str:
    """An evaluator's failure as a check message (KeyError quotes its text)."""
    text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
    return f"cannot be evaluated on this log: {text}"


def per_phase(limits, names: list[str]) -> list[float]:
    """One limit for every phase, or one per phase; any other count is an error (never truncated)."""
    values = list(limits) if isinstance(limits, (list, tuple)) else [limits]
    if len(values) == 1:
        return values * len(names)
    if len(values) != len(names):
        raise ArmcosimError(f"max_error: {len(values)} limits for {len(names)} phases ({', '.join(names)}); "
                            "give one limit for all phases or one per phase")
    return values


def integrity_check(log: RunLog) -> CheckResult:
    """The log file itself: every CRC, the footer, the summary against the data."""
    ok = not log.problems
    return CheckResult("log integrity", ok, float(len(log.problems)), 0.0,
                       "CRCs, footer and summary consistent" if ok else "; ".join(log.problems))


def unreadable(reason: str) -> list[CheckResult]:
    """The result of checking a file that is not a readable log at all."""
    return [CheckResult("log integrity", False, math.nan, 0.0, reason)]


def junit_xml(results: list[CheckResult], suite: str) -> bytes:
    failures = sum(not r.passed for r in results)
    ts = Element("testsuite", name=suite, tests=str(len(results)), failures=str(failures), errors="0")
    for r in results:
        case = SubElement(ts, "testcase", classname=f"armcosim.check.{suite}", name=r.name)
        if not r.passed:
            f = SubElement(case, "failure", message=r.message)
            f.text = r.message
        else:
            SubElement(case, "system-out").text = r.message
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(ts)


def write_junit(results: list[CheckResult], path: Path, suite: str) -> None:
    write_bytes(path, junit_xml(results, suite))
