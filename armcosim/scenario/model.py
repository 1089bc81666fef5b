"""What a scenario is, as objects: its FMUs, connections, injected signals, events and the
Scenario that holds them, with the defaults every evaluator assumes where a file says nothing.
No file is read here (``loader``), nothing checked (``validators``)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..fmus import DEFAULT_KIND, models
from ..runtime import paper
from .signals import Term

# the models a scenario may name in [fmus] (the sources, ArmSignal and ArmOperator, come from its inputs)
MODELS = tuple(m.name for m in models() if m.scenario)
# jacobi-feedthrough: Jacobi stepping, with a plant's connected inputs set before its outputs are
# read, so an output that follows an input (a torque sensor's) shows this exchange's input: the
# exchange of OMSimulator's fixed-step master
ALGORITHMS = ("gauss-seidel", "jacobi", "jacobi-feedthrough")


@dataclass
class FmuEntry:
    name: str
    model: str
    parameters: dict
    design: dict | None  # for controllers: how to obtain the gains
    kind: str = DEFAULT_KIND  # which build of the FMU runs it: native C, or pythonfmu
    path: Path | None = None  # this FMU file instead of the built one (an SSP archive's, a signal table's)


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
    bases: dict[str, str] = field(default_factory=dict)  # the base files it builds on: name -> TOML text
    log: dict = field(default_factory=dict)  # [log]: which fields the log file keeps, every how many steps

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.step))

    def step_at(self, time: float) -> int:
        """The step an event at ``time`` acts from: the first whose start is not before it (a time
        a rounding error short of a step's start still counts as that step)."""
        return int(math.floor(time / self.step + 1e-9))

    def check_setting(self, key: str):
        """A ``[checks]`` value, or what every evaluator assumes where the table says nothing."""
        return self.checks.get(key, CHECK_DEFAULTS.get(key))

    def workload_setting(self, key: str):
        """A ``report.workload`` value, or the paper's (Fig. 13)."""
        return self.report.get("workload", {}).get(key, WORKLOAD_DEFAULTS[key])


def split_ref(ref: str) -> tuple[str, str]:
    """'fmu.variable' -> ('fmu', 'variable')."""
    fmu, var = ref.split(".", 1)
    return fmu, var




RESERVED_CHANNEL = "step_time"  # the master's channel of step times (mcaplog.STEP_TIME_TOPIC, tested alike)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


def file_name(text: str, fallback: str = "run") -> str:
    """``text`` as a name that NAME_PATTERN accepts (what names a log in -o): every other character
    becomes '_', leading ones that cannot start a name are dropped, at most 100 characters; a
    name from another tool (an SSP archive's system) can then never reach outside -o."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", str(text or ""))
    name = re.sub(r"^[^A-Za-z0-9]+", "", name)[:100].rstrip(".")
    return name if NAME_PATTERN.fullmatch(name) else fallback
STEP_RANGE = (1e-5, 1.0)  # s: the communication step; below it a run of any length is hopeless
MAX_STEPS = 1_000_000_000  # steps per run (a run draws its signals block by block: its memory does not grow)

# what an evaluator assumes where [checks] says nothing: here, once, for every evaluator
CHECK_DEFAULTS = {
    "error": "controller.theta_d - plant.theta", "torque": "controller.u", "settle": 0.0, "theta_bound": 10.0,
    "identify_settle": 2.0, "port_torque": "plant.tau", "port_velocity": "plant.omega", "port_angle": "plant.theta",
    "md": paper.MD, "kd": paper.KD,
}
# the Fig. 13 workload's points A and B and its signals (report.workload), as the paper gives them
WORKLOAD_DEFAULTS = {
    "theta_A": 0.0911, "theta_B": -1.2293, "load_mass": 8.8, "load_arm": 0.91, "k": paper.K,
    "angle": "plant.theta", "human": "plant.tau", "robot": "plant.u_applied", "velocity": "plant.omega",
}
