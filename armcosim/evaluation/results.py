"""The outcome of one check, shared by every evaluator and by the JUnit writer."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ArmcosimError

# what an evaluator raises on a log it cannot judge (a missing signal, too few samples, signals of
# a damaged log that do not line up): the check then fails and says why, it never crashes
EVALUATION_ERRORS = (ArmcosimError, KeyError, ValueError, IndexError)


# the unit of each check's value and limit, by the check's name ("error: PHASE" for every phase);
# a test asserts that every check ``run_checks`` makes has one
UNITS = {"run completed": "steps", "finite signals": "signals", "bounded angle": "rad", "messages logged": "samples",
         "admittance error": "rad", "error": "rad", "peak torque": "N·m", "identified admittance": "dB",
         "passivity observer": "J", "log integrity": "problems", "fault flags": "samples", "step time": "s",
         "time series": "channels"}


@dataclass
class CheckResult:
    """One check: its name, whether it passed, the measured value against its limit, and why."""

    name: str
    passed: bool
    value: float
    limit: float
    message: str
    judged: bool = True  # False: the log could not be judged (damaged, or a signal missing): a JUnit error
    seconds: float = 0.0  # how long the check took (JUnit's time)

    @property
    def unit(self) -> str:
        """The unit of ``value`` and ``limit`` ('' for a check that measures nothing)."""
        return UNITS["error" if self.name.startswith("error: ") else self.name]
