"""Scenario files (TOML): FMUs, connections, injected signals, events, phases and checks.

Everything is validated when the file is loaded, and an error names the file and the key, so a
malformed scenario never starts a run. See ``scenarios/fig10.toml`` for the annotated format.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from ..errors import ArmcosimError
from ..fmus import DEFAULT_KIND, KINDS
from ..runtime import paper
from . import schema
from .schema import Problems
from .signals import Term, parse_terms

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MODELS = ("ArmController", "ArmPlant", "ArmPlant2Dof")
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


def builtin_scenarios() -> list[str]:
    """The built-in scenarios' names (files starting with '_' are bases that others build on)."""
    folder = resources.files("armcosim") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml") and not p.name.startswith("_"))


def resolve(name_or_path: str) -> Path:
    """A path, or the name of a built-in scenario (``fig10``). A path that does not exist is an
    error, never a built-in of the same name: ``my/fig10.toml`` missing must not run ``fig10``."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.suffix == ".toml" or len(p.parts) > 1:
        raise ArmcosimError(f"scenario file {name_or_path!r} not found")
    folder = resources.files("armcosim") / "scenarios"
    candidate = folder / f"{p.name}.toml"
    if candidate.is_file():
        return Path(str(candidate))
    raise ArmcosimError(f"scenario {name_or_path!r} not found (built-in: {', '.join(builtin_scenarios())})")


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
TOP_KEYS = ("base", "name", "description", "duration", "step", "seed", "algorithm", "order", "fmus", "connections",
            "inputs", "events", "phases", "checks", "report", "log")
LOG_KEYS = ("channels", "every")
MAX_BASES = 8  # a chain of bases longer than this is surely a mistake
DESIGN_KEYS = ("file", "plant", "ratios", "desired", "lqg", "feedforward", "regulator", "nf", "gamma2", "seed")
CHECK_KEYS = ("error", "torque", "settle", "max_error", "max_torque", "theta_bound", "passivity_tolerance",
              "passivity_phases", "admittance_gap_db", "identify_settle", "port_torque", "port_velocity",
              "port_angle", "md", "kd", "torque_outputs", "angle_outputs")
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
COMPARE_KEYS = {
    "max_error": ("phase",), "ratio": ("numerator", "denominator"), "max_abs": ("signal",),
    "max_abs_diff": ("a", "b", "from"), "work": ("quantity",),
}
WORK_QUANTITIES = ("t_A", "t_B", "W_h", "W_r", "W_q_paper_formula", "W_q_load_physics", "W_q_link_physics",
                   "max_abs_tau")
WORKLOAD_KEYS = ("theta_A", "theta_B", "load_mass", "load_arm", "k", "angle", "human", "robot", "velocity")
REPORT_KEYS = ("title", "notes", "identify", "angles", "torques", "labels", "workload", "compare", "variants")


def _ref(p: Problems, value, names, path: str) -> str:
    """'fmu.variable' with fmu one of ``names``; '' (after recording why) otherwise. Where ``names``
    maps each log channel to the fields it will log, the variable must be one of them: a signal
    the run does not log would fail only when a check or the report looks for it."""
    if isinstance(value, str) and value.count(".") == 1 and value.split(".")[0] in p.unresolved:
        return ""  # an FMU whose entry is wrong: said once, at the entry
    if not isinstance(value, str) or value.count(".") != 1 or value.split(".")[0] not in names:
        p.add(path, f"= {schema.describe(value)} must be 'name.variable' with name one of {', '.join(names)}")
        return ""
    topic, var = value.split(".")
    fields = names.get(topic) if isinstance(names, dict) else None
    if fields is not None and var not in fields:
        p.add(path, f"= {value!r}: {topic} logs no signal {var!r} (it logs {', '.join(sorted(fields))})")
        return ""
    return value


def _logged(p: Problems, fmus: dict, connections: list, injections: list, events: list) -> dict:
    """Each log channel and the fields a run will log on it, as the master lays them out: an FMU's
    outputs and the inputs something drives (a connection, an injection, an event), an injected
    signal's value (and rate). None where the FMU's variables are not known here (offline)."""
    from ..fmus.catalogue import catalogue

    out: dict[str, set | None] = {}
    for name, entry in fmus.items():
        try:
            out[name] = None if p.offline else {v for v, (_, causality) in catalogue(entry.model).items()
                                                if causality == "output"}
        except (KeyError, ImportError, ArmcosimError):  # an unknown model is reported where it stands
            out[name] = None
    driven = [c.target for c in connections] + [j.target for j in injections] + \
        [j.rate_target for j in injections if j.rate_target] + [key for ev in events for key in ev.set]
    for ref in driven:
        fmu, _, var = str(ref).partition(".")
        if out.get(fmu) is not None:
            out[fmu].add(var)
    for j in sorted(injections, key=lambda j: j.name):
        out[j.name] = {"value", "rate"} if j.rate_target else {"value"}
    return out


def _variable(p: Problems, ref: str, fmus: dict, path: str, causalities: tuple[str, ...],
              real: bool = True) -> None:
    """The variable part of an FMU reference exists, has one of ``causalities`` and, where
    ``real``, is a Real (connections, signals and the operator carry Reals)."""
    if not ref or p.offline:
        return
    from ..fmus.catalogue import catalogue

    fmu, var = ref.split(".")
    cat = catalogue(fmus[fmu].model)
    if var not in cat:
        p.add(path, f"{fmus[fmu].model} {fmu!r} has no variable {var!r}")
    elif cat[var][1] not in causalities:
        p.add(path, f"{ref} is an {cat[var][1]}; expected {' or '.join(causalities)}")
    elif real and cat[var][0] != "Real":
        p.add(path, f"{ref} is a {cat[var][0]}; only Real variables can be connected or driven by a signal "
                    "(set a Boolean or Integer input with [[events]])")


def _expression(p: Problems, value, names, path: str) -> None:
    if not isinstance(value, str):
        p.add(path, f"= {schema.describe(value)} must be a string such as 'controller.theta_d - plant.theta'")
        return
    for ref in re.split(r"\s*[+-]\s*", value.strip()):
        _ref(p, ref, names, path)


def load(name_or_path: str | Path, check_parameters: bool = True) -> Scenario:
    """Read and check a scenario; every problem in the file is reported at once (ArmcosimError).

    Parameters
    ----------
    name_or_path : str or Path
        A built-in scenario's name (``armcosim scenarios`` lists them) or a TOML file.
    check_parameters : bool
        Also check the FMU parameters by a dry initialisation of the slaves (the evaluators,
        which only read the tables of a finished run, skip it).

    Returns
    -------
    Scenario

    Raises
    ------
    ArmcosimError
        Every problem of the file in one message, each with its key path.
    """
    path = resolve(str(name_or_path))
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ArmcosimError(f"{path}: not a UTF-8 TOML file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ArmcosimError(f"{path}: cannot read it ({exc.strerror})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ArmcosimError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ArmcosimError(f"{path}: not valid TOML: nested too deeply") from None
    return parse(raw, text, path, check_parameters)


def with_kind(sc: Scenario, kind: str | None) -> Scenario:
    """``sc`` with every FMU run as ``kind`` ('python' or 'native'); None keeps the file's choice."""
    if kind is None:
        return sc
    if kind not in KINDS:
        raise ArmcosimError(f"FMU kind = {kind!r}: allowed: {', '.join(KINDS)}")
    return replace(sc, fmus={name: replace(e, kind=kind) for name, e in sc.fmus.items()})


