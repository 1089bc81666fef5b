"""Each parameter's allowed values, declared once in its model's ``model.toml`` (``[ranges]``).

One table per model, read by everything that checks a start value without running the model: the
scenario loader and a campaign's overrides (every problem of a file in one pass, no dry run of any
slave), the modelDescription's ``min`` / ``max`` (both kinds: the native description is the
pythonfmu one's), and the C kind's checks at initialisation (``builder.native`` writes each rule
and its bounds into the generated ``model_vars.h``; ``fmus/native/core.c`` checks them). The
Python kind refuses the same values with its own code, held to this table on each bound, with the
same words, by ``tests/test_ranges.py``. Rules that tie parameters together (an Af that must be
Hurwitz, a delay within the operator's ring) are the FMU's own refusal alone.

A range is one of ``"> a"``, ``">= a"``, ``"< a"``, ``"<= a"`` or ``"a..b"`` (both ends
included), optionally followed by a unit for the message (``"1e-05..1 s"``), or, for a String
parameter, the list of its allowed values. Reals are always finite besides.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..errors import describe

_BOUND = re.compile(r"^\s*(>=|<=|>|<)\s*(\S+)\s*(.*)$")
_SPAN = re.compile(r"^\s*(\S+?)\.\.(\S+)\s*(.*)$")


@dataclass(frozen=True)
class Range:
    """Allowed values of one parameter: ``low`` / ``high`` (None: unbounded), each end open or not."""

    text: str
    low: float | None
    high: float | None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""
    choices: tuple[str, ...] = ()  # a String parameter's allowed values (then no bounds)

    def holds(self, value: float) -> bool:
        """Is ``value`` (finite) inside?"""
        if self.low is not None and not (value > self.low if self.low_open else value >= self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def problem(self, name: str, value, integer: bool = False) -> str | None:
        """'name = value: the rule' when ``value`` is outside (or not finite), else None."""
        if self.choices:
            return None if not isinstance(value, str) or value in self.choices else f"{name} = {value!r}: {self.rule()}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return None  # the type check names it
        if math.isfinite(value) and self.holds(value):
            return None
        return f"{name} = {describe(value)}: {self.rule(integer)}"

    def rule(self, integer: bool = False) -> str:
        """The rule as a message states it ('must be finite and > 0'): the Python check's words,
        and the C kind's (``builder.native`` writes it into the generated table)."""
        if self.choices:
            return f"allowed values are {', '.join(self.choices)}"
        if self.low is not None and self.high is not None:
            return (f"must be an integer {self.low:g}..{self.high:g}" if integer
                    else f"must be within {self.low:g}..{self.high:g}" + (f" {self.unit}" if self.unit else ""))
        bound = self.low if self.high is None else self.high
        return f"must be finite and {self.text.split()[0]} {bound:g}" + (f" ({self.unit})" if self.unit else "")


def parse(text: str | list) -> Range:
    """The range a ``[ranges]`` entry writes (a ValueError naming the forms, else)."""
    if isinstance(text, list) and text and all(isinstance(c, str) for c in text):
        return Range(", ".join(text), None, None, choices=tuple(text))
    try:
        if isinstance(text, str) and (match := _BOUND.match(text)):
            op, number, unit = match.groups()
            x = float(number)
            if op.startswith(">"):
                return Range(text, x, None, low_open=op == ">", unit=unit)
            return Range(text, None, x, high_open=op == "<", unit=unit)
        if isinstance(text, str) and (match := _SPAN.match(text)):
            low, high, unit = match.groups()
            if float(low) > float(high):
                raise ValueError
            return Range(text, float(low), float(high), unit=unit)
    except ValueError:
        pass
    raise ValueError(f"range {text!r}: use '> a', '>= a', '< a', '<= a' or 'a..b' (a unit may follow), "
                     "or a list of the allowed strings")


def description_bounds(r: Range) -> dict[str, str]:
    """The modelDescription's ``min`` / ``max`` attributes of a range: its closed ends (FMI's bounds
    are inclusive; an open end, such as m > 0, is the FMU's own refusal alone)."""
    out = {}
    if r.low is not None and not r.low_open:
        out["min"] = repr(r.low)
    if r.high is not None and not r.high_open:
        out["max"] = repr(r.high)
    return out
