"""Scenario files (TOML): FMUs, connections, injected signals, events, phases and checks.

Everything is validated when the file is loaded, and an error names the file and the key, so a
malformed scenario never starts a run. See ``scenarios/fig10.toml`` for the annotated format.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from importlib import resources
from pathlib import Path

from ..errors import ArmcosimError
from ..fmus import KINDS
from . import schema
from .model import ALGORITHMS, MAX_STEPS, NAME_PATTERN, STEP_RANGE, Scenario
from .schema import Problems
from .validators import (
    LOG_KEYS,
    MAX_BASES,
    TOP_KEYS,
    checks_of,
    connections_of,
    events_of,
    fmu_entries,
    injections_of,
    log_of,
    log_problems,
    logged_topics,
    phases_of,
    report_of,
    run_order,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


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



def load(name_or_path: str | Path, check_parameters: bool = True) -> Scenario:
    """Read and check a scenario; every problem in the file is reported at once (ArmcosimError).

    Parameters
    ----------
    name_or_path : str or Path
        A built-in scenario's name (``armcosim scenarios`` lists them) or a TOML file.
    check_parameters : bool
        Also check the FMU parameters' names, types and ranges (``fmus.catalogue``; the
        evaluators, which only read the tables of a finished run, skip it).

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
    topics = logged_topics(Problems(str(sc.path)), sc.fmus, sc.connections, sc.injections, sc.events)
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
    fmus = fmu_entries(p, raw, path.parent)
    order = run_order(p, raw, fmus)
    connections = connections_of(p, raw, fmus)
    injections = injections_of(p, raw, fmus, path.parent)
    names = {inj.name for inj in injections}
    events = events_of(p, raw, fmus, names, duration)
    phases = phases_of(p, raw, duration)
    topics = logged_topics(p, fmus, connections, injections, events)
    checks = checks_of(p, raw, topics, phases)
    report = report_of(p, raw, topics, phases)
    log = log_of(p, raw, topics)
    if check_parameters and not offline:  # names, types and the models' [ranges], in the same pass as the rest
        from ..fmus.catalogue import parameter_problems

        for fmu_name, entry in fmus.items():
            p.items += parameter_problems(entry.model, entry.parameters, f"fmus.{fmu_name}.parameters")
    p.raise_if_any()
    return Scenario(
        name=name, description=description, path=path, duration=duration, step=step, seed=seed,
        algorithm=algorithm, order=order, fmus=fmus, connections=connections, injections=injections,
        events=events, phases=phases, checks=checks, report=report, text=text, bases=used_bases, log=log,
    )