def with_log(sc: Scenario, log: dict | None, option: str = "--log") -> Scenario:
    """``sc`` with its [log] selection replaced by ``log`` (``channels``, ``every``); None keeps
    the file's. The same checks as the table's, each problem naming the option (``--log-every``,
    ``--log-channels``)."""
    if log is None:
        return sc
    if not isinstance(log, dict) or set(log) - set(LOG_KEYS):
        raise ArmcosimError(f"{option}: give {' and/or '.join(LOG_KEYS)} (got {schema.describe(log)})")
    topics = _logged(Problems(str(sc.path)), sc.fmus, sc.connections, sc.injections, sc.events)
    if problems := log_problems(log, topics, lambda key: f"{option}-{key.split('[')[0]}"):
        raise ArmcosimError("; ".join(f"{where}: {why}" for where, why in problems))
    return replace(sc, log={**sc.log, **log})


def with_duration(sc: Scenario, duration: float | None, option: str = "--duration") -> Scenario:
    """``sc`` cut (or stretched) to ``duration`` s; None keeps the file's.

    Phases that start at or after the new end are dropped, and with them their entries of a
    per-phase ``max_error`` list; events from the new end on, which could no longer fire, too. A
    duration that is no whole number of steps, or that would leave a check with nothing to judge
    (every phase ``passivity_phases`` names), is refused in one line naming ``option``."""
    if duration is None:
        return sc
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration <= 0:
        raise ArmcosimError(f"{option} {duration!r}: must be a number of seconds > 0")
    duration = float(duration)
    n = duration / sc.step
    if n > MAX_STEPS:
        raise ArmcosimError(f"{option} {duration:g}: {n:.3g} steps of {sc.step:g} s; a run holds at most "
                            f"{MAX_STEPS:,} steps")
    if n < 1 or abs(round(n) * sc.step - duration) > 1e-9 * max(duration, 1.0):
        raise ArmcosimError(f"{option} {duration:g}: must be a whole number (>= 1) of the scenario's {sc.step:g} s "
                            "steps")
    phases = [ph for ph in sc.phases if ph["start"] < duration]
    checks = dict(sc.checks)
    limits = checks.get("max_error")
    if isinstance(limits, list) and len(limits) == len(sc.phases) > 1:
        checks["max_error"] = limits[:len(phases)]
    kept = {ph["name"] for ph in phases}
    if "passivity_phases" in checks:
        left = [name for name in checks["passivity_phases"] if name in kept]
        if not left:
            raise ArmcosimError(f"{option} {duration:g}: the passivity check's phases "
                                f"({', '.join(checks['passivity_phases'])}) all start after it")
        checks["passivity_phases"] = left
    return replace(sc, duration=duration, phases=phases, checks=checks,
                   events=[e for e in sc.events if e.time < duration])


