"""Checks on a run log that a CI pipeline gates on: admittance error per phase, stability,
saturation (and the passivity observer). Each check is a (name, passed, value, limit, message);
the command exits 1 if any fails and can write JUnit XML."""

from __future__ import annotations

import importlib.metadata
import json
import math
import re
import socket
import time
from datetime import datetime
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring

import numpy as np

from ..errors import ArmcosimError
from ..filesystem.writes import write_bytes
from ..mcaplog import RunLog
from ..scenario.schema import number_problem
from .identify import identify
from .metrics import check_setting, error_expressions, log_scenario, phase_stats
from .passivity import passivity_check
from .results import EVALUATION_ERRORS, CheckResult
from .step_time import step_time_check

# the limits a check takes, with the range in which each means something (a bound of 0 or below,
# a negative settle time, NaN or inf is a mistake to report, not a limit to judge by)
LIMIT_RANGES = {"max_error": {"gt": 0.0}, "max_torque": {"gt": 0.0}, "theta_bound": {"gt": 0.0},
                "settle": {"ge": 0.0}, "passivity_tolerance": {"ge": 0.0}, "admittance_gap_db": {"gt": 0.0},
                "max_step_time": {"gt": 0.0}, "step_time_quantile": {"gt": 0.0, "le": 1.0}}


def limit_problems(limits: dict, spell=lambda key: key) -> list[str]:
    """What is wrong with the limits given (None: not given), each naming the limit as ``spell``
    writes it (the command line's --max-error, the API's max_error) and the allowed range."""
    out = []
    for key, value in limits.items():
        if value is None:
            continue
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        if not values:
            out.append(f"{spell(key)}: give at least one value")
        for v in values:
            if problem := number_problem(v, **LIMIT_RANGES[key]):
                out.append(f"{spell(key)} {problem}")
    return out


