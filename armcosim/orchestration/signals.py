"""Injected signals: human torque, disturbances and noise, all reproducible from a seed.

A signal is a sum of terms. Terms that depend on time alone are tabulated for the whole run before
it starts (``table``), so the master's inner loop only indexes arrays; terms that depend on the
plant's state (``sin_of``: 30 sin θ) are evaluated each step from the named output. Every term also
gives its time derivative, which the master passes on as a first-order hold (``rate_to``).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ArmcosimError

TIME_KINDS = ("constant", "sine", "chirp", "multisine", "step", "pulse", "csv", "white")
STATE_KINDS = ("sin_of", "gain_of")


@dataclass
class Term:
    kind: str
    spec: dict

    @property
    def depends_on(self) -> str | None:
        return self.spec.get("of") if self.kind in STATE_KINDS else None


def _num(spec: dict, key: str, where: str, default=None, positive: bool = False) -> float:
    if key not in spec:
        if default is None:
            raise ArmcosimError(f"{where}: missing key '{key}'")
        return float(default)
    v = spec[key]
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ArmcosimError(f"{where}: '{key}' = {v!r} must be a finite number")
    if positive and v <= 0:
        raise ArmcosimError(f"{where}: '{key}' = {v!r} must be > 0")
    return float(v)


def parse_terms(raw, where: str, base_dir: Path | None = None) -> list[Term]:
    items = raw if isinstance(raw, list) else [raw]
    terms = []
    for i, item in enumerate(items):
        w = f"{where}[{i}]" if isinstance(raw, list) else where
        if not isinstance(item, dict) or "kind" not in item:
            raise ArmcosimError(f"{w}: each signal term needs a 'kind' ({', '.join(TIME_KINDS + STATE_KINDS)})")
        kind = item["kind"]
        if kind not in TIME_KINDS + STATE_KINDS:
            raise ArmcosimError(f"{w}: kind = {kind!r}; allowed: {', '.join(TIME_KINDS + STATE_KINDS)}")
        spec = dict(item)
        # validate eagerly so that a bad scenario fails before any run
        if kind == "sine":
            _num(spec, "amplitude", w), _num(spec, "frequency", w, positive=True)
        elif kind == "chirp":
            _num(spec, "amplitude", w), _num(spec, "f0", w, positive=True), _num(spec, "f1", w, positive=True)
        elif kind == "multisine":
            if not isinstance(spec.get("frequencies"), list) or not spec["frequencies"]:
                raise ArmcosimError(f"{w}: 'frequencies' must be a non-empty list of Hz")
            _num(spec, "amplitude", w)
        elif kind == "step":
            _num(spec, "amplitude", w)
        elif kind == "pulse":
            _num(spec, "amplitude", w), _num(spec, "period", w, positive=True), _num(spec, "width", w, positive=True)
            if spec["width"] > spec["period"]:
                raise ArmcosimError(f"{w}: 'width' must not exceed 'period'")
        elif kind == "white":
            if _num(spec, "psd", w) < 0:
                raise ArmcosimError(f"{w}: 'psd' must be >= 0")
        elif kind == "constant":
            _num(spec, "value", w)
        elif kind == "csv":
            path = Path(spec.get("file", ""))
            if base_dir is not None and not path.is_absolute():
                path = base_dir / path
            if not path.is_file():
                raise ArmcosimError(f"{w}: csv file {str(path)!r} not found")
            spec["file"] = str(path)
        elif kind in STATE_KINDS:
            _num(spec, "amplitude", w)
            if not isinstance(spec.get("of"), str) or "." not in spec["of"]:
                raise ArmcosimError(f"{w}: 'of' must name an output as 'fmu.variable'")
        terms.append(Term(kind, spec))
    return terms


def _load_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    try:
        data = np.array([[float(x) for x in r[:2]] for r in rows if _is_number(r[0])])
    except ValueError:
        raise ArmcosimError(f"{path}: rows must be 'time, value' numbers") from None
    if data.ndim != 2 or data.shape[0] < 2 or np.any(np.diff(data[:, 0]) <= 0):
        raise ArmcosimError(f"{path}: needs at least two rows with strictly increasing time")
    return data[:, 0], data[:, 1]


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def table(terms: list[Term], t: np.ndarray, rng: np.random.Generator, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Values and time derivatives of the time-only terms at the sample times t."""
    value = np.zeros_like(t)
    rate = np.zeros_like(t)
    for term in terms:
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
            dur = float(s.get("duration", t[-1] - t0 if t.size else 1.0))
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
            ts, vs = _load_csv(s["file"])
            v = np.interp(tt, ts, vs)
            # the slope of the segment each sample falls in (piecewise linear signal)
            seg = np.clip(np.searchsorted(ts, tt, side="right") - 1, 0, ts.size - 2)
            r = np.where((tt >= ts[0]) & (tt < ts[-1]), (np.diff(vs) / np.diff(ts))[seg], 0.0)
        elif term.kind == "white":
            # white noise of two-sided PSD S sampled every step: per-sample variance S / step
            v = rng.standard_normal(t.size) * math.sqrt(s["psd"] / step)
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
        if not self.start <= t < self.stop:
            return 0.0
        return self.amplitude * (math.sin(x) if self.sine else x)


def state_terms(terms: list[Term]) -> list[StateTerm]:
    return [StateTerm(float(t.spec["amplitude"]), t.kind == "sin_of", float(t.spec.get("start", 0.0)),
                      float(t.spec.get("stop", math.inf)), t.spec["of"]) for t in terms if t.kind in STATE_KINDS]