def merged(base: dict, own: dict) -> dict:
    """``own`` over ``base``: tables merge key by key, at every depth; anything else (a number, a
    string, an array such as [[connections]] or [[phases]]) replaces the base's whole."""
    out = dict(base)
    for key, value in own.items():
        out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _with_bases(p: Problems, raw: dict, base_dir: Path, bases: dict[str, str] | None) -> tuple[dict, dict]:
    """The tables with their ``base`` chain merged in, and the base texts used (name -> text).

    A base is a partial scenario, named by a path relative to the file that names it; a log carries
    the texts (``bases``), so a scenario read back from a log needs no file."""
    used: dict[str, str] = {}
    chain = [raw]
    while "base" in chain[-1]:
        name = chain[-1]["base"]
        if not isinstance(name, str) or not name:
            p.add("base", f"= {schema.describe(name)} must be the file name of a base scenario")
            return raw, used
        if name in used or len(used) >= MAX_BASES:
            p.add("base", f"{name!r}: bases form a loop or a chain longer than {MAX_BASES}")
            return raw, used
        if bases is not None:
            if name not in bases:
                p.add("base", f"{name!r}: its text is not carried with the scenario")
                return raw, used
            text = bases[name]
        else:
            target = base_dir / name
            try:
                text = target.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                p.add("base", f"cannot read base scenario {str(target)!r} ({getattr(exc, 'strerror', None) or exc})")
                return raw, used
        try:
            chain.append(tomllib.loads(text))
        except (tomllib.TOMLDecodeError, RecursionError) as exc:
            p.add("base", f"{name!r} is not valid TOML: {exc}")
            return raw, used
        used[name] = text
    out: dict = {}
    for tables in reversed(chain):
        out = merged(out, {k: v for k, v in tables.items() if k != "base"})
    return out, used