def run_checks(log: RunLog, max_error: list[float] | float | None = None, max_torque: float | None = None,
               theta_bound: float | None = None, settle: float | None = None,
               passivity_tolerance: float | None = None, admittance_gap_db: float | None = None,
               max_step_time: float | None = None, step_time_quantile: float | None = None) -> list[CheckResult]:
    """The checks a CI pipeline gates on, judged from a log alone.

    Every limit comes from the argument when given, else from the scenario's ``[checks]`` table
    (the scenario travels in the log). Log integrity, completion, finite and bounded signals, fault
    flags and the presence of samples are always checked. What a bound covers is keyed to what the
    FMUs declare (the log's channels carry each field's causality and unit): the angle bound holds
    every output in rad, the torque limit every output in N.m, each at every sample; the settle
    time leaves out only the start of each phase's tracking error.

    Parameters
    ----------
    log : RunLog
        From ``armcosim.mcaplog.read_log``.
    max_error : float or list of float, optional
        Limit on max |θd − θ| (rad, > 0): one for every phase, or one per phase.
    max_torque : float, optional
        Limit on the peak |value| of every FMU output in N·m (> 0).
    theta_bound : float, optional
        Bound on the peak |value| of every FMU output in rad (> 0); 10 by default.
    settle : float, optional
        Seconds at the start of each phase left out of the error check (>= 0).
    passivity_tolerance : float, optional
        How far below zero the passivity observer's energy may go (J, >= 0).
    admittance_gap_db : float, optional
        Limit on the identified admittance's gap to the design's Z̄2 (dB, > 0).
    max_step_time : float, optional
        Limit on every FMU's doStep wall time (s, > 0), judged at ``step_time_quantile``; the
        log's ``/step_time`` channel holds the times (1e-3 is the paper's 1 kHz sample period).
    step_time_quantile : float, optional
        The quantile of the doStep times judged (0 < q <= 1; 0.99 by default, 1 is the maximum).

    Returns
    -------
    list of CheckResult
        One per check, failed ones included (a check that cannot be evaluated fails, saying why).

    Raises
    ------
    ArmcosimError
        A limit outside its range (naming it and the range).
    """
    given = {"max_error": max_error, "max_torque": max_torque, "theta_bound": theta_bound, "settle": settle,
             "passivity_tolerance": passivity_tolerance, "admittance_gap_db": admittance_gap_db,
             "max_step_time": max_step_time, "step_time_quantile": step_time_quantile}
    if problems := limit_problems(given):
        raise ArmcosimError("; ".join(problems))
    if step_time_quantile is not None and max_step_time is None:
        raise ArmcosimError("step_time_quantile: judges max_step_time, which is not given (--max-step-time SECONDS)")
    sc = log_scenario(log)
    cfg = sc.checks if sc else {}  # what the scenario asks to check; defaults from check_setting
    results = _TimedResults()
    results.append(integrity_check(log))
    info = log.metadata.get("result", {})
    completed = info.get("completed", "false") == "true" and log.complete
    results.append(CheckResult("run completed", completed, float(info.get("steps", "nan") or "nan"), math.nan,
                               "run finished" if completed else
                               f"run stopped early: {info.get('diagnosis') or 'log has no footer (killed?)'}"))
    if kept_nothing(log):  # nothing to judge the signals by: one line says why, and it fails
        results.append(CheckResult("time series", False, 0.0, math.nan, "this log keeps no time series ([log] "
                                   "channels = []): its signals cannot be judged from it; its run's campaign table "
                                   "holds the checks judged where it ran", judged=False))
        return list(results)
    results.append(finite_check(log))
    bound = float(theta_bound if theta_bound is not None else check_setting(log, "theta_bound"))
    results.append(peak_check(log, "bounded angle", "rad", bound, cfg.get("angle_outputs")))
    faults = fault_check(log)
    if faults is not None:
        results.append(faults)
    # admittance error per phase
    limits = max_error if max_error is not None else cfg.get("max_error")
    samples = sum(fields["time"].size for fields in log.topics.values())
    results.append(CheckResult("messages logged", samples > 0, float(samples), math.nan,
                               f"{samples} messages" if samples else "the log holds no messages"))
    try:
        stats = phase_stats(log, settle=settle)
    except EVALUATION_ERRORS as exc:
        stats = []
        results.append(CheckResult("admittance error", False, math.nan, math.nan, _reason(exc), judged=False))
    if limits is not None and stats:
        limits = per_phase(limits, [st.name for st in stats])
        for st, lim in zip(stats, limits, strict=True):
            ok = math.isfinite(st.max_error) and st.max_error <= float(lim)
            which = f" ({st.worst})" if len(error_expressions(log)) > 1 else ""
            detail = f"max |e| = {st.max_error:.4g} rad, RMS {st.rms_error:.3g}{which} (limit {lim:g})"
            if not st.worst:  # no sample of the phase is past its settle time (a run cut short, say)
                settled = float(check_setting(log, "settle")) if settle is None else settle
                detail = (f"no sample to judge: the log holds none from {st.start + settled:g} s (the phase's "
                          f"start {st.start:g} s plus the {settled:g}-s settle time) to its end {st.end:g} s "
                          f"(limit {lim:g})")
            results.append(CheckResult(f"error: {st.name}", ok, st.max_error, float(lim), detail))
    # saturation: every torque at every sample, phase starts included
    torque_limit = max_torque if max_torque is not None else cfg.get("max_torque")
    if torque_limit is not None:
        results.append(peak_check(log, "peak torque", "N.m", float(torque_limit), cfg.get("torque_outputs")))
    gap_limit = admittance_gap_db if admittance_gap_db is not None else cfg.get("admittance_gap_db")
    if gap_limit is not None:
        try:
            data = identify(log)
            gap = float(np.max(np.abs(data["gap_db"])))
            results.append(CheckResult("identified admittance", gap <= float(gap_limit), gap, float(gap_limit),
                                       f"max |identified / Z̄2| = {gap:.3f} dB over {data['frequency_hz'][0]:g}–"
                                       f"{data['frequency_hz'][-1]:g} Hz (limit {float(gap_limit):g} dB)"))
        except EVALUATION_ERRORS as exc:
            results.append(CheckResult("identified admittance", False, math.nan, float(gap_limit), _reason(exc),
                                       judged=False))
    tol = passivity_tolerance if passivity_tolerance is not None else cfg.get("passivity_tolerance")
    if tol is not None:
        try:
            results.append(passivity_check(log, float(tol)))
        except EVALUATION_ERRORS as exc:
            results.append(CheckResult("passivity observer", False, math.nan, -float(tol), _reason(exc),
                                       judged=False))
    if max_step_time is not None:
        results.append(step_time_check(log, float(max_step_time),
                                       0.99 if step_time_quantile is None else float(step_time_quantile)))
    return list(results)


