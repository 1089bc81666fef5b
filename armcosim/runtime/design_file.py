"""The design JSON written by ``armcosim design`` (or by a run that synthesised its gains), read the
one way everything reads it: the controller FMU's ``design_file``, the master's start values and
the discretisation of the design library.

The gains live once, in the ``gains`` table: K1 (1×2), L (2×1), K2 (1×2), K3, Af (nf×nf),
Bf (nf×1), Cf (1×nf), as nested lists; ``plant`` and ``desired`` hold m, b, k and md, bd, kd.
"""

from __future__ import annotations

import json
import os

GAIN_NAMES = ("K1", "L", "K2", "K3", "Af", "Bf", "Cf")
MODEL_NAMES = ("m", "b", "k", "md", "bd", "kd")
MAX_FILE = 16 * 1024 * 1024  # bytes: a design file is a few kB
MAX_DEPTH = 64  # containers nested deeper are refused (the native reader's limit too)


def read(path: str | os.PathLike) -> dict:
    """A design file as both kinds of the controller FMU read it: strict JSON (RFC 8259) in UTF-8,
    no NaN or Infinity, at most 64 levels deep and 16 MiB; ValueError says what is wrong."""
    with open(path, "rb") as fh:
        raw = fh.read(MAX_FILE + 1)
    if len(raw) > MAX_FILE:
        raise ValueError(f"design_file '{path}' cannot be read (larger than 16 MiB or unreadable)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"design_file '{path}' is not UTF-8 text") from None

    def no_constant(name):
        raise ValueError(name)

    try:
        design = json.loads(text, parse_constant=no_constant)
    except (ValueError, RecursionError):
        raise ValueError(f"design_file '{path}' is not valid JSON") from None
    if not _shallow(design, 0):
        raise ValueError(f"design_file '{path}' is not valid JSON (nested more than {MAX_DEPTH} levels)")
    return design


def _shallow(value, depth: int) -> bool:
    """Containers at most MAX_DEPTH deep, as the native reader counts them (a value at depth d)."""
    if depth > MAX_DEPTH:
        return False
    children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
    return all(_shallow(child, depth + 1) for child in children)


def _number(value, what: str) -> float:
    """A JSON number (a Boolean or a string is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"design file: {what} must be a number")
    return float(value)


def _flat(value, what: str = "a gain") -> list[float]:
    """A number or a nested list of numbers, flattened row by row."""
    if isinstance(value, (list, tuple)):
        return [x for item in value for x in _flat(item, what)]
    return [_number(value, what)]


def gains(design: dict) -> dict:
    """The ``gains`` table, checked for its keys (a missing one is named, never guessed)."""
    table = design.get("gains") if isinstance(design, dict) else None
    if not isinstance(table, dict):
        raise ValueError("design file: no 'gains' table (write it with 'armcosim design')")
    missing = [name for name in GAIN_NAMES if name not in table]
    if missing:
        raise ValueError(f"design file: gains {', '.join(missing)} missing")
    return table


def law_parameters(design: dict) -> dict:
    """The control laws' parameters (lists, as ``make_law`` takes them) from a design."""
    g = gains(design)
    if not isinstance(g["Af"], list) or any(not isinstance(row, list) for row in g["Af"]):
        raise ValueError("design file: gains Af must be a list of rows of numbers")
    af = [[_number(x, "gains Af") for x in row] for row in g["Af"]]
    nf = len(af)
    bf, cf = _flat(g["Bf"], "gains Bf"), _flat(g["Cf"], "gains Cf")
    if any(len(row) != nf for row in af) or len(bf) != nf or len(cf) != nf:
        raise ValueError(f"design file: Af must be nf x nf, Bf nf x 1, Cf 1 x nf (nf = {nf})")
    model = {}
    for table in ("plant", "desired"):  # a key in both: desired wins
        entries = design.get(table, {})
        if not isinstance(entries, dict):
            raise ValueError(f"design file: {table} must be a table of numbers")
        model.update({key: _number(entries[key], f"{table}.{key}") for key in MODEL_NAMES if key in entries})
    return {**model, "K1": _flat(g["K1"], "gains K1"), "L": _flat(g["L"], "gains L"),
            "K2": _flat(g["K2"], "gains K2"), "K3": _number(g["K3"], "gains K3 (one number)"),
            "Af": af, "Bf": [[x] for x in bf], "Cf": [cf]}


def fmu_parameters(design: dict) -> dict:
    """The controller FMU's scalar parameters (``K1[1]``, ``Af[2,3]``, ``nf``, ...) from a design."""
    law = law_parameters(design)
    nf = len(law["Af"])
    out = {"K3": law["K3"], "nf": nf}
    for name in ("K1", "L", "K2"):
        out.update({f"{name}[{i + 1}]": v for i, v in enumerate(law[name])})
    for i in range(nf):
        out[f"Bf[{i + 1}]"] = law["Bf"][i][0]
        out[f"Cf[{i + 1}]"] = law["Cf"][0][i]
        out.update({f"Af[{i + 1},{j + 1}]": law["Af"][i][j] for j in range(nf)})
    out.update({key: law[key] for key in MODEL_NAMES if key in law})
    return out
