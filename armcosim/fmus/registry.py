"""The models, found from their folders: a model is a folder of ``armcosim/fmus/`` with a
``model.toml`` (its role, build order, whether it is sampled, has a C kind, may be named in a
scenario, and its standard run), its slave (``slave.py``, a class named as the folder), and, for a
C kind, ``native/model.c``. Every table of models elsewhere (the build list, the native and sampled
models, the slaves, the standard runs, the models a scenario may name) is made from these."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from ..errors import ArmcosimError
from . import ranges as value_ranges

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

HERE = Path(__file__).resolve().parent
KEYS = {"role": str, "order": int, "sampled": bool, "native": bool, "scenario": bool, "standard_run": dict}
OPTIONAL = {"ranges": dict}  # parameter -> its allowed values (``ranges.py``)


@dataclass(frozen=True)
class Model:
    """One model as its folder declares it."""

    name: str
    role: str
    order: int
    sampled: bool
    native: bool
    scenario: bool
    standard_inputs: dict  # input -> (value at 0, value at the end of the standard run)
    interval: float  # s: the standard run's communication step
    ranges: dict = field(default_factory=dict)  # parameter -> ranges.Range, from [ranges]


def _read(folder: Path) -> Model:
    where = folder / "model.toml"
    try:
        raw = tomllib.loads(where.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ArmcosimError(f"{where}: {exc}") from None
    problems = [f"{key}: missing" for key in KEYS if key not in raw]
    problems += [f"{key} = {raw[key]!r}: must be a {kind.__name__}" for key, kind in {**KEYS, **OPTIONAL}.items()
                 if key in raw and not isinstance(raw[key], kind)]
    problems += [f"{key}: unknown key (allowed: {', '.join([*KEYS, *OPTIONAL])})" for key in raw
                 if key not in KEYS and key not in OPTIONAL]
    ranges = {}
    for name, text in (raw.get("ranges") if isinstance(raw.get("ranges"), dict) else {}).items():
        try:
            ranges[name] = value_ranges.parse(text if isinstance(text, list) else str(text))
        except ValueError as exc:
            problems.append(f"ranges.{name}: {exc}")
    run = raw.get("standard_run", {}) if isinstance(raw.get("standard_run"), dict) else {}
    inputs = run.get("inputs", {})
    if not isinstance(inputs, dict) or not all(isinstance(v, list) and len(v) == 2 for v in inputs.values()):
        problems.append("standard_run.inputs: each input needs [value at 0, value at the end]")
    if not isinstance(run.get("interval"), float) or not 0 < run.get("interval", 0) <= 1:
        problems.append(f"standard_run.interval = {run.get('interval')!r}: must be a number of s in (0, 1]")
    if not (folder / "slave.py").is_file():
        problems.append("slave.py: missing (the model's pythonfmu slave)")
    if raw.get("native") is True and not (folder / "native" / "model.c").is_file():
        problems.append("native = true, but native/model.c is missing")
    if problems:
        raise ArmcosimError(f"{where}: " + "; ".join(problems))
    return Model(folder.name, raw["role"], raw["order"], raw["sampled"], raw["native"], raw["scenario"],
                 {k: (float(a), float(b)) for k, (a, b) in inputs.items()}, float(run["interval"]), ranges)


@cache
def models() -> tuple[Model, ...]:
    """Every model of the package, in build order."""
    found = [_read(folder) for folder in sorted(HERE.iterdir()) if (folder / "model.toml").is_file()]
    return tuple(sorted(found, key=lambda m: (m.order, m.name)))


def model(name: str) -> Model:
    """The model of that name (one line naming the models there are, else)."""
    for m in models():
        if m.name == name:
            return m
    raise ArmcosimError(f"no model {name!r} (models: {', '.join(m.name for m in models())})")