class _TimedResults(list):
    """The results in order, each given the time since the one before it (what computing it took)."""

    def __init__(self):
        super().__init__()
        self._last = time.perf_counter()

    def append(self, result: CheckResult) -> None:
        now = time.perf_counter()
        result.seconds, self._last = now - self._last, now
        super().append(result)


def kept_nothing(log: RunLog) -> bool:
    """A log file whose scenario's [log] kept no channel (a campaign's summary log); a run judged
    from memory (``read_back`` False) has every channel whatever its file keeps."""
    if not log.read_back:
        return False
    try:
        return json.loads(log.info.get("log", "{}")).get("channels") == []
    except (ValueError, AttributeError):
        return False


def finite_check(log: RunLog) -> CheckResult:
    """Every logged value finite (a NaN anywhere is a failed run, whatever else passes)."""
    bad = [f"{topic}.{name}" for topic, fields in log.topics.items() for name, values in fields.items()
           if name != "time" and not np.all(np.isfinite(values))]
    return CheckResult("finite signals", not bad, float(len(bad)), math.nan,
                       "all logged signals finite" if not bad else f"{', '.join(bad)} has NaN/Inf")


UNIT_TEXT = {"rad": "rad", "N.m": "N·m"}


def peak_check(log: RunLog, name: str, unit: str, limit: float, covers: list[str] | None = None) -> CheckResult:
    """|value| ≤ limit at every sample of every FMU output the log declares in ``unit`` (or of the
    ones ``covers`` names, each of which must be such an output); the message names each signal
    covered and the worst one with its time. A bound that covers nothing fails: it must not read
    as a pass."""
    shown = UNIT_TEXT.get(unit, unit)
    refs = log.outputs_in(unit)
    if refs is None:
        return CheckResult(name, False, math.nan, limit, "cannot be evaluated on this log: its channels do not "
                           "declare their fields' units (written by an older armcosim or another tool); run it again",
                           judged=False)
    if covers is not None:
        if stray := [ref for ref in covers if ref not in refs]:
            return CheckResult(name, False, math.nan, limit, f"{', '.join(stray)}: not a logged output in {shown} "
                               f"(outputs in {shown}: {', '.join(refs) or 'none'})")
        refs = list(covers)
    refs = [ref for ref in refs if log.signal(ref).size]
    if not refs:
        return CheckResult(name, False, math.nan, limit, f"no logged output is in {shown}: the limit {limit:g} "
                           f"{shown} bounds nothing")
    peaks = {ref: np.abs(log.signal(ref)) for ref in refs}
    # NaN sorts as the worst: a signal that is not finite is not within any bound
    worst = max(refs, key=lambda ref: math.inf if np.isnan(peaks[ref]).any() else float(np.max(peaks[ref])))
    i = int(np.argmax(np.where(np.isnan(peaks[worst]), np.inf, peaks[worst])))
    value = float(peaks[worst][i])
    t = float(log.time(worst.split(".")[0])[i])
    ok = all(bool(np.all(p <= limit)) for p in peaks.values())
    return CheckResult(name, ok, value, limit, f"{', '.join(refs)}: max |{worst}| = {value:.4g} {shown} at "
                       f"t = {t:.3f} s (limit {limit:g})")


