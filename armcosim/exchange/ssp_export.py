"""A scenario as an SSP 1.0 archive (System Structure and Parameterization): the FMUs, what drives
them as FMUs too (``cosim.sources``: injected signals, connection noise, events and human
operators), every connection and every start value, the design's gains included, so that another
FMI master (libcosim, ecos, FMPy) runs the whole scenario from one file.

What SSP has no place for (the master's algorithm) and what the source FMUs cannot carry (an
operator's tremor) is listed, in the archive and on the terminal. The archive also carries the
scenario it was made from, so that ``armcosim run ARCHIVE.ssp`` checks and reports its run.
"""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, register_namespace, tostring

from fmpy import read_model_description

from ..builder.native import scenario_fmus
from ..cosim.sources import SIGNAL, signal_fmu, with_sources
from ..cosim.start_values import start_values
from ..errors import ArmcosimError
from ..filesystem.writes import replacing
from ..runtime.human import TARGETS
from ..runtime.laws import LAW_NAMES
from ..scenario import Scenario, split_ref

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ARMCOSIM = "urn:armcosim:ssp:1"  # the archive's own annotation: its parameter set, what it cannot carry
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"  # OMSimulator's
# the String parameters with an Integer twin '<name>_code' (its value: the index in these)
STRING_CODES = {"law": LAW_NAMES, "target": TARGETS}
PARAMETER_SET = "scenario"  # the name of every component's parameter set (ecos must be told it)
NOT_CARRIED = "resources/armcosim-not-carried.txt"
SCENARIO_TEXT = "resources/armcosim-scenario.toml"  # the scenario it was made from (its checks, phases)
SCENARIO_BASES = "resources/armcosim-base-"
BASE_UNIT_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# the conventional prefixes: some readers (libcosim's) match the prefixed tag names literally
for _prefix, _uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP), ("armcosim", ARMCOSIM),
                      ("oms", OMS)):
    register_namespace(_prefix, _uri)


@dataclass
class SspExport:
    path: Path
    left_out: list[str] = field(default_factory=list)  # what the archive cannot carry, one line each


def _typed(parent: Element, ns: str, kind: str, value) -> None:
    text = {"Real": lambda v: repr(float(v)), "Integer": lambda v: str(int(v)),
            "Boolean": lambda v: "true" if v else "false", "String": str}[kind](value)
    SubElement(parent, f"{{{ns}}}{kind}", value=text)


# SSP 1.0's types (ssc:Real, ...) for an FMI 3.0 FMU's: SSP 1.0 has FMI 2.0's four
SSP_TYPES = {"Float64": "Real", "Int32": "Integer", "Real": "Real", "Integer": "Integer", "Boolean": "Boolean",
             "String": "String"}


def _array_starts_kept(name: str, md, starts: dict) -> dict:
    """``starts`` without the elements of an FMI 3.0 array (``K1[1]``) that keep the FMU's own start
    value; SSP 1.0's parameter sets hold scalars only, so an array element set to anything else is
    refused with one line."""
    arrays = {v.name: str(v.start or "").split() for v in md.modelVariables if getattr(v, "dimensions", None)}
    if not arrays:
        return starts
    from ..cosim.fmu3_instance import element_places

    places = element_places(md)
    kept = {}
    for var, value in starts.items():
        if var not in places:
            kept[var] = value
            continue
        array, flat = places[var]
        if float(arrays[array][flat]) != float(value):
            raise ArmcosimError(f"{name}.{var} = {value!r}: an element of the FMI 3.0 array {array}, which SSP 1.0's "
                                "parameter sets cannot carry (they hold scalars); export the FMI 2.0 kind (--fmi 2) "
                                "or keep the FMU's own value")
    return kept


