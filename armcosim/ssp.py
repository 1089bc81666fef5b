"""A scenario as an SSP 1.0 archive (System Structure and Parameterization): the FMUs, their
connections and every start value, the design's gains included, so that another FMI tool
(libcosim, OMSimulator, ...) loads the configured system from one file.

SSP describes structure, not test equipment: injected signals (human torque, disturbance, noise),
noise on connections, events after the start and the master's algorithm are not in the archive;
``write_ssp`` lists them. A constant injected signal and an event at t = 0 become start values.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, register_namespace, tostring

from fmpy import read_model_description

from .cosim.start_values import start_values
from .errors import ArmcosimError
from .files import replacing
from .native_build import scenario_fmus
from .scenario import Scenario, split_ref

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ARMCOSIM = "urn:armcosim:ssp:1"  # the archive's own annotation: its parameter set, what it cannot carry
PARAMETER_SET = "scenario"  # the name of every component's parameter set (ecos must be told it)
NOT_CARRIED = "resources/armcosim-not-carried.txt"
BASE_UNIT_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# the conventional prefixes: some readers (libcosim's) match the prefixed tag names literally
for _prefix, _uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP), ("armcosim", ARMCOSIM)):
    register_namespace(_prefix, _uri)


@dataclass
class SspExport:
    path: Path
    left_out: list[str] = field(default_factory=list)  # what the archive cannot carry, one line each


def _constant(inj) -> float | None:
    """The value of an injection that is one constant term for the whole run, else None."""
    if len(inj.terms) != 1 or inj.operator or inj.rate_target:
        return None
    term = inj.terms[0]
    whole_run = "start" not in term.spec and "stop" not in term.spec
    return float(term.spec["value"]) if term.kind == "constant" and whole_run else None


def _typed(parent: Element, ns: str, kind: str, value) -> None:
    text = {"Real": lambda v: repr(float(v)), "Integer": lambda v: str(int(v)),
            "Boolean": lambda v: "true" if v else "false", "String": str}[kind](value)
    SubElement(parent, f"{{{ns}}}{kind}", value=text)


def _component(system_elements: Element, name: str, model: str, md, starts: dict) -> None:
    comp = SubElement(system_elements, f"{{{SSD}}}Component", name=name, source=f"resources/{model}.fmu",
                      type="application/x-fmu-sharedlibrary")
    connectors = SubElement(comp, f"{{{SSD}}}Connectors")
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            c = SubElement(connectors, f"{{{SSD}}}Connector", name=v.name, kind=v.causality)
            attrs = {"unit": v.unit} if v.type == "Real" and getattr(v, "unit", None) else {}
            SubElement(c, f"{{{SSC}}}{v.type}", **attrs)
    if not starts:
        return
    by_name = {v.name: v for v in md.modelVariables}
    binding = SubElement(SubElement(comp, f"{{{SSD}}}ParameterBindings"), f"{{{SSD}}}ParameterBinding")
    pset = SubElement(SubElement(binding, f"{{{SSD}}}ParameterValues"), f"{{{SSV}}}ParameterSet",
                      version="1.0", name=PARAMETER_SET)
    params = SubElement(pset, f"{{{SSV}}}Parameters")
    for var, value in starts.items():
        if var not in by_name:
            raise ArmcosimError(f"{name} ({model}) has no variable {var!r}")
        _typed(SubElement(params, f"{{{SSV}}}Parameter", name=var), SSV, by_name[var].type, value)


def _units(root: Element, descriptions: list) -> None:
    units = {u.name: u for md in descriptions for u in md.unitDefinitions}
    if not units:
        return
    node = SubElement(root, f"{{{SSD}}}Units")
    for name, unit in sorted(units.items()):
        u = SubElement(node, f"{{{SSC}}}Unit", name=name)
        base = unit.baseUnit
        exps = {f: str(getattr(base, f)) for f in BASE_UNIT_FIELDS if base and getattr(base, f)}
        SubElement(u, f"{{{SSC}}}BaseUnit", **exps)


def _starts_and_gaps(scenario: Scenario, parameters: dict | None) -> tuple[dict, list[str]]:
    """Every FMU's start values (constant signals and events at t = 0 folded in), and what SSP cannot
    carry, one line each."""
    starts, _ = start_values(scenario, parameters)
    left_out = []
    for inj in scenario.injections:
        value = _constant(inj)
        touched = any(inj.name in ev.enable or inj.name in ev.disable for ev in scenario.events)
        if value is not None and inj.enabled and not touched:
            fmu, var = split_ref(inj.target)
            starts[fmu][var] = value
        else:
            left_out.append(f"injected signal {inj.name!r} into {inj.target} (drive it in the receiving tool)")
    for ev in scenario.events:
        if ev.time == 0.0:
            for key, value in ev.set.items():
                fmu, var = split_ref(key)
                starts[fmu][var] = value
        elif ev.set or ev.enable or ev.disable:
            what = [f"set {ev.set}"] * bool(ev.set) + [f"enable {ev.enable}"] * bool(ev.enable) + \
                [f"disable {ev.disable}"] * bool(ev.disable)
            left_out.append(f"event at t = {ev.time:g} s: {', '.join(what)}")
    for c in scenario.connections:
        if c.noise_psd > 0:
            left_out.append(f"noise on {c.source} -> {c.target} (PSD {c.noise_psd:g})")
    if scenario.algorithm == "gauss-seidel":
        left_out.append("the Gauss-Seidel order: SSP names no algorithm, and libcosim's fixed-step one "
                        "steps every FMU on the outputs of the step before (armcosim's 'jacobi')")
    return starts, left_out


def _ssd(scenario: Scenario, starts: dict, models: dict, left_out: list[str]) -> bytes:
    """SystemStructure.ssd: components with connectors and start values, connections, units, step,
    and armcosim's annotation: the parameter set's name and what the archive does not carry."""
    root = Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name=scenario.name)
    system = SubElement(root, f"{{{SSD}}}System", name=scenario.name, description=scenario.description or scenario.name)
    elements = SubElement(system, f"{{{SSD}}}Elements")
    descriptions = []
    for name in scenario.order:
        model = scenario.fmus[name].model
        md = read_model_description(str(models[model]))
        descriptions.append(md)
        _component(elements, name, model, md, starts[name])
    connections = SubElement(system, f"{{{SSD}}}Connections")
    for c in scenario.connections:
        (se, sc), (ee, ec) = split_ref(c.source), split_ref(c.target)
        conn = SubElement(connections, f"{{{SSD}}}Connection", startElement=se, startConnector=sc,
                          endElement=ee, endConnector=ec)
        if c.gain != 1.0:
            SubElement(conn, f"{{{SSC}}}LinearTransformation", factor=repr(float(c.gain)), offset="0.0")
    _units(root, descriptions)
    experiment = SubElement(root, f"{{{SSD}}}DefaultExperiment", startTime="0.0", stopTime=repr(scenario.duration))
    annotation = SubElement(SubElement(experiment, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                            type="com.opensimulationplatform")
    SubElement(SubElement(annotation, f"{{{OSP}}}Algorithm"), f"{{{OSP}}}FixedStepAlgorithm",
               baseStepSize=repr(scenario.step))
    own = SubElement(SubElement(root, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation", type="org.armcosim.export")
    export = SubElement(own, f"{{{ARMCOSIM}}}Export", parameterSet=PARAMETER_SET, notCarried=NOT_CARRIED)
    for line in left_out:
        SubElement(export, f"{{{ARMCOSIM}}}NotCarried").text = line
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def write_ssp(scenario: Scenario, path: str | Path, fmu_dir: str | Path = "fmus",
              parameters: dict | None = None) -> SspExport:
    """Write a scenario as an SSP archive (SSD, the FMUs, start values as an SSV).

    Parameters
    ----------
    scenario : Scenario
        From ``armcosim.scenario.load``.
    path : str or Path
        The archive to write; it must end in ``.ssp``.
    fmu_dir : str or Path
        Folder of the built FMUs; missing or stale ones are built first.
    parameters : dict, optional
        FMU parameters that override the scenario's, as ``{"controller.K3": 4.0}``.

    Returns
    -------
    SspExport
        The archive's path and what SSP could not carry.
    """
    path = Path(path)
    if path.suffix != ".ssp":
        raise ArmcosimError(f"output {path}: an SSP archive must end in .ssp")
    kinds: dict[str, str] = {}
    for entry in scenario.fmus.values():  # an archive holds one FMU per model: of one kind
        if kinds.setdefault(entry.model, entry.kind) != entry.kind:
            raise ArmcosimError(f"{scenario.path}: {entry.model} runs as both kinds; an SSP archive holds one FMU "
                                "per model (give its entries one kind)")
    models = {scenario.fmus[name].model: path for name, path in scenario_fmus(scenario, fmu_dir).items()}
    starts, left_out = _starts_and_gaps(scenario, parameters)
    ssd = _ssd(scenario, starts, models, left_out)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as part, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr(NOT_CARRIED, "".join(f"{line}\n" for line in [
            f"What this archive of {scenario.name} does not carry (armcosim's master drives it; another "
            "master must be given it). Every component's start values are in the parameter set "
            f"'{PARAMETER_SET}' (ecos: name it when initialising).", "", *left_out]))
        for model in sorted({scenario.fmus[n].model for n in scenario.order}):
            z.write(models[model], f"resources/{model}.fmu")
    return SspExport(path, left_out)