def parse(raw: dict, text: str, path: Path, check_parameters: bool = True, offline: bool = False,
          bases: dict[str, str] | None = None) -> Scenario:
    """The scenario in the tables ``raw`` (the TOML ``text`` of file ``path``), every key checked.

    ``offline`` reads a scenario that a log carries: the files it names and the FMUs' variables
    are not consulted (the run that wrote the log already checked them). ``bases`` gives the texts
    of its base files (a log carries them); without it they are read beside ``path``."""
    p = Problems(str(path), offline=offline)
    raw, used_bases = _with_bases(p, raw, path.parent, bases)
    schema.keys(p, raw, TOP_KEYS, "")
    name = schema.string(p, raw, "name", "", path.stem)
    if name and not NAME_PATTERN.fullmatch(name):
        p.add("name", f"= {name!r} must be a file name: letters, digits, '_', '-', '.' (it names the log in -o)")
    description = schema.string(p, raw, "description", "", "")
    duration = schema.number(p, raw, "duration", "", gt=0.0)
    step = schema.number(p, raw, "step", "", 1e-3, ge=STEP_RANGE[0], le=STEP_RANGE[1])
    if math.isfinite(duration) and math.isfinite(step):
        n = duration / step
        if n > MAX_STEPS:
            p.add("duration", f"= {duration:g} s is {n:.3g} steps of {step:g} s; a run holds at most "
                              f"{MAX_STEPS:,} steps (split it into several runs)")
        elif step > duration:
            p.add("step", f"= {step:g} s exceeds the duration ({duration:g} s)")
        elif abs(round(n) * step - duration) > 1e-9 * max(duration, 1.0):
            p.add("step", f"= {step:g} s does not divide the duration {duration:g} s "
                          f"({duration / step:.6g} steps); choose a duration that is a whole number of steps")
    seed = schema.integer(p, raw, "seed", "", 0, ge=0, le=2**63 - 1)
    algorithm = schema.string(p, raw, "algorithm", "", "gauss-seidel", choices=ALGORITHMS)
    fmus = _fmus(p, raw, path.parent)
    order = _order(p, raw, fmus)
    connections = _connections(p, raw, fmus)
    injections = _injections(p, raw, fmus, path.parent)
    names = {inj.name for inj in injections}
    events = _events(p, raw, fmus, names, duration)
    phases = _phases(p, raw, duration)
    topics = _logged(p, fmus, connections, injections, events)
    checks = _checks(p, raw, topics, phases)
    report = _report(p, raw, topics, phases)
    log = _log(p, raw, topics)
    if check_parameters and not offline:  # names and types always; the slaves' range checks once the rest is sound
        from ..fmus.catalogue import parameter_problems

        for fmu_name, entry in fmus.items():
            # the slave's own range checks where this FMU's entry is sound (the rest need not be:
            # every problem of a file comes in one pass, not one kind per rerun)
            dry_run = not any(item.startswith(f"fmus.{fmu_name}.") for item in p.items)
            p.items += parameter_problems(entry.model, entry.parameters, f"fmus.{fmu_name}.parameters", dry_run)
    p.raise_if_any()
    return Scenario(
        name=name, description=description, path=path, duration=duration, step=step, seed=seed,
        algorithm=algorithm, order=order, fmus=fmus, connections=connections, injections=injections,
        events=events, phases=phases, checks=checks, report=report, text=text, bases=used_bases, log=log,
    )


def _fmus(p: Problems, raw: dict, base_dir: Path) -> dict[str, FmuEntry]:
    fmus: dict[str, FmuEntry] = {}
    table = schema.table(p, raw, "fmus", "", required=True)
    if "fmus" in raw and isinstance(raw["fmus"], dict) and not table:
        p.add("fmus", "is empty: a scenario needs at least one FMU")
    for name, entry in table.items():
        w = f"fmus.{name}"
        if not NAME_PATTERN.fullmatch(name) or "." in name:
            p.add(w, "an FMU name must be letters, digits, '_' or '-' (it prefixes 'name.variable')")
        elif name == RESERVED_CHANNEL:
            p.add(w, f"{name!r} is the log's channel of step times; give the FMU another name")
        if not isinstance(entry, dict):
            p.add(w, f"= {schema.describe(entry)} must be a table")
            p.unresolved.add(name)
            continue
        schema.keys(p, entry, ("model", "kind", "parameters", "design"), w)
        model = schema.string(p, entry, "model", w, choices=MODELS)
        kind = schema.string(p, entry, "kind", w, DEFAULT_KIND, choices=KINDS)
        params = schema.table(p, entry, "parameters", w)
        design = None
        if "design" in entry:
            if model and model != "ArmController":
                p.add(f"{w}.design", "applies to ArmController only")
            design = _design(p, entry["design"], f"{w}.design", base_dir)
        if model:
            fmus[name] = FmuEntry(name, model, dict(params), design, kind)
        else:
            p.unresolved.add(name)
    return fmus