def _component(system_elements: Element, name: str, model: str, md, starts: dict, connected: set) -> None:
    """A component with its outputs and its connected inputs (an unconnected input listed in the
    SSD is what fmpy's simulate_ssp miswires) and its start values as the parameter set."""
    comp = SubElement(system_elements, f"{{{SSD}}}Component", name=name, source=f"resources/{model}.fmu",
                      type="application/x-fmu-sharedlibrary")
    connectors = SubElement(comp, f"{{{SSD}}}Connectors")
    for v in md.modelVariables:
        if v.causality == "output" or (v.causality == "input" and v.name in connected):
            c = SubElement(connectors, f"{{{SSD}}}Connector", name=v.name, kind=v.causality)
            attrs = {"unit": v.unit} if SSP_TYPES[v.type] == "Real" and getattr(v, "unit", None) else {}
            SubElement(c, f"{{{SSC}}}{SSP_TYPES[v.type]}", **attrs)
    by_name = {v.name: v for v in md.modelVariables}
    starts = _array_starts_kept(name, md, starts)
    # OMSimulator reads no ssv:String (its binding fails): a String equal to the FMU's own start
    # value is left out, and one with an Integer twin (law -> law_code) is carried as the twin
    starts = {var: value for var, value in starts.items()
              if not (var in by_name and by_name[var].type == "String" and value == by_name[var].start)}
    for var, choices in STRING_CODES.items():
        if var in starts and f"{var}_code" in by_name and starts[var] in choices:
            starts[f"{var}_code"] = choices.index(starts.pop(var))
    if not starts:
        return
    # the type is SSP's default, written out: OMSimulator reads no binding without it
    binding = SubElement(SubElement(comp, f"{{{SSD}}}ParameterBindings"), f"{{{SSD}}}ParameterBinding",
                         type="application/x-ssp-parameter-set")
    pset = SubElement(SubElement(binding, f"{{{SSD}}}ParameterValues"), f"{{{SSV}}}ParameterSet",
                      version="1.0", name=PARAMETER_SET)
    params = SubElement(pset, f"{{{SSV}}}Parameters")
    for var, value in starts.items():
        if var not in by_name:
            raise ArmcosimError(f"{name} ({model}) has no variable {var!r}")
        _typed(SubElement(params, f"{{{SSV}}}Parameter", name=var), SSV, SSP_TYPES[by_name[var].type], value)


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


def _starts(system: Scenario, parameters: dict | None) -> dict:
    """Every component's start values, the events at t = 0 folded in (the later ones are in the
    ArmSignal components' table)."""
    starts, _ = start_values(system, parameters)
    for ev in system.events:
        for key, value in ev.set.items():
            fmu, var = split_ref(key)
            starts[fmu][var] = value
    return starts