def fault_check(log: RunLog) -> CheckResult | None:
    """Every logged ``fault`` output an FMU declares (the controller's: 1 non-finite input,
    2 non-finite output) is 0 at every sample; None when no FMU logs one."""
    refs = [f"{topic}.{name}" for topic in log.topics for name, info in log.fields(topic).items()
            if info.causality == "output" and info.variable.rsplit(".", 1)[-1] == "fault" and name in log.topics[topic]]
    if not refs:
        return None
    raised = [(ref, np.flatnonzero(log.signal(ref) != 0)) for ref in refs]
    raised = [(ref, idx) for ref, idx in raised if idx.size]
    if not raised:
        return CheckResult("fault flags", True, 0.0, 0.0, f"{', '.join(refs)}: 0 at every sample")
    ref, idx = raised[0]
    t = float(log.time(ref.split(".")[0])[idx[0]])
    return CheckResult("fault flags", False, float(sum(idx.size for _, idx in raised)), 0.0,
                       f"{', '.join(refs)}: {ref} = {log.signal(ref)[idx[0]]:g} first at t = {t:.3f} s "
                       f"({sum(idx.size for _, idx in raised)} samples flagged)")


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
    said = "CRCs, footer and summary consistent" if log.read_back else (
        "written whole by this run (judged from memory; 'armcosim check' reads the file and its CRCs)")
    return CheckResult("log integrity", ok, float(len(log.problems)), 0.0,
                       said if ok else "; ".join(log.problems), judged=ok)


def unreadable(reason: str) -> list[CheckResult]:
    """The result of checking a file that is not a readable log at all."""
    return [CheckResult("log integrity", False, math.nan, 0.0, reason, judged=False)]


def junit_xml(results: list[CheckResult], suite: str, properties: dict[str, str] | None = None,
              timestamp: str | None = None, seconds: float | None = None) -> bytes:
    """JUnit XML as Jenkins (the xunit plugin's junit-10.xsd) and GitLab read it: one
    ``<testsuite>`` for the log, with its time, timestamp and properties (log, scenario, seed,
    armcosim version), and a ``<testcase>`` per check with its time. A check over its limit is a
    ``<failure>``; one that could not judge the log (unreadable, damaged, a signal missing) an
    ``<error>``."""
    failures = sum(not r.passed and r.judged for r in results)
    errors = sum(not r.passed and not r.judged for r in results)
    total = sum(r.seconds for r in results) if seconds is None else seconds
    counts = {"tests": str(len(results)), "failures": str(failures), "errors": str(errors),
              "time": f"{total:.3f}"}  # junit-10.xsd: at most 3 decimals
    root = Element("testsuites", name="armcosim check", **counts)
    ts = SubElement(root, "testsuite", name=xml_text(suite), timestamp=timestamp or now_iso(),
                    hostname=socket.gethostname(), skipped="0", **counts)
    props = SubElement(ts, "properties")
    for key, value in (properties or {}).items():
        SubElement(props, "property", name=key, value=xml_text(value))
    for r in results:
        case = SubElement(ts, "testcase", classname=xml_text(f"armcosim.check.{suite}"), name=r.name,
                          time=f"{r.seconds:.3f}")
        message = xml_text(r.message)
        if not r.passed:
            f = SubElement(case, "failure" if r.judged else "error", message=message,
                           type="limit exceeded" if r.judged else "log not judged")
            f.text = message
        else:
            SubElement(case, "system-out").text = message
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root)


_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def xml_text(value) -> str:
    """``value`` as text XML 1.0 can hold: a character it cannot (a control character from a log's
    file name, say) becomes U+FFFD, so the JUnit file stays well-formed."""
    return _NOT_XML.sub("\ufffd", str(value))


def now_iso() -> str:
    """The local time as ISO 8601 without a zone (the form junit-10.xsd's timestamp takes)."""
    return datetime.now().replace(microsecond=0).isoformat()


def log_properties(path: Path, log: RunLog | None) -> dict[str, str]:
    """What a JUnit suite says of its log: where it is, the scenario and seed it ran, and the
    armcosim that checks it (and the one that wrote it, when the log says)."""
    info = log.info if log is not None else {}
    props = {"log": str(Path(path).resolve()), "scenario": info.get("scenario", ""), "seed": info.get("seed", ""),
             "armcosim": _version()}
    if "armcosim" in info:
        props["armcosim (run)"] = info["armcosim"]
    return props


def _version() -> str:
    try:
        return importlib.metadata.version("armcosim")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a source tree not installed
        return "unknown"


def write_junit(results: list[CheckResult], path: Path, suite: str, properties: dict[str, str] | None = None,
                timestamp: str | None = None, seconds: float | None = None) -> None:
    """The JUnit file at ``path``, its folder made if missing (as ``run -o`` and ``ssp -o`` do)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, junit_xml(results, suite, properties, timestamp, seconds))
