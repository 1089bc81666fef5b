"""Injected signals: human torque, disturbances and noise, all reproducible from a seed.

A signal is a sum of terms. Terms that depend on time alone are tabulated for the whole run before
it starts (``table``), so the master's inner loop only indexes arrays; terms that depend on the
plant's state (``sin_of``: 30 sin θ) are evaluated each step from the named output. Every term also
gives its time derivative, which the master passes on as a first-order hold (``rate_to``).
"""

from __future__ import annotations

import csv
import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ArmcosimError
from . import schema
from .schema import Problems

TIME_KINDS = ("constant", "sine", "chirp", "multisine", "step", "pulse", "csv", "white")
STATE_KINDS = ("sin_of", "gain_of")


@dataclass
class Term:
    """One term of an injected signal: its kind (step, sine, multisine, csv, white, sin_of, ...) and its keys."""
    kind: str
    spec: dict

    @property
    def depends_on(self) -> str | None:
        """The output a state term reads ('plant.theta'), None for a term of time."""
        return self.spec.get("of") if self.kind in STATE_KINDS else None


# keys each kind takes besides 'kind', 'start' and 'stop'
TERM_KEYS = {
    "constant": ("value",),
    "sine": ("amplitude", "frequency", "phase", "offset"),
    "chirp": ("amplitude", "f0", "f1", "duration"),
    "multisine": ("amplitude", "frequencies", "phases"),
    "step": ("amplitude",),
    "pulse": ("amplitude", "period", "width"),
    "csv": ("file",),
    "white": ("psd",),
    "sin_of": ("amplitude", "of"),
    "gain_of": ("amplitude", "of"),
}


def parse_terms(raw, where: str, base_dir: Path | None = None, problems: Problems | None = None) -> list[Term]:
    """Signal terms of one input, every key checked; problems go to ``problems`` (or raise at once)."""
    p = problems if problems is not None else Problems("")
    items = raw if isinstance(raw, list) else [raw]
    terms = []
    for i, item in enumerate(items):
        w = schema.join(where, i) if isinstance(raw, list) else where
        if not isinstance(item, dict) or "kind" not in item:
            p.add(w, f"each signal term needs a 'kind' ({', '.join(TIME_KINDS + STATE_KINDS)})")
            continue
        kind = item["kind"]
        if not isinstance(kind, str) or kind not in TERM_KEYS:
            p.add(schema.join(w, "kind"), f"= {schema.describe(kind)}; allowed: {', '.join(TERM_KEYS)}")
            continue
        schema.keys(p, item, ("kind", "start", "stop", *TERM_KEYS[kind]), w)
        spec = dict(item)
        start = schema.number(p, item, "start", w, 0.0, ge=0.0)
        if "stop" in item:
            schema.number(p, item, "stop", w, None, gt=start if math.isfinite(start) else None)
        if kind in ("sine", "chirp", "multisine", "step", "pulse", "sin_of", "gain_of"):
            schema.number(p, item, "amplitude", w)
        if kind == "constant":
            schema.number(p, item, "value", w)
        elif kind == "sine":
            schema.number(p, item, "frequency", w, gt=0.0)
            schema.number(p, item, "phase", w, 0.0)
            schema.number(p, item, "offset", w, 0.0)
        elif kind == "chirp":
            schema.number(p, item, "f0", w, gt=0.0)
            schema.number(p, item, "f1", w, gt=0.0)
            schema.number(p, item, "duration", w, None, gt=0.0)
        elif kind == "multisine":
            _check_multisine(p, item, w)
        elif kind == "pulse":
            period = schema.number(p, item, "period", w, gt=0.0)
            width = schema.number(p, item, "width", w, gt=0.0)
            if math.isfinite(period) and math.isfinite(width) and width > period:
                p.add(schema.join(w, "width"), f"= {width:g} must not exceed 'period' ({period:g})")
        elif kind == "white":
            schema.number(p, item, "psd", w, ge=0.0)
        elif kind == "csv":
            _check_csv(p, item, w, base_dir, spec)
        elif kind in STATE_KINDS:
            of = schema.string(p, item, "of", w)
            if of and of.count(".") != 1:
                p.add(schema.join(w, "of"), f"= {of!r} must name an output as 'fmu.variable'")
        terms.append(Term(kind, spec))
    if problems is None:
        p.raise_if_any()
    return terms


