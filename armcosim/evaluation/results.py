"""The outcome of one check, shared by every evaluator and by the JUnit writer."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ArmcosimError

# what an evaluator raises on a log it cannot judge (a missing signal, too few samples, signals of
# a damaged log that do not line up): the check then fails and says why, it never crashes
EVALUATION_ERRORS = (ArmcosimError, KeyError, ValueError, IndexError)


@dataclass
class CheckResult:
    """One check: its name, whether it passed, the measured value against its limit, and why."""

    name: str
    passed: bool
    value: float
    limit: float
    message: str