def _design(p: Problems, design, w: str, base_dir: Path) -> dict | None:
    from ..design.choices import FEEDFORWARD, LQG, NF_RANGE, REGULATORS

    if isinstance(design, str):
        design = {"file": design}
    if not isinstance(design, dict):
        p.add(w, f"= {schema.describe(design)} must be a design file name or a table ({', '.join(DESIGN_KEYS)})")
        return None
    schema.keys(p, design, DESIGN_KEYS, w)
    if "file" in design:
        file = schema.string(p, design, "file", w)
        if others := sorted(set(design) - {"file"}):
            p.add(w, f"'file' takes the gains from the file; {', '.join(others)} would be ignored")
        if file and not p.offline:
            target = Path(file) if Path(file).is_absolute() else base_dir / file
            if not target.is_file():
                p.add(f"{w}.file", f"design file {str(target)!r} not found")
        return dict(design)
    plant = schema.table(p, design, "plant", w)
    schema.keys(p, plant, ("m", "b", "k"), f"{w}.plant")
    for key in ("m", "b", "k"):
        schema.number(p, plant, key, f"{w}.plant", None, gt=0.0)
    if "ratios" in design and "desired" in design:
        p.add(w, "give 'ratios' or 'desired', not both")
    if "ratios" in design:
        ratios = schema.array(p, design, "ratios", w)
        if isinstance(design["ratios"], list) and len(ratios) != 3:
            p.add(f"{w}.ratios", f"has {len(ratios)} entries; it must be [md/m, bd/b, kd/k]")
        for i, r in enumerate(ratios):
            if problem := schema.number_problem(r, gt=0.0):
                p.add(f"{w}.ratios[{i}]", problem)
    desired = schema.table(p, design, "desired", w)
    schema.keys(p, desired, ("md", "bd", "kd"), f"{w}.desired")
    for key in ("md", "bd", "kd") if "desired" in design else ():
        schema.number(p, desired, key, f"{w}.desired", gt=0.0)
    lqg = schema.string(p, design, "lqg", w, "paper", choices=LQG)
    schema.string(p, design, "feedforward", w, "pac", choices=FEEDFORWARD)
    regulator = schema.string(p, design, "regulator", w, "paper", choices=REGULATORS)
    if regulator == "paper" and lqg != "paper":
        p.add(f"{w}.regulator", "'paper' (eq. 24) goes with lqg = 'paper': it was designed for those K1, L")
    schema.integer(p, design, "nf", w, 3, ge=NF_RANGE[0], le=NF_RANGE[1])
    schema.number(p, design, "gamma2", w, 1.2, gt=0.0)
    schema.integer(p, design, "seed", w, 0, ge=0, le=2**32 - 1)
    return dict(design)


def _order(p: Problems, raw: dict, fmus: dict) -> list[str]:
    default = ([n for n, f in fmus.items() if f.model == "ArmController"]
               + [n for n, f in fmus.items() if f.model != "ArmController"])
    if "order" not in raw:
        return default
    order = schema.array(p, raw, "order", "")
    if isinstance(raw["order"], list) and sorted(map(str, order)) != sorted({*fmus, *p.unresolved}):
        p.add("order", f"= {schema.describe(order)} must list every FMU once ({', '.join(fmus)})")
        return default
    return list(order)


def _connections(p: Problems, raw: dict, fmus: dict) -> list[Connection]:
    out = []
    targets: dict[str, str] = {}
    for i, c in enumerate(schema.array(p, raw, "connections", "", of=dict)):
        w = f"connections[{i}]"
        schema.keys(p, c, ("from", "to", "noise_psd", "gain"), w)
        src = _ref(p, c.get("from"), list(fmus), f"{w}.from")
        dst = _ref(p, c.get("to"), list(fmus), f"{w}.to")
        if src:
            _variable(p, src, fmus, f"{w}.from", ("output",))
        if dst:
            _variable(p, dst, fmus, f"{w}.to", ("input",))
            if dst in targets:
                p.add(f"{w}.to", f"{dst} is already driven by {targets[dst]}")
            targets[dst] = src
        noise = schema.number(p, c, "noise_psd", w, 0.0, ge=0.0)
        gain = schema.number(p, c, "gain", w, 1.0)
        out.append(Connection(src, dst, noise, gain))
    return out