def _check_multisine(p: Problems, item: dict, w: str) -> None:
    """A multisine's frequencies (a non-empty array of positive numbers) and its phases (as many)."""
    freqs = schema.array(p, item, "frequencies", w, required=True)
    if "frequencies" in item and not freqs:
        p.add(schema.join(w, "frequencies"), "must be a non-empty array of frequencies (Hz)")
    for j, f in enumerate(freqs):
        if problem := schema.number_problem(f, gt=0.0):
            p.add(f"{schema.join(w, 'frequencies')}[{j}]", problem)
    if "phases" in item:
        phases = schema.array(p, item, "phases", w)
        if isinstance(item["phases"], list) and len(phases) != len(freqs):
            p.add(schema.join(w, "phases"), f"has {len(phases)} entries; 'frequencies' has {len(freqs)}")
        for j, ph in enumerate(phases):
            if problem := schema.number_problem(ph):
                p.add(f"{schema.join(w, 'phases')}[{j}]", problem)


def _check_csv(p: Problems, item: dict, w: str, base_dir: Path | None, spec: dict) -> None:
    """A csv term's file, found beside the scenario and readable as a table; its path goes into
    ``spec`` (not opened when the scenario is rebuilt offline from a log)."""
    name = schema.string(p, item, "file", w)
    if not name or p.offline:
        return
    path = Path(name)
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    if not path.is_file():
        p.add(schema.join(w, "file"), f"csv file {str(path)!r} not found")
        return
    try:
        _load_csv(str(path))
        spec["file"] = str(path)
    except ArmcosimError as exc:
        p.add(schema.join(w, "file"), str(exc))


