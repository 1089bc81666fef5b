"""What a run is: the scenario file (TOML) read strictly into objects, with the signals and the
operator model that drive it.

``model`` holds the objects, ``validators`` the checks of each part of a file, and ``loader``
reads a file (its bases merged) into them. ``load`` checks every key and value and reports all
problems at once; the co-simulation, the evaluation and the campaigns all work from the objects it
returns (the evaluation rebuilds them from the scenario text that every log carries).
"""

from .loader import builtin_scenarios, load, parse, resolve, with_duration, with_kind, with_log
from .model import (
           ALGORITHMS,
           MAX_STEPS,
           MODELS,
           STEP_RANGE,
           Connection,
           Event,
           FmuEntry,
           Injection,
           Scenario,
           split_ref,
)

__all__ = ["ALGORITHMS", "MAX_STEPS", "MODELS", "STEP_RANGE", "Connection", "Event", "FmuEntry", "Injection",
           "Scenario", "builtin_scenarios", "load", "parse", "resolve",
           "split_ref", "with_duration", "with_kind", "with_log"]
