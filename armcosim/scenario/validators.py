"""The checks of a scenario file's parts, each recording its problems in a ``Problems`` list (so a
file's every problem comes in one pass) and returning the objects of ``model``: FMUs, designs,
order, connections, injected signals, events, phases, checks, report and log selection."""

from __future__ import annotations

import math
import re
from pathlib import Path

from ..errors import ArmcosimError
from ..fmus import DEFAULT_KIND, KINDS
from . import schema
from .model import MODELS, NAME_PATTERN, RESERVED_CHANNEL, Connection, Event, FmuEntry, Injection
from .schema import Problems
from .signals import parse_terms

TOP_KEYS = ("base", "name", "description", "duration", "step", "seed", "algorithm", "order", "fmus", "connections",
            "inputs", "events", "phases", "checks", "report", "log")
LOG_KEYS = ("channels", "every")
MAX_BASES = 8  # a chain of bases longer than this is surely a mistake
DESIGN_KEYS = ("file", "plant", "ratios", "desired", "lqg", "feedforward", "regulator", "nf", "gamma2", "seed")
CHECK_KEYS = ("error", "torque", "settle", "max_error", "max_torque", "theta_bound", "passivity_tolerance",
              "passivity_phases", "admittance_gap_db", "identify_settle", "port_torque", "port_velocity",
              "port_angle", "md", "kd", "torque_outputs", "angle_outputs")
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


def logged_topics(p: Problems, fmus: dict, connections: list, injections: list, events: list) -> dict:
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



def fmu_entries(p: Problems, raw: dict, base_dir: Path) -> dict[str, FmuEntry]:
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


def run_order(p: Problems, raw: dict, fmus: dict) -> list[str]:
    default = ([n for n, f in fmus.items() if f.model == "ArmController"]
               + [n for n, f in fmus.items() if f.model != "ArmController"])
    if "order" not in raw:
        return default
    order = schema.array(p, raw, "order", "")
    if isinstance(raw["order"], list) and sorted(map(str, order)) != sorted({*fmus, *p.unresolved}):
        p.add("order", f"= {schema.describe(order)} must list every FMU once ({', '.join(fmus)})")
        return default
    return list(order)


def connections_of(p: Problems, raw: dict, fmus: dict) -> list[Connection]:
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


def injections_of(p: Problems, raw: dict, fmus: dict, base_dir: Path) -> list[Injection]:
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


def events_of(p: Problems, raw: dict, fmus: dict, names: set[str], duration: float) -> list[Event]:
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


def phases_of(p: Problems, raw: dict, duration: float) -> list[dict]:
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


def checks_of(p: Problems, raw: dict, topics: list[str], phases: list[dict]) -> dict:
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


def log_of(p: Problems, raw: dict, topics: dict) -> dict:
    table = schema.table(p, raw, "log", "")
    schema.keys(p, table, LOG_KEYS, "log")
    for where, why in log_problems(table, topics):
        p.add(where, why)
    return {k: table[k] for k in LOG_KEYS if k in table}


def report_of(p: Problems, raw: dict, topics: list[str], phases: list[dict]) -> dict:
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