def _ssd(scenario: Scenario, starts: dict, models: dict, left_out: list[str]) -> bytes:
    """SystemStructure.ssd: components with connectors and start values, connections, units, step,
    and armcosim's annotation: the parameter set's name, the step, the algorithm and order it was
    made for, and what the archive does not carry."""
    root = Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name=scenario.name)
    system = SubElement(root, f"{{{SSD}}}System", name=scenario.name, description=scenario.description or scenario.name)
    elements = SubElement(system, f"{{{SSD}}}Elements")
    descriptions = []
    connected = {c.target for c in scenario.connections}
    for name in scenario.order:
        model = scenario.fmus[name].model
        md = read_model_description(str(models[model]))
        descriptions.append(md)
        _component(elements, name, model, md, starts[name],
                   {v for ref in connected for e, v in [split_ref(ref)] if e == name})
    connections = SubElement(system, f"{{{SSD}}}Connections")
    for c in scenario.connections:
        (se, sc), (ee, ec) = split_ref(c.source), split_ref(c.target)
        conn = SubElement(connections, f"{{{SSD}}}Connection", startElement=se, startConnector=sc,
                          endElement=ee, endConnector=ec)
        if c.gain != 1.0:
            SubElement(conn, f"{{{SSC}}}LinearTransformation", factor=repr(float(c.gain)), offset="0.0")
    # OMSimulator's system type: a weakly coupled (co-simulation) system on its fixed-step master;
    # without it OMSimulator cannot make the system ("[NewSystem] internal error"). Only its own
    # annotation may stand in the System's Annotations (another type there fails the same way)
    oms = SubElement(SubElement(SubElement(SubElement(system, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                                           type="org.openmodelica"), f"{{{OMS}}}Annotations"),
                     f"{{{OMS}}}SimulationInformation")
    SubElement(oms, f"{{{OMS}}}FixedStepMaster", description="oms-ma", stepSize=repr(scenario.step))
    _units(root, descriptions)
    experiment = SubElement(root, f"{{{SSD}}}DefaultExperiment", startTime="0.0", stopTime=repr(scenario.duration))
    annotations = SubElement(experiment, f"{{{SSD}}}Annotations")
    annotation = SubElement(annotations, f"{{{SSC}}}Annotation", type="com.opensimulationplatform")
    SubElement(SubElement(annotation, f"{{{OSP}}}Algorithm"), f"{{{OSP}}}FixedStepAlgorithm",
               baseStepSize=repr(scenario.step))
    # armcosim's own beside OSP's: OMSimulator refuses Annotations at the root ("wrong xml schema
    # detected"), which the SSP 1.0 schema allows, and reads the DefaultExperiment's
    own = SubElement(annotations, f"{{{SSC}}}Annotation", type="org.armcosim.export")
    export = SubElement(own, f"{{{ARMCOSIM}}}Export", parameterSet=PARAMETER_SET, notCarried=NOT_CARRIED,
                        stepSize=repr(scenario.step), algorithm=scenario.algorithm, order=" ".join(scenario.order),
                        seed=str(scenario.seed), scenario=SCENARIO_TEXT)
    for line in left_out:
        SubElement(export, f"{{{ARMCOSIM}}}NotCarried").text = line
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def write_ssp(scenario: Scenario, path: str | Path, fmu_dir: str | Path | None = None,
              parameters: dict | None = None, seed: int | None = None) -> SspExport:
    """Write a scenario as an SSP archive: its FMUs and, as ArmSignal and ArmOperator components,
    what drives it (injected signals, connection noise, events, human operators), every
    connection and every start value.

    Parameters
    ----------
    scenario : Scenario
        From ``armcosim.scenario.load``.
    path : str or Path
        The archive to write; it must end in ``.ssp``.
    fmu_dir : str or Path, optional
        Folder of the built FMUs; missing or stale ones are built first. Default: the user's FMU
        folder (``$ARMCOSIM_FMUS``, else ``fmus-<version>`` in the user cache folder).
    parameters : dict, optional
        FMU parameters that override the scenario's, as ``{"controller.K3": 4.0}``.
    seed : int, optional
        The seed of the noise the archive carries; the scenario's own by default.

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
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ArmcosimError(f"seed = {seed!r}: must be an integer >= 0")
    system = with_sources(scenario, seed)
    sc = system.scenario
    models = {sc.fmus[name].model: p for name, p in scenario_fmus(sc, fmu_dir).items()}
    starts = _starts(sc, parameters)
    left_out = [*system.left_out, *_not_in_ssp(sc)]
    ssd = _ssd(sc, starts, models, left_out)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="armcosim-ssp-") as tmp:
        if SIGNAL in models:  # its copy in the archive plays this scenario's table
            models[SIGNAL] = signal_fmu(system, models[SIGNAL], Path(tmp) / f"{SIGNAL}.fmu")
        with replacing(path) as part, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            z.writestr(NOT_CARRIED, _not_carried_text(sc, left_out))
            z.writestr(SCENARIO_TEXT, scenario.text)
            for name, text in scenario.bases.items():
                z.writestr(f"{SCENARIO_BASES}{name}", text)
            for model in sorted({sc.fmus[n].model for n in sc.order}):
                z.write(models[model], f"resources/{model}.fmu")
    return SspExport(path, left_out)


def _not_in_ssp(system: Scenario) -> list[str]:
    """What SSP 1.0 itself has no place for: the algorithm (the step is in OSP's annotation)."""
    if system.algorithm == "gauss-seidel":
        return ["the Gauss-Seidel order (SSP names no algorithm): libcosim and ecos step every FMU on the outputs "
                "of the step before (armcosim's 'jacobi'); `armcosim run` of this archive uses the order "
                "in the armcosim annotation"]
    return []


def _not_carried_text(system: Scenario, left_out: list[str]) -> str:
    head = (f"How to run this archive of {system.name} in another master: every start value is in the "
            f"parameter set '{PARAMETER_SET}' (ecos: init(parameter_set='{PARAMETER_SET}')); the communication "
            f"step is {system.step!r} s (libcosim reads it from the OSP annotation; give it to ecos and to "
            f"fmpy); the run lasts {system.duration!r} s.")
    lines = [head, "", *left_out] if left_out else [head, "", "Nothing else is left out."]
    return "".join(f"{line}\n" for line in lines)