def _injections(p: Problems, raw: dict, fmus: dict, base_dir: Path) -> list[Injection]:
    from .operator import validate_operator

    out = []
    for i, inj in enumerate(schema.array(p, raw, "inputs", "", of=dict)):
        w = f"inputs[{i}]"
        schema.keys(p, inj, ("name", "to", "rate_to", "enabled", "signal", "operator"), w)
        name = schema.string(p, inj, "name", w)
        if name and (not NAME_PATTERN.fullmatch(name) or "." in name):
            p.add(f"{w}.name", f"= {name!r} must be letters, digits, '_' or '-' (it names a log channel)")
        elif name in fmus:
            p.add(f"{w}.name", f"= {name!r} is also an FMU name (both name log channels)")
        elif name == RESERVED_CHANNEL:
            p.add(f"{w}.name", f"= {name!r} is the log's channel of step times; give the signal another name")
        operator = inj.get("operator")
        if operator is None and "signal" not in inj:
            p.add(w, "needs 'signal' (or 'operator')")
        terms = parse_terms(inj.get("signal", []), f"{w}.signal", base_dir, p)
        for j, t in enumerate(terms):
            if t.depends_on and isinstance(t.depends_on, str):
                of = _ref(p, t.depends_on, list(fmus), f"{w}.signal.of")
                _variable(p, of, fmus, f"{w}.signal[{j}].of" if isinstance(inj.get("signal"), list) else
                          f"{w}.signal.of", ("output",))
        if operator is not None:
            validate_operator(operator, fmus, f"{w}.operator", p)
            if isinstance(operator, dict) and isinstance(operator.get("source"), str) \
                    and operator["source"].split(".")[0] in fmus and operator["source"].count(".") == 1:
                _variable(p, operator["source"], fmus, f"{w}.operator.source", ("output",))
        target = _ref(p, inj.get("to"), list(fmus), f"{w}.to")
        _variable(p, target, fmus, f"{w}.to", ("input",))
        rate = inj.get("rate_to")
        rate_target = _ref(p, rate, list(fmus), f"{w}.rate_to") if rate is not None else None
        if rate_target:
            _variable(p, rate_target, fmus, f"{w}.rate_to", ("input",))
        enabled = schema.boolean(p, inj, "enabled", w, True)
        out.append(Injection(name, target, rate_target or None, terms, enabled,
                             operator if isinstance(operator, dict) else None))
    names = [inj.name for inj in out]
    for dup in sorted({n for n in names if names.count(n) > 1}):
        p.add("inputs", f"name {dup!r} is used more than once (input names must be unique)")
    return out


def _events(p: Problems, raw: dict, fmus: dict, names: set[str], duration: float) -> list[Event]:
    out = []
    for i, ev in enumerate(schema.array(p, raw, "events", "", of=dict)):
        w = f"events[{i}]"
        schema.keys(p, ev, ("time", "set", "enable", "disable"), w)
        t = schema.number(p, ev, "time", w, ge=0.0, le=duration if math.isfinite(duration) else None)
        sets = schema.table(p, ev, "set", w)
        for key, value in sets.items():
            ref = _ref(p, key, list(fmus), f"{w}.set.{key}")
            if ref and not p.offline:
                from ..fmus.catalogue import catalogue, value_problem

                _variable(p, ref, fmus, f"{w}.set.{key}", ("input",), real=False)
                fmu, var = ref.split(".")
                kind = catalogue(fmus[fmu].model).get(var, ("", ""))[0]
                if problem := value_problem(kind, value):
                    p.add(f"{w}.set.{key}", problem)
        lists = {}
        for key in ("enable", "disable"):
            lists[key] = schema.array(p, ev, key, w)
            for n in lists[key]:
                if not isinstance(n, str) or n not in names:
                    p.add(f"{w}.{key}", f"{schema.describe(n)} is not an input name ({', '.join(sorted(names))})")
        out.append(Event(t, dict(sets), list(lists["enable"]), list(lists["disable"])))
    out.sort(key=lambda e: e.time if math.isfinite(e.time) else 0.0)
    return out


