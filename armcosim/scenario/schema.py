"""A small strict validator for scenario tables that collects every problem instead of stopping
at the first.

Why not pydantic: the rules that matter here cross tables (a connection names an FMU, a step must
divide the duration, FMU parameters follow the FMU's own checks), so most of them would be custom
validators anyway; the messages should read like the README (``fmus.plant.parametrs: unknown key;
did you mean 'parameters'?``), and the loader sits on the start-up path of every run, where
importing a schema library costs more than the whole check. Each reader takes a ``Problems`` and a
key path, returns the value (or the default) and records what is wrong; the caller reports all of
them at once.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field

from ..errors import ArmcosimError, describe

_MISSING = object()


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


@dataclass
class Problems:
    """Problems found in one file, each as 'key.path: what is wrong'."""

    where: str
    items: list[str] = field(default_factory=list)
    # a scenario carried by a log: nothing outside its text is consulted (no file it names, no FMU
    # catalogue), so that evaluating a log needs neither the files nor the co-simulation
    offline: bool = False
    # FMU names whose entry could not be read (a model-name typo): that problem is reported once,
    # and references to 'name.variable' are not reported again as unknown names
    unresolved: set = field(default_factory=set)

    def add(self, path: str, message: str) -> None:
        """One problem; a control character in a key or value (a newline in a key name) is written
        as its escape, so that every problem, and the error they make, stays on one line."""
        text = f"{path}: {message}" if path else message
        self.items.append(_CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", text))

    def raise_if_any(self) -> None:
        """Raise every recorded problem at once, in one ArmcosimError naming the file."""
        if not self.items:
            return
        prefix = f"{self.where}: " if self.where else ""
        if len(self.items) == 1:
            raise ArmcosimError(prefix + self.items[0])
        raise ArmcosimError(f"{prefix}{len(self.items)} problems: " + "; ".join(self.items))


def join(path: str, key: str | int) -> str:
    """A key path for messages: ``a.b`` or ``a[3]``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def keys(p: Problems, table: dict, allowed: Iterable[str], path: str) -> None:
    """Record every key of ``table`` not in ``allowed``, with the closest allowed one."""
    allowed = list(allowed)
    for key in table:
        if key in allowed:
            continue
        close = difflib.get_close_matches(str(key), allowed, n=1)
        hint = f"did you mean '{close[0]}'?" if close else f"allowed: {', '.join(sorted(allowed))}"
        p.add(join(path, key), f"unknown key; {hint}")


def table(p: Problems, parent: dict, key: str, path: str, required: bool = False) -> dict:
    """A sub-table; {} when missing (or wrong, after recording it)."""
    if key not in parent:
        if required:
            p.add(join(path, key), "missing (a table)")
        return {}
    value = parent[key]
    if not isinstance(value, dict):
        p.add(join(path, key), f"= {describe(value)} must be a table")
        return {}
    return value


def array(p: Problems, parent: dict, key: str, path: str, of: type | None = None, required: bool = False) -> list:
    """An array (of tables when ``of`` is dict); [] when missing or wrong."""
    if key not in parent:
        if required:
            p.add(join(path, key), "missing (an array)")
        return []
    value = parent[key]
    if not isinstance(value, list):
        p.add(join(path, key), f"= {describe(value)} must be an array")
        return []
    if of is dict:
        ok = []
        for i, item in enumerate(value):
            if isinstance(item, dict):
                ok.append(item)
            else:
                p.add(join(join(path, key), i), f"= {describe(item)} must be a table")
        return ok
    return value


def is_number(value) -> bool:
    """A TOML number (int or float, not a Boolean)?"""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def number_problem(value, gt: float | None = None, ge: float | None = None, le: float | None = None,
                   lt: float | None = None) -> str | None:
    """Why ``value`` is not a finite number in the range, or None."""
    if not is_number(value):
        return f"= {describe(value)} must be a number"
    if not math.isfinite(value):
        return f"= {describe(value)} must be finite"
    bounds = []
    if gt is not None:
        bounds.append(f"> {gt:g}")
    if ge is not None:
        bounds.append(f">= {ge:g}")
    if lt is not None:
        bounds.append(f"< {lt:g}")
    if le is not None:
        bounds.append(f"<= {le:g}")
    if ((gt is not None and not value > gt) or (ge is not None and not value >= ge)
            or (lt is not None and not value < lt) or (le is not None and not value <= le)):
        return f"= {describe(value)} must be {' and '.join(bounds)}"
    return None


def number(p: Problems, parent: dict, key: str, path: str, default=_MISSING, **bounds) -> float:
    """A finite number (not a boolean, not a string) within ``bounds`` (gt, ge, lt, le)."""
    if key not in parent:
        if default is _MISSING:
            p.add(join(path, key), "missing (a number)")
            return math.nan
        return default
    problem = number_problem(parent[key], **bounds)
    if problem:
        p.add(join(path, key), problem)
        return math.nan if default is _MISSING or default is None else default
    return float(parent[key])


def integer(p: Problems, parent: dict, key: str, path: str, default=_MISSING, ge: int | None = None,
            le: int | None = None) -> int:
    """An integer (1.5, 2.0 and true are not) within [ge, le]."""
    if key not in parent:
        if default is _MISSING:
            p.add(join(path, key), "missing (an integer)")
            return 0
        return default
    value = parent[key]
    if not isinstance(value, int) or isinstance(value, bool):
        p.add(join(path, key), f"= {describe(value)} must be an integer")
        return 0 if default is _MISSING or default is None else default
    if (ge is not None and value < ge) or (le is not None and value > le):
        span = f"{ge}..{le}" if ge is not None and le is not None else (f">= {ge}" if ge is not None else f"<= {le}")
        p.add(join(path, key), f"= {value} must be {span}")
        return 0 if default is _MISSING or default is None else default
    return value


def boolean(p: Problems, parent: dict, key: str, path: str, default: bool) -> bool:
    """true or false only: "no", "false", 0 are refused (they would all read as true or be guessed)."""
    if key not in parent:
        return default
    value = parent[key]
    if not isinstance(value, bool):
        p.add(join(path, key), f"= {describe(value)} must be true or false")
        return default
    return value


def string(p: Problems, parent: dict, key: str, path: str, default=_MISSING,
           choices: Iterable[str] | None = None) -> str:
    """A string value at ``key`` (or the default), one of ``choices`` when given; a wrong one recorded with a did-
    you-mean."""
    if key not in parent:
        if default is _MISSING:
            p.add(join(path, key), "missing (a string)")
            return ""
        return default
    value = parent[key]
    if not isinstance(value, str):
        p.add(join(path, key), f"= {describe(value)} must be a string")
        return "" if default is _MISSING or default is None else default
    if choices is not None and value not in choices:
        choices = list(choices)
        close = difflib.get_close_matches(value, choices, n=1)
        hint = f"did you mean {close[0]!r}? (allowed: {', '.join(choices)})" if close else \
            f"allowed: {', '.join(choices)}"
        p.add(join(path, key), f"= {value!r}; {hint}")
        return "" if default is _MISSING or default is None else default
    return value
