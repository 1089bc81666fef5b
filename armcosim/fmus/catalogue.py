"""FMU start values checked before any run, from the models' own declarations.

Names, FMI types and causality come from the slave classes (the variables they register: the
modelDescription both kinds carry), and each parameter's range from its model's ``[ranges]``
table (``ranges.py``), all in one pass: no model runs to check a value. What ties parameters
together (an Af that must be Hurwitz, a law's own gain, a delay within the operator's ring) is the
FMU's own refusal at initialisation, which stops the run before its first step with the FMU's
message and leaves no log. Types are strict: a string is not a Boolean, 1.5 is not an Integer, NaN
is not a Real.
"""

from __future__ import annotations

import difflib
import importlib
import json
import math
from functools import cache

from ..errors import ArmcosimError, describe
from .registry import model as model_of
from .registry import models

# each model's slave: the class named as its folder, in the folder's slave.py
SLAVES = {m.name: (f"armcosim.fmus.{m.name}.slave", m.name) for m in models()}


def new_slave(model: str, name: str = "check"):
    """An instance of the model's slave class (the code the FMU bundles), outside any FMU."""
    module, cls = SLAVES[model]
    return getattr(importlib.import_module(module), cls)(instance_name=name)


@cache
def catalogue(model: str) -> dict[str, tuple[str, str]]:
    """Variable name -> (FMI type, causality) of a model."""
    return {v.name: (type(v).__name__.replace("UnitReal", "Real"), v.causality.name)
            for v in new_slave(model).vars.values()}


def value_problem(kind: str, value) -> str | None:
    """Why ``value`` cannot be a start value of an FMI variable of type ``kind``, or None."""
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"= {describe(value)} must be a number (a Real)"
        if not math.isfinite(value):
            return f"= {describe(value)} must be finite"
    elif kind == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            return f"= {describe(value)} must be an integer"
        if not -2**31 <= value < 2**31:
            return f"= {value} does not fit a 32-bit FMI Integer"
    elif kind == "Boolean":
        if not isinstance(value, bool):
            return f"= {describe(value)} must be true or false"
    elif kind == "String":
        if not isinstance(value, str):
            return f"= {describe(value)} must be a string"
    return None


def settable(causality: str) -> bool:
    return causality in ("parameter", "input")


def parameter_problems(model: str, values: dict, path: str) -> list[str]:
    """Everything wrong with ``values`` as start values of ``model``, each as 'path.name: why':
    unknown names, outputs, wrong types, and values outside the model's ``[ranges]``."""
    cat = catalogue(model)
    table = model_of(model).ranges
    out = []
    for name, value in values.items():
        where = f"{path}.{name}"
        if name not in cat:
            close = difflib.get_close_matches(str(name), list(cat), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            out.append(f"{where}: {model} has no variable {name!r}{hint}")
            continue
        kind, causality = cat[name]
        if not settable(causality):
            out.append(f"{where}: is an {causality}; only parameters and inputs take start values")
        elif problem := value_problem(kind, value):
            out.append(f"{where}: {problem}")
        elif name in table and (problem := table[name].problem(name, float(value) if kind == "Real" else value,
                                                                integer=kind == "Integer")):
            out.append(f"{path}: {problem}")
    return out


def parse_value(text: str):
    """A command-line value: JSON (3, 1.5, true, "x") where it parses, else the text as a string
    (so ``law=nac`` works); the FMU's variable type then decides whether it is acceptable."""
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        return text


def split_assignment(option: str, item: str, form: str) -> tuple[str, str]:
    """'fmu.name=value' -> ('fmu.name', 'value'), or one line naming the option and the form."""
    key, eq, value = item.partition("=")
    fmu, dot, name = key.partition(".")
    if not (eq and dot and fmu.strip() and name.strip() and "." not in name):
        raise ArmcosimError(f"{option} {item!r}: use {form}")
    return key, value


def override_problems(fmus: dict, overrides: dict, where: str) -> list[str]:
    """Problems of ``{"fmu.name": value}`` overrides on top of a scenario's FMU entries (names,
    types, and the FMU's range checks with the scenario's own parameters)."""
    per_fmu: dict[str, dict] = {}
    out = []
    for key, value in overrides.items():
        fmu, _, name = str(key).partition(".")
        if fmu not in fmus:
            out.append(f"{where} {key!r}: no FMU named {fmu!r} (FMUs: {', '.join(fmus)})")
        else:
            per_fmu.setdefault(fmu, {})[name] = value
    for fmu, values in per_fmu.items():
        entry = fmus[fmu]
        out += parameter_problems(entry.model, {**entry.parameters, **values}, f"{where} {fmu}")
    return out