def _phases(p: Problems, raw: dict, duration: float) -> list[dict]:
    if "phases" not in raw:
        return [{"name": "run", "start": 0.0}]
    out = []
    items = schema.array(p, raw, "phases", "", of=dict)
    if isinstance(raw["phases"], list) and not raw["phases"]:
        p.add("phases", "is empty; leave it out for one phase over the whole run")
    last = -math.inf
    for i, ph in enumerate(items):
        w = f"phases[{i}]"
        schema.keys(p, ph, ("name", "start"), w)
        start = schema.number(p, ph, "start", w, ge=0.0)
        if math.isfinite(start):
            if math.isfinite(duration) and start >= duration:
                p.add(f"{w}.start", f"= {start:g} must be before the end of the run ({duration:g} s)")
            if start <= last:
                p.add(f"{w}.start", f"= {start:g} must be after the previous phase's start ({last:g})")
            last = start
        out.append({"name": schema.string(p, ph, "name", w, f"phase {i + 1}"), "start": start})
    if out and out[0]["start"] != 0.0 and math.isfinite(out[0]["start"]):
        p.add("phases[0].start", "must be 0: the phases cover the whole run")
    phase_names = [ph["name"] for ph in out]
    for dup in sorted({n for n in phase_names if phase_names.count(n) > 1}):
        p.add("phases", f"name {dup!r} is used more than once")
    return out


def _checks(p: Problems, raw: dict, topics: list[str], phases: list[dict]) -> dict:
    checks = schema.table(p, raw, "checks", "")
    schema.keys(p, checks, CHECK_KEYS, "checks")
    if "error" in checks:  # one expression, or one per joint (each phase is judged on the worst)
        errors = checks["error"]
        if isinstance(errors, list):
            if not errors:
                p.add("checks.error", "is empty: give an expression, or one per joint")
            for i, expr in enumerate(errors):
                _expression(p, expr, topics, f"checks.error[{i}]")
        else:
            _expression(p, errors, topics, "checks.error")
    for key in ("torque", "port_torque", "port_velocity", "port_angle"):
        if key in checks:
            _ref(p, checks[key], topics, f"checks.{key}")
    for key in ("torque_outputs", "angle_outputs"):  # what max_torque / theta_bound cover (default: all)
        refs = schema.array(p, checks, key, "checks")
        if key in checks and isinstance(checks[key], list) and not refs:
            p.add(f"checks.{key}", "is empty: a bound that covers nothing cannot pass (leave it out to cover "
                                   "every output in the unit)")
        for i, ref in enumerate(refs):
            _ref(p, ref, topics, f"checks.{key}[{i}]")
    for key in ("settle", "identify_settle", "passivity_tolerance"):
        schema.number(p, checks, key, "checks", None, ge=0.0)
    for key in ("max_torque", "theta_bound", "admittance_gap_db", "md", "kd"):
        schema.number(p, checks, key, "checks", None, gt=0.0)
    if "max_error" in checks:
        limits = checks["max_error"]
        if isinstance(limits, list):
            if len(limits) not in (1, len(phases)):
                p.add("checks.max_error", f"has {len(limits)} limits for {len(phases)} phases "
                                          f"({', '.join(ph['name'] for ph in phases)}): give one, or one per phase")
            for i, lim in enumerate(limits):
                if problem := schema.number_problem(lim, gt=0.0):
                    p.add(f"checks.max_error[{i}]", problem)
        elif problem := schema.number_problem(limits, gt=0.0):
            p.add("checks.max_error", problem)
    names = [ph["name"] for ph in phases]
    for n in schema.array(p, checks, "passivity_phases", "checks"):
        if not isinstance(n, str) or n not in names:
            p.add("checks.passivity_phases", f"{schema.describe(n)} is not a phase ({', '.join(names)})")
    return dict(checks)


def log_problems(log: dict, topics: dict, spell=lambda key: f"log.{key}") -> list[tuple[str, str]]:
    """What is wrong with a [log] selection, as (where, why): ``every`` an integer >= 1,
    ``channels`` a list of 'topic' / 'topic.field' patterns each matching a logged field
    (``step_time`` too; FMUs not known here, offline, are not judged)."""
    import fnmatch

    out = []
    every = log.get("every", 1)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        out.append((spell("every"), f"= {schema.describe(every)} must be an integer >= 1 (1 keeps every step)"))
    channels = log.get("channels")
    if channels is None:
        return out
    if not isinstance(channels, list) or not all(isinstance(c, str) and c for c in channels):
        return [*out, (spell("channels"), f"= {schema.describe(channels)} must be a list of 'topic' or "
                                            "'topic.field' names ('*' patterns allowed; [] keeps no time series)")]
    if not topics or any(fields is None for fields in topics.values()):  # nothing here to match against
        return out
    names = set(topics) | {RESERVED_CHANNEL}
    known = {f"{t}.{f}" for t, fs in topics.items() for f in fs}
    for i, pattern in enumerate(channels):
        if not (fnmatch.filter(names, pattern) or fnmatch.filter(known, pattern)
                or pattern.startswith(RESERVED_CHANNEL + ".")):
            out.append((spell(f"channels[{i}]"), f"= {pattern!r} matches no logged channel or field "
                                                  f"(channels: {', '.join(sorted(names))})"))
    return out


