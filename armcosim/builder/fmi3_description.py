"""The FMI 3.0 interface of a native FMU, made mechanically from its FMI 2.0 modelDescription.

One interface, two versions: the FMI 2.0 description (itself the pythonfmu FMU's) stays the source
of truth, and this module rewrites it as FMI 3.0. What changes is only what FMI 3.0 expresses
better: the scalar elements ``K1[1]``, ``Af[2,3]``, ... of a matrix become one array variable with
``<Dimension>`` elements (row-major, the value reference of its first element); the types are
``Float64``, ``Int32``, ``Boolean`` and ``String``; time is the independent variable; the model
structure names value references, not indices; the sources are declared in
``buildDescription.xml``. The C side gets the same grouping as a table (``model_vars3_table``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from xml.etree import ElementTree as ET

TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_ELEMENT = re.compile(r"^(?P<base>[A-Za-z_]\w*)\[(?P<index>\d+(?:,\d+)*)\]$")
_ENTRY = re.compile(r",\s*entry \d+(?:,\s*\d+)*$")  # "…, entry 3": one element's description
COPIED = ("causality", "variability", "initial", "description")
NUMERIC = ("unit", "displayUnit", "min", "max", "nominal", "declaredType")


@dataclass
class Variable3:
    """One FMI 3.0 variable: a scalar of the FMI 2.0 interface, or an array of its elements."""

    name: str
    type: str  # the FMI 2.0 type: Real, Integer, Boolean, String
    attributes: dict[str, str]
    type_attributes: dict[str, str]
    starts: list[str | None] = field(default_factory=list)
    elements: list[int] = field(default_factory=list)  # the FMI 2.0 value references, row-major
    dimensions: list[int] = field(default_factory=list)  # [] for a scalar

    @property
    def value_reference(self) -> int:
        return self.elements[0]


def _scalars(root: ET.Element) -> list[tuple[ET.Element, ET.Element]]:
    kinds = set(TYPES)
    return [(sv, next(child for child in sv if child.tag in kinds)) for sv in root.iter("ScalarVariable")]


def variables(root: ET.Element) -> list[Variable3]:
    """The FMI 3.0 variables of an FMI 2.0 description, in its order (an array where its first
    element was). Elements are grouped when they have one base name, one type, causality and
    variability, and fill their dimensions in row-major order; anything else stays scalar."""
    out: list[Variable3] = []
    groups: dict[str, Variable3] = {}
    indices: dict[str, list[tuple[int, ...]]] = {}
    for sv, typed in _scalars(root):
        name, vr = sv.get("name"), int(sv.get("valueReference"))
        attributes = {k: sv.get(k) for k in COPIED if sv.get(k) is not None}
        numeric = {k: typed.get(k) for k in NUMERIC if typed.get(k) is not None}
        match = _ELEMENT.match(name)
        if match:
            base, index = match["base"], tuple(int(i) for i in match["index"].split(","))
            group = groups.get(base)
            if group is None:
                if "description" in attributes:
                    attributes["description"] = _ENTRY.sub("", attributes["description"])
                group = groups[base] = Variable3(base, typed.tag, attributes, numeric)
                indices[base] = []
                out.append(group)
            group.elements.append(vr)
            group.starts.append(typed.get("start"))
            indices[base].append(index)
            continue
        out.append(Variable3(name, typed.tag, attributes, numeric, [typed.get("start")], [vr]))
    for base, group in groups.items():
        group.dimensions = _dimensions(indices[base])
    return [part for v in out for part in (_split(v, indices[v.name]) if groups.get(v.name) is v else [v])]


def _dimensions(index: list[tuple[int, ...]]) -> list[int]:
    """The dimensions the indices fill, row-major from 1; [] when they do not."""
    rank = {len(i) for i in index}
    if len(rank) != 1:
        return []
    sizes = [max(i[d] for i in index) for d in range(rank.pop())]
    expected = [()]
    for size in sizes:
        expected = [e + (k,) for e in expected for k in range(1, size + 1)]
    return sizes if index == expected else []


def _split(group: Variable3, index: list[tuple[int, ...]]) -> list[Variable3]:
    """An array, or, where its elements do not fill dimensions, the elements as scalars."""
    if group.dimensions:
        return [group]
    names = [f"{group.name}[{','.join(map(str, i))}]" for i in index]
    return [Variable3(n, group.type, dict(group.attributes), dict(group.type_attributes), [s], [vr])
            for n, s, vr in zip(names, group.starts, group.elements, strict=True)]


def time_reference(vars3: list[Variable3]) -> int:
    """The value reference of time: one past the largest of the FMI 2.0 interface."""
    return max(vr for v in vars3 for vr in v.elements) + 1


def _start(var: Variable3) -> str | None:
    if all(s is None for s in var.starts):
        return None
    if var.type == "Boolean":
        return " ".join("true" if s in ("true", "1") else "false" for s in var.starts)
    return " ".join(s or "0" for s in var.starts)


def model_description(root: ET.Element, token: str, identifier: str) -> bytes:
    """``modelDescription.xml`` of FMI 3.0 for the FMI 2.0 description ``root``."""
    vars3 = variables(root)
    by_element = {vr: v.value_reference for v in vars3 for vr in v.elements}
    index_to_vr = {i + 1: int(sv.get("valueReference")) for i, (sv, _) in enumerate(_scalars(root))}
    md = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": root.get("modelName"), "instantiationToken": token,
        **{k: root.get(k) for k in ("description", "author", "version", "copyright", "license")
           if root.get(k) is not None},
        "generationTool": "armcosim (native C, FMI 3.0)",
        "generationDateAndTime": root.get("generationDateAndTime") or "",
        "variableNamingConvention": "structured"})
    ET.SubElement(md, "CoSimulation", {
        "modelIdentifier": identifier, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false", "providesEvaluateDiscreteStates": "false"})
    units = root.find("UnitDefinitions")
    if units is not None:
        md.append(units)
    categories = ET.SubElement(md, "LogCategories")
    ET.SubElement(categories, "Category", name="logError", description="errors: a refused call or value")
    ET.SubElement(categories, "Category", name="logAll", description="every message")
    experiment = root.find("DefaultExperiment")
    if experiment is not None:
        md.append(experiment)
    variables_element = ET.SubElement(md, "ModelVariables")
    time_attributes = {"name": "time", "valueReference": str(time_reference(vars3)), "causality": "independent",
                       "variability": "continuous", "description": "simulation time"}
    if units is not None and any(u.get("name") == "s" for u in units):
        time_attributes["unit"] = "s"
    ET.SubElement(variables_element, "Float64", time_attributes)
    for var in vars3:
        element = ET.SubElement(variables_element, TYPES[var.type],
                                {"name": var.name, "valueReference": str(var.value_reference), **var.attributes})
        if var.type in ("Real", "Integer"):
            element.attrib.update({k: v for k, v in var.type_attributes.items() if k != "declaredType"})
        start = _start(var)
        if var.type == "String":
            for value in var.starts:
                if value is not None:
                    ET.SubElement(element, "Start", value=value)
        elif start is not None:
            element.set("start", start)
        for size in var.dimensions:
            ET.SubElement(element, "Dimension", start=str(size))
    structure = ET.SubElement(md, "ModelStructure")
    for unknown in root.iterfind("ModelStructure/Outputs/Unknown"):
        attributes = {"valueReference": str(by_element[index_to_vr[int(unknown.get("index"))]])}
        if unknown.get("dependencies") is not None:
            deps = dict.fromkeys(by_element[index_to_vr[int(i)]] for i in unknown.get("dependencies").split())
            attributes["dependencies"] = " ".join(map(str, deps))
        ET.SubElement(structure, "Output", attributes)
    for var in vars3:
        if var.attributes.get("causality") == "output" and var.attributes.get("initial") in ("approx", "calculated"):
            ET.SubElement(structure, "InitialUnknown", valueReference=str(var.value_reference))
    ET.indent(md, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(md)


def build_description(identifier: str, c_sources: list[str], defines: list[str]) -> bytes:
    """``sources/buildDescription.xml``: how another tool compiles ``sources/`` (FMI 3.0 section
    2.5.2), with the definitions armcosim's own build uses."""
    md = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(md, "BuildConfiguration", modelIdentifier=identifier)
    files = ET.SubElement(config, "SourceFileSet", language="C99")
    for name in c_sources:
        ET.SubElement(files, "SourceFile", name=name)
    for name in defines:
        ET.SubElement(files, "PreprocessorDefinition", name=name, value="1")
    ET.SubElement(files, "IncludeDirectory", name=".")
    ET.SubElement(config, "Library", name="m")
    ET.indent(md, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(md)


def model_vars3_table(root: ET.Element) -> str:
    """The C table of the FMI 3.0 variables (core.h's Fmi3Var), for the FMI 3.0 layer (fmi3.c)."""
    kinds = {"Real": "KIND_REAL", "Integer": "KIND_INTEGER", "Boolean": "KIND_BOOLEAN", "String": "KIND_STRING"}
    causes = {"parameter": "CAUS_PARAMETER", "input": "CAUS_INPUT", "output": "CAUS_OUTPUT"}
    vars3 = variables(root)
    lines = ['#include "core.h"']
    rows = []
    for i, var in enumerate(vars3):
        lines.append(f"static const ValueRef ELEMENTS_{i}[] = {{{', '.join(f'{vr}u' for vr in var.elements)}}};")
        name = '"' + var.name.replace("\\", "\\\\").replace('"', '\\"') + '"'
        rows.append(f"    {{{var.value_reference}u, {kinds[var.type]}, "
                    f"{causes.get(var.attributes.get('causality'), 'CAUS_OTHER')}, {name}, "
                    f"{len(var.elements)}, ELEMENTS_{i}}},")
    index = [-1] * (time_reference(vars3) + 1)  # value reference -> row of MODEL_VARS3: O(1) per call
    for i, var in enumerate(vars3):
        index[var.value_reference] = i
    lines += ["const Fmi3Var MODEL_VARS3[] = {", *rows, "};",
              "const size_t MODEL_NVARS3 = sizeof MODEL_VARS3 / sizeof MODEL_VARS3[0];",
              f"const int MODEL_VARS3_INDEX[] = {{{', '.join(map(str, index))}}};",
              "const size_t MODEL_NINDEX3 = sizeof MODEL_VARS3_INDEX / sizeof MODEL_VARS3_INDEX[0];",
              f"const ValueRef MODEL_TIME_VR = {time_reference(vars3)}u;", ""]
    return "\n".join(lines)
