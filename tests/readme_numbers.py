"""README numbers as test oracles: a number is read from the README by a pattern and a computed
value must round to it at the precision the README prints. A README edit that no longer matches
the code, or code that no longer produces the README's figure, fails the test."""

from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
NUMBER = r"([−-]?\d+(?:\.\d+)?(?:e[−-]?\d+)?)"


def readme_text(pattern: str) -> list[str]:
    """The groups of the README's one match of ``pattern`` (``{n}`` stands for a number)."""
    regex = pattern.replace("{n}", NUMBER)
    matches = re.findall(regex, README)
    assert len(matches) == 1, f"README has {len(matches)} matches of {regex!r}"
    found = matches[0]
    return list(found) if isinstance(found, tuple) else [found]


def as_decimal(text: str) -> Decimal:
    return Decimal(text.replace("−", "-"))


def half_unit(text: str) -> Decimal:
    """Half a unit of the last printed digit: 0.0483 -> 0.00005, 7.6e−5 -> 0.05e−5."""
    d = as_decimal(text)
    return Decimal(5) * Decimal(10) ** (d.as_tuple().exponent - 1)


def assert_readme(value: float, text: str, what: str) -> None:
    """``value`` prints as the README's ``text`` (within half a unit of its last digit)."""
    expected, tol = as_decimal(text), half_unit(text)
    assert abs(Decimal(repr(float(value))) - expected) <= tol, f"{what}: computed {value!r}, README says {text}"


def check(pattern: str, *values: float) -> None:
    """Every number of the README's match of ``pattern`` against the computed ``values``."""
    texts = readme_text(pattern)
    assert len(texts) == len(values), (pattern, texts)
    for text, value in zip(texts, values, strict=True):
        assert_readme(value, text, pattern)