def _log(p: Problems, raw: dict, topics: dict) -> dict:
    table = schema.table(p, raw, "log", "")
    schema.keys(p, table, LOG_KEYS, "log")
    for where, why in log_problems(table, topics):
        p.add(where, why)
    return {k: table[k] for k in LOG_KEYS if k in table}


def _report(p: Problems, raw: dict, topics: list[str], phases: list[dict]) -> dict:
    report = schema.table(p, raw, "report", "")
    schema.keys(p, report, REPORT_KEYS, "report")
    schema.string(p, report, "title", "report", "")
    schema.string(p, report, "notes", "report", "")
    schema.boolean(p, report, "identify", "report", False)
    for i, pair in enumerate(schema.array(p, report, "angles", "report")):
        if not (isinstance(pair, list) and len(pair) == 2):
            p.add(f"report.angles[{i}]", "must be a pair ['desired.angle', 'plant.angle']")
            continue
        for ref in pair:
            _ref(p, ref, topics, f"report.angles[{i}]")
    for i, ref in enumerate(schema.array(p, report, "torques", "report")):
        _ref(p, ref, topics, f"report.torques[{i}]")
    for ref, text in schema.table(p, report, "labels", "report").items():  # 'fmu.variable' -> words
        _ref(p, ref, topics, f"report.labels.{ref}")
        if not isinstance(text, str) or not text.strip():
            p.add(f"report.labels.{ref}", f"= {schema.describe(text)} must be the curve's name in words")
    workload = schema.table(p, report, "workload", "report")
    schema.keys(p, workload, WORKLOAD_KEYS, "report.workload")
    for key in ("theta_A", "theta_B"):
        schema.number(p, workload, key, "report.workload", None)
    for key in ("load_mass", "load_arm", "k"):
        schema.number(p, workload, key, "report.workload", None, ge=0.0)
    for key in ("angle", "human", "robot", "velocity"):
        if key in workload:
            _ref(p, workload[key], topics, f"report.workload.{key}")
    for i, item in enumerate(schema.array(p, report, "variants", "report", of=dict)):
        w = f"report.variants[{i}]"
        schema.keys(p, item, ("label", "set"), w)
        schema.string(p, item, "label", w)
        settings = schema.table(p, item, "set", w, required=True)
        for key in settings:
            fmu, dot, var = str(key).partition(".")
            if not dot or fmu not in topics or not var:
                p.add(f"{w}.set", f"{key!r} must be 'fmu.parameter' with fmu one of the scenario's FMUs")
    names = [ph["name"] for ph in phases]
    for i, item in enumerate(schema.array(p, report, "compare", "report", of=dict)):
        w = f"report.compare[{i}]"
        kind = schema.string(p, item, "kind", w, "max_error", choices=tuple(COMPARE_KEYS))
        if not kind:
            continue
        schema.keys(p, item, ("kind", "label", "paper", "note", *COMPARE_KEYS[kind]), w)
        schema.string(p, item, "label", w, "")
        schema.string(p, item, "note", w, "")
        schema.number(p, item, "paper", w, None)
        for key in ("phase", "numerator", "denominator"):
            if key in COMPARE_KEYS[kind] and (key in item or kind == "ratio"):
                value = schema.string(p, item, key, w)
                if value and value not in names:
                    p.add(f"{w}.{key}", f"= {value!r} is not a phase ({', '.join(names)})")
        for key in ("signal", "a", "b"):
            if key in COMPARE_KEYS[kind]:
                _ref(p, item.get(key), topics, f"{w}.{key}")
        if kind == "max_abs_diff":
            schema.number(p, item, "from", w, 0.0, ge=0.0)
        if kind == "work":
            schema.string(p, item, "quantity", w, choices=WORK_QUANTITIES)
            if "workload" not in report:
                p.add(w, "kind 'work' needs a [report] workload table")
    return dict(report)
