"""Scenario files (TOML): FMUs, connections, injected signals, events, phases and checks.

Everything is validated when the file is loaded, and an error names the file and the key, so a
malformed scenario never starts a run. See ``scenarios/fig10.toml`` for the annotated format.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from ..errors import ArmcosimError
from .signals import Term, parse_terms

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MODELS = ("ArmController", "ArmPlant", "ArmPlant2Dof")
ALGORITHMS = ("gauss-seidel", "jacobi")


@dataclass
class FmuEntry:
    name: str
    model: str
    parameters: dict
    design: dict | None  # for controllers: how to obtain the gains


@dataclass
class Connection:
    source: str  # "fmu.variable"
    target: str
    noise_psd: float = 0.0
    gain: float = 1.0


@dataclass
class Injection:
    name: str
    target: str
    rate_target: str | None
    terms: list[Term]
    enabled: bool = True
    operator: dict | None = None  # human-operator model (see human.py)


@dataclass
class Event:
    time: float
    set: dict
    enable: list[str] = field(default_factory=list)
    disable: list[str] = field(default_factory=list)


@dataclass
class Scenario:
    name: str
    description: str
    path: Path
    duration: float
    step: float
    seed: int
    algorithm: str
    order: list[str]
    fmus: dict[str, FmuEntry]
    connections: list[Connection]
    injections: list[Injection]
    events: list[Event]
    phases: list[dict]
    checks: dict
    report: dict
    text: str

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.step))


def builtin_scenarios() -> list[str]:
    folder = resources.files("armcosim.orchestration") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str) -> Path:
    """A path, or the name of a built-in scenario (``fig10``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    folder = resources.files("armcosim.orchestration") / "scenarios"
    candidate = folder / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if candidate.is_file():
        return Path(str(candidate))
    raise ArmcosimError(f"scenario {name_or_path!r} not found (built-in: {', '.join(builtin_scenarios())})")


def _need(table: dict, key: str, kind, where: str):
    if key not in table:
        raise ArmcosimError(f"{where}: missing key '{key}'")
    v = table[key]
    if kind is float:
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ArmcosimError(f"{where}: '{key}' = {v!r} must be a finite number")
        return float(v)
    if not isinstance(v, kind):
        raise ArmcosimError(f"{where}: '{key}' must be of type {kind.__name__}")
    return v


def _ref(value, fmus: dict, where: str) -> str:
    if not isinstance(value, str) or value.count(".") != 1 or value.split(".")[0] not in fmus:
        raise ArmcosimError(f"{where}: {value!r} must be 'fmu.variable' with fmu one of {', '.join(fmus)}")
    return value


def load(name_or_path: str | Path) -> Scenario:
    path = resolve(str(name_or_path))
    text = path.read_text(encoding="utf-8")
    where0 = str(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ArmcosimError(f"{where0}: not valid TOML: {exc}") from None
    known = {"name", "description", "duration", "step", "seed", "algorithm", "order", "fmus", "connections",
             "inputs", "events", "phases", "checks", "report"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ArmcosimError(f"{where0}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(known))}")
    duration = _need(raw, "duration", float, where0)
    step = float(raw.get("step", 1e-3))
    if not (duration > 0 and 0 < step <= duration):
        raise ArmcosimError(f"{where0}: need duration > 0 and 0 < step <= duration (got {duration}, {step})")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or seed < 0:
        raise ArmcosimError(f"{where0}: 'seed' must be an integer >= 0")
    algorithm = raw.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise ArmcosimError(f"{where0}: algorithm = {algorithm!r}; allowed: {', '.join(ALGORITHMS)}")
    fmus: dict[str, FmuEntry] = {}
    for name, entry in _need(raw, "fmus", dict, where0).items():
        w = f"{where0}: fmus.{name}"
        model = _need(entry, "model", str, w)
        if model not in MODELS:
            raise ArmcosimError(f"{w}: model = {model!r}; allowed: {', '.join(MODELS)}")
        params = entry.get("parameters", {})
        if not isinstance(params, dict):
            raise ArmcosimError(f"{w}.parameters must be a table")
        design = entry.get("design")
        if design is not None and model != "ArmController":
            raise ArmcosimError(f"{w}: 'design' applies to ArmController only")
        if isinstance(design, str):
            design = {"file": design}
        fmus[name] = FmuEntry(name, model, dict(params), design)
    order = raw.get("order", [n for n, f in fmus.items() if f.model == "ArmController"]
                    + [n for n, f in fmus.items() if f.model != "ArmController"])
    if sorted(order) != sorted(fmus):
        raise ArmcosimError(f"{where0}: 'order' must list every FMU once ({', '.join(fmus)})")
    connections = []
    for i, c in enumerate(raw.get("connections", [])):
        w = f"{where0}: connections[{i}]"
        conn = Connection(_ref(c.get("from"), fmus, f"{w}.from"), _ref(c.get("to"), fmus, f"{w}.to"),
                          float(c.get("noise_psd", 0.0)), float(c.get("gain", 1.0)))
        if conn.noise_psd < 0:
            raise ArmcosimError(f"{w}: noise_psd must be >= 0")
        connections.append(conn)
    injections = []
    for i, inj in enumerate(raw.get("inputs", [])):
        w = f"{where0}: inputs[{i}]"
        name = _need(inj, "name", str, w)
        operator = inj.get("operator")
        if operator is None and "signal" not in inj:
            raise ArmcosimError(f"{w}: needs 'signal' (or 'operator')")
        terms = parse_terms(inj.get("signal", []), f"{w}.signal", path.parent)
        for t in terms:
            if t.depends_on:
                _ref(t.depends_on, fmus, f"{w}.signal.of")
        rate = inj.get("rate_to")
        injections.append(Injection(name, _ref(inj.get("to"), fmus, f"{w}.to"),
                                    _ref(rate, fmus, f"{w}.rate_to") if rate else None, terms,
                                    bool(inj.get("enabled", True)), operator))
    names = {inj.name for inj in injections}
    if len(names) != len(injections):
        raise ArmcosimError(f"{where0}: input names must be unique")
    if operator_inputs := [inj for inj in injections if inj.operator is not None]:
        from .human import validate_operator

        for inj in operator_inputs:
            validate_operator(inj.operator, fmus, f"{where0}: inputs.{inj.name}.operator")
    events = []
    for i, ev in enumerate(raw.get("events", [])):
        w = f"{where0}: events[{i}]"
        t = _need(ev, "time", float, w)
        if not 0 <= t <= duration:
            raise ArmcosimError(f"{w}: time = {t} must be within [0, duration]")
        sets = ev.get("set", {})
        for key in sets:
            _ref(key, fmus, f"{w}.set")
        for key in ("enable", "disable"):
            for n in ev.get(key, []):
                if n not in names:
                    raise ArmcosimError(f"{w}.{key}: {n!r} is not an input name ({', '.join(sorted(names))})")
        events.append(Event(t, dict(sets), list(ev.get("enable", [])), list(ev.get("disable", []))))
    events.sort(key=lambda e: e.time)
    phases = raw.get("phases", [{"name": "run", "start": 0.0}])
    for i, ph in enumerate(phases):
        _need(ph, "start", float, f"{where0}: phases[{i}]")
        ph.setdefault("name", f"phase {i + 1}")
    return Scenario(
        name=str(raw.get("name", path.stem)), description=str(raw.get("description", "")), path=path,
        duration=duration, step=step, seed=seed, algorithm=algorithm, order=list(order), fmus=fmus,
        connections=connections, injections=injections, events=events, phases=phases,
        checks=dict(raw.get("checks", {})), report=dict(raw.get("report", {})), text=text,
    )