def _load_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    """A 'time, value' table; header and '#' comment rows are skipped."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except UnicodeDecodeError as exc:
        raise ArmcosimError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    numeric = [r for r in rows if _is_number(r[0])]
    short = [i for i, r in enumerate(numeric) if len(r) < 2]
    if short:
        raise ArmcosimError(f"{path}: rows must be 'time, value' (row {short[0] + 1} has one column)")
    try:
        data = np.array([[float(x) for x in r[:2]] for r in numeric], dtype=float).reshape(-1, 2)
    except ValueError:
        raise ArmcosimError(f"{path}: rows must be 'time, value' numbers") from None
    if data.shape[0] < 2 or np.any(np.diff(data[:, 0]) <= 0):
        raise ArmcosimError(f"{path}: needs at least two rows with strictly increasing time")
    if not np.all(np.isfinite(data)):
        raise ArmcosimError(f"{path}: times and values must be finite numbers")
    return data[:, 0], data[:, 1]


@functools.lru_cache(maxsize=32)
def _cached_csv(path: str, mtime_ns: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """A csv signal read once while it is unchanged (a run tabulates it block by block)."""
    return _load_csv(path)


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def table(terms: list[Term], t: np.ndarray, rng, step: float,
          t_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Values and time derivatives of the time-only terms at the sample times t.

    ``rng`` draws the white noise: one generator for every white term, or a dict that gives each
    white term (by its index) its own, placed where the term's samples start (a run's block).
    ``t_end`` is the run's last sample time (a chirp's default duration ends there; t's last
    sample by default)."""
    t_end = (float(t[-1]) if t.size else 1.0) if t_end is None else t_end
    value = np.zeros_like(t)
    rate = np.zeros_like(t)
    for index, term in enumerate(terms):
        s = term.spec
        t0 = float(s.get("start", 0.0))
        on = (t >= t0) & (t < float(s.get("stop", math.inf)))
        tt = t - t0
        if term.kind == "constant":
            v, r = np.full_like(t, s["value"]), np.zeros_like(t)
        elif term.kind == "sine":
            a, w, ph = s["amplitude"], 2 * math.pi * s["frequency"], float(s.get("phase", 0.0))
            v, r = a * np.sin(w * tt + ph) + float(s.get("offset", 0.0)), a * w * np.cos(w * tt + ph)
        elif term.kind == "chirp":
            a, f0, f1 = s["amplitude"], s["f0"], s["f1"]
            dur = float(s.get("duration", t_end - t0))
            beta = (f1 - f0) / max(dur, 1e-12)
            ttc = np.clip(tt, 0, dur)
            phase = 2 * math.pi * (f0 * ttc + 0.5 * beta * ttc**2)
            v, r = a * np.sin(phase), a * np.cos(phase) * 2 * math.pi * (f0 + beta * ttc)
        elif term.kind == "multisine":
            freqs = np.asarray(s["frequencies"], dtype=float)
            idx = np.arange(freqs.size)
            phases = np.asarray(s.get("phases", -math.pi * idx * (idx + 1) / freqs.size))  # Schroeder phases
            a = s["amplitude"] / math.sqrt(freqs.size)
            args = 2 * math.pi * freqs[None, :] * tt[:, None] + phases[None, :]
            v = a * np.sin(args).sum(axis=1)
            r = a * (2 * math.pi * freqs[None, :] * np.cos(args)).sum(axis=1)
        elif term.kind == "step":
            v, r = np.full_like(t, s["amplitude"]), np.zeros_like(t)
        elif term.kind == "pulse":
            # a sample on a period's start belongs to the pulse: t = k h is not exact in binary, so
            # the phase is taken a millionth of a step late (else mod(1.2, 0.6) = 0.5999… drops it)
            v = np.where(np.mod(tt + 1e-6 * step, s["period"]) < s["width"], s["amplitude"], 0.0)
            r = np.zeros_like(t)
        elif term.kind == "csv":
            stat = os.stat(s["file"])
            ts, vs = _cached_csv(s["file"], stat.st_mtime_ns, stat.st_size)
            v = np.interp(tt, ts, vs)
            # the slope of the segment each sample falls in (piecewise linear signal)
            seg = np.clip(np.searchsorted(ts, tt, side="right") - 1, 0, ts.size - 2)
            r = np.where((tt >= ts[0]) & (tt < ts[-1]), (np.diff(vs) / np.diff(ts))[seg], 0.0)
        elif term.kind == "white":
            # white noise of two-sided PSD S sampled every step: per-sample variance S / step
            gen = rng[index] if isinstance(rng, dict) else rng
            v = gen.standard_normal(t.size) * math.sqrt(s["psd"] / step)
            r = np.zeros_like(t)
        else:
            continue
        value += np.where(on, v, 0.0)
        rate += np.where(on, r, 0.0)
    return value, rate


@dataclass(frozen=True)
class StateTerm:
    """A term that reads a plant output each step: amplitude · sin(x) or amplitude · x."""

    amplitude: float
    sine: bool
    start: float
    stop: float
    source: str

    def value(self, x: float, t: float) -> float:
        """The term at t for the state x: amplitude · sin x or amplitude · x within its span, else 0."""
        if not self.start <= t < self.stop:
            return 0.0
        return self.amplitude * (math.sin(x) if self.sine else x)


def state_terms(terms: list[Term]) -> list[StateTerm]:
    """The state-dependent terms of a signal, ready for the loop."""
    return [StateTerm(float(t.spec["amplitude"]), t.kind == "sin_of", float(t.spec.get("start", 0.0)),
                      float(t.spec.get("stop", math.inf)), t.spec["of"]) for t in terms if t.kind in STATE_KINDS]
