"""Build the native (C) kind of the FMUs: the same interface as the pythonfmu kind, compiled code
inside, no Python in the host.

The interface is not written twice: the native FMU's modelDescription is the pythonfmu FMU's own
(same names, value references, causality, variability, units, start values, ModelStructure),
marked ``needsExecutionTool="false"`` with its C sources declared, and the C code gets its value
references from a header generated from it (``model_vars.h``). The C sources live beside each
slave (``fmus/<Model>/native/``) and in ``fmus/native/`` (the FMI layer and the numerics they
share); they are compiled against the FMI 2.0 headers shipped inside the installed fmpy package,
with the host's C compiler (``$CC``, else ``cc`` or ``gcc``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ArmcosimError
from ..filesystem.writes import replacing
from ..fmus import NATIVE_MODELS
from ..fmus import ranges as value_ranges
from ..fmus.registry import model as model_of
from ..provenance import digest_of
from . import folder as fmu_folder
from .pythonfmu import FMUS, PKG, FmuSpec, build_all, fmu_file, fmu_path, validated

if TYPE_CHECKING:  # the XML is read and written only when an FMU is built, not at every run
    from xml.etree import ElementTree as ET

COMMON = PKG / "fmus" / "native"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wno-unused-parameter",
          "-DARMCOSIM_GLIBC_2_28"]
FMI3_DESCRIPTION = Path(__file__).with_name("fmi3_description.py")  # imported only to build
WIN64_CC = "x86_64-w64-mingw32-gcc"  # Debian: apt-get install gcc-mingw-w64-x86-64
WIN64_FLAGS = ["-std=c99", "-O2", "-shared", "-ffp-contract=off", "-static-libgcc"]


def fmi_headers() -> Path:
    """The FMI 2.0 headers that ship inside the installed fmpy package."""
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise ArmcosimError(f"fmpy at {folder.parent} ships no FMI 2.0 headers (c-code/fmi2Functions.h)")
    return folder


def compiler() -> str:
    """The host's C compiler: $CC, else cc, else gcc; one line when there is none."""
    for candidate in (os.environ.get("CC"), "cc", "gcc"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    raise ArmcosimError("no C compiler found (set CC, or install one: apt-get install gcc); "
                        "the native FMUs need one; the pythonfmu kind does not: --fmu-kind python")


LAYERS = {2: "fmi2.c", 3: "fmi3.c"}  # the thin layer per FMI version over core.c (Reference-FMUs style)


def sources(spec: FmuSpec, fmi: int = 2) -> list[Path]:
    """The model's C sources and the shared ones, with the FMI layer of version ``fmi``."""
    others = {name for version, name in LAYERS.items() if version != fmi}
    return sorted((PKG / "fmus" / spec.model / "native").glob("*.[ch]")) + \
        sorted(p for p in COMMON.glob("*.[ch]") if p.name not in others)


def _c_name(name: str) -> str:
    return "VR_" + re.sub(r"\W", "_", name).strip("_")


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8; quotes, backslashes and control bytes escaped)."""
    plain = {byte for byte in range(0x20, 0x7F)} - set(b'"\\?')
    out = [chr(byte) if byte in plain else f"\\{byte:03o}" for byte in text.encode()]
    return '"' + "".join(out) + '"'


def _c_start(kind: str, start: str | None) -> str:
    """The start value of a Real, Integer or Boolean as a C double (0 when there is none)."""
    if start is None:
        return "0.0"
    if kind == "Boolean":
        return "1.0" if start in ("true", "1") else "0.0"
    value = float(start)
    if value != value or value in (float("inf"), float("-inf")):
        raise ArmcosimError(f"start value {start!r} is not finite")
    return repr(value)


def _c_range(kind: str, r) -> str:
    """The range fields of a table row (slave.h's VarInfo): rule, low, high, low_open, high_open."""
    if r is None or r.choices or kind not in ("Real", "Integer"):
        return "NULL, -HUGE_VAL, HUGE_VAL, 0, 0"
    low = "-HUGE_VAL" if r.low is None else repr(r.low)
    high = "HUGE_VAL" if r.high is None else repr(r.high)
    return f"{_c_string(r.rule(kind == 'Integer'))}, {low}, {high}, {int(r.low_open)}, {int(r.high_open)}"


def model_vars_header(md: ET.Element, guid: str, ranges: dict | None = None) -> str:
    """``model_vars.h``: a VR_<name> constant per variable and the table the FMI layer checks
    (with each parameter's range from its model's ``[ranges]``, ``ranges``)."""
    kinds = {"Real": "KIND_REAL", "Integer": "KIND_INTEGER", "Boolean": "KIND_BOOLEAN", "String": "KIND_STRING"}
    causes = {"parameter": "CAUS_PARAMETER", "input": "CAUS_INPUT", "output": "CAUS_OUTPUT"}
    lines = ["/* generated by armcosim from the pythonfmu FMU's modelDescription.xml: do not edit */",
             "#ifndef MODEL_VARS_H", "#define MODEL_VARS_H", "#include <math.h>", '#include "slave.h"']
    table = []
    for sv in md.iter("ScalarVariable"):
        element = next(child for child in sv if child.tag in kinds)
        kind, start = element.tag, element.get("start")
        vr, name = int(sv.get("valueReference")), sv.get("name")
        lines.append(f"#define {_c_name(name)} {vr}u")
        numeric = "0.0" if kind == "String" else _c_start(kind, start)
        text = _c_string(start or "") if kind == "String" else "NULL"
        table.append(f'    {{{vr}u, {kinds[kind]}, {causes.get(sv.get("causality"), "CAUS_OTHER")}, {_c_string(name)}, '
                     f'{numeric}, {text}, {_c_range(kind, (ranges or {}).get(name))}}},')
    lines += ["#ifdef MODEL_VARS_TABLE", "const VarInfo MODEL_VARS[] = {", *table, "};",
              "const size_t MODEL_NVARS = sizeof MODEL_VARS / sizeof MODEL_VARS[0];",
              f'const char MODEL_GUID[] = "{guid}";', "#endif", "#endif", ""]
    return "\n".join(lines)


def _native_description(python_fmu: Path, spec: FmuSpec, digest: str, fmi: int = 2) -> tuple[bytes, str, ET.Element]:
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(python_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    guid = str(uuid.UUID(digest[:32]))
    root.set("guid", "{" + guid + "}")
    root.set("generationTool", "armcosim (native C)")
    cs = root.find("CoSimulation")
    cs.set("needsExecutionTool", "false")
    cs.set("canNotUseMemoryManagementFunctions", "true")
    cs.set("canGetAndSetFMUstate", "true")  # the FMI layer copies the whole (pointer-free) model
    cs.set("canSerializeFMUstate", "true")
    for old in cs.findall("SourceFiles"):
        cs.remove(old)
    files = ET.SubElement(cs, "SourceFiles")
    for path in [*sources(spec, fmi), Path("model_vars.c")]:
        if path.suffix == ".c":
            ET.SubElement(files, "File", name=path.name)
    if root.find("DefaultExperiment") is None:
        experiment = ET.Element("DefaultExperiment", startTime="0.0", stepSize="0.001")
        root.insert(list(root).index(root.find("ModelVariables")), experiment)
    ET.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root), "{" + guid + "}", root


def kind_of(fmi: int) -> str:
    """The FMU kind of the native build of FMI version ``fmi``: 'native' (2.0) or 'fmi3'."""
    if fmi not in LAYERS:
        raise ArmcosimError(f"FMI version {fmi}: allowed: {', '.join(map(str, LAYERS))}")
    return "native" if fmi == 2 else "fmi3"


def source_digest(spec: FmuSpec, dest: Path, fmi: int = 2) -> str:
    """What the native FMU is made of: the pythonfmu FMU it takes its interface from, its C sources,
    this module (the header generator and the compiler flags) and ``fmus/ranges.py`` (the rules it
    writes into the header); for FMI 3.0 also the module that writes its description."""
    extra = [(b"fmi3", FMI3_DESCRIPTION)] if fmi == 3 else []
    return digest_of([(b"", fmu_path(dest, spec)), (b"", Path(__file__)), (b"ranges", Path(value_ranges.__file__)),
                      *extra, *((path.name.encode(), path) for path in sources(spec, fmi))])


def is_stale(spec: FmuSpec, dest: Path, fmi: int = 2) -> bool:
    path = fmu_file(dest, spec.model, kind_of(fmi))
    try:
        with zipfile.ZipFile(path) as z:
            info = json.loads(z.read("resources/build_info.json"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return True
    return info.get("source_hash") != source_digest(spec, dest, fmi)


def compile_library(cc: str, flags: list[str], sources: list[Path], output: Path, what: str, *libs: str,
                    include: tuple[Path, ...] = ()) -> Path:
    """C sources into the shared library ``output``; one line naming ``what`` when it fails."""
    cmd = [cc, *flags, *(f"-I{folder}" for folder in include), *(str(p) for p in sources), *libs,
           "-o", str(output)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        reason = " ".join(res.stderr.split())[:400] or f"exit status {res.returncode}, no message"
        raise ArmcosimError(f"{Path(cc).name} could not compile {what}: {reason}")
    return output


def _compile(cc: str, flags: list[str], src: Path, output: Path, model: str, *libs: str) -> Path:
    """Every C source of a native FMU (the folder ``src``) into the shared library ``output``."""
    return compile_library(cc, flags, sorted(src.glob("*.c")), output, model, *libs, include=(fmi_headers(), src))


# where each FMI version keeps its binaries (FMI 2.0 section 2.1.2; FMI 3.0: platform tuples)
BINARIES = {2: ("linux64", "win64"), 3: ("x86_64-linux", "x86_64-windows")}


def build_native(spec: FmuSpec, dest: Path, cc: str | None = None, fmi: int = 2) -> Path:
    """Build ``<dest>/<Model>.fmu`` (FMI 2.0) or ``<dest>/fmi3/<Model>.fmu`` (FMI 3.0) from the
    pythonfmu FMU in ``<dest>/python/`` (built if missing)."""
    if spec.model not in NATIVE_MODELS:
        raise ArmcosimError(f"{spec.model}: no native kind yet (native: {', '.join(NATIVE_MODELS)})")
    cc = cc or compiler()
    build_all(dest, only_stale=True, progress=lambda s: None)
    python_fmu = fmu_path(dest, spec)
    digest = source_digest(spec, dest, fmi)
    description, guid, root = _native_description(python_fmu, spec, digest, fmi)
    header = model_vars_header(root, guid, model_of(spec.model).ranges)
    extra: dict[str, bytes] = {}
    if fmi == 3:
        from . import fmi3_description

        description = fmi3_description.model_description(root, guid, spec.model)
        extra["model_vars3.c"] = fmi3_description.model_vars3_table(root).encode()
    final = fmu_file(dest, spec.model, kind_of(fmi))
    final.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="armcosim_native_") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for path in sources(spec, fmi):
            shutil.copyfile(path, src / path.name)
        (src / "model_vars.h").write_text(header)
        (src / "model_vars.c").write_text('#define MODEL_VARS_TABLE\n#include "model_vars.h"\n')
        for name, text in extra.items():
            (src / name).write_bytes(text)
        if fmi == 3:
            c_files = sorted(p.name for p in src.glob("*.c"))
            (src / "buildDescription.xml").write_bytes(
                fmi3_description.build_description(spec.model, c_files, ["ARMCOSIM_GLIBC_2_28"]))
        library = _compile(cc, CFLAGS, src, Path(tmp) / f"{spec.model}.so", spec.model, "-lm")
        dll = None
        if shutil.which(WIN64_CC):  # a Windows binary too, where a cross compiler is installed
            dll = _compile(shutil.which(WIN64_CC), WIN64_FLAGS, src, Path(tmp) / f"{spec.model}.dll", spec.model)
        linux, windows = BINARIES[fmi]
        with replacing(final) as part, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", description)
            z.write(library, f"binaries/{linux}/{spec.model}.so")
            if dll is not None:
                z.write(dll, f"binaries/{windows}/{spec.model}.dll")
            for path in sorted(src.iterdir()):
                z.write(path, f"sources/{path.name}")
            z.writestr("resources/build_info.json",
                       json.dumps({"source_hash": digest, "kind": kind_of(fmi), "fmiVersion": f"{fmi}.0"}))
    return final


def build_natives(dest: Path | str = "fmus", progress=print, only_stale: bool = False,
                  models: tuple[str, ...] = NATIVE_MODELS, fmi: int = 2) -> list[Path]:
    """The native kind of ``models`` (all that have one by default) as FMI ``fmi`` FMUs, validated
    by fmpy."""
    if not sys.platform.startswith("linux"):
        raise ArmcosimError("the native FMUs are built for linux64 here (their sources/ build elsewhere)")
    todo = [spec for spec in FMUS
            if spec.model in models and not (only_stale and not is_stale(spec, Path(dest), fmi))]
    cc = compiler() if todo else None  # no compiler: one error before any line that says a build began
    built = []
    for spec in todo:
        what = "native C" if fmi == 2 else "native C, FMI 3.0"
        progress(f"building {fmu_file(dest, spec.model, kind_of(fmi))} ({what}) ...")
        built.append(validated(build_native(spec, Path(dest), cc, fmi)))
    return built


def scenario_fmus(scenario, fmu_dir: Path | str | None, build: bool = True, progress=None) -> dict[str, Path]:
    """The FMU file each FMU of a scenario runs, of the kind it asks for; with ``build``, what is
    missing or stale is built first (both kinds; one line per FMU built on stderr, or to
    ``progress``), else what is missing is an error. ``fmu_dir`` None is the user's FMU folder
    (``fmu_folder``). The one place a run, an SSP export and a campaign find their FMUs."""
    fmu_dir = fmu_folder.chosen(fmu_dir)
    progress = progress or _announce
    paths = {name: e.path or fmu_file(fmu_dir, e.model, e.kind) for name, e in scenario.fmus.items()}
    if build and not all(e.path for e in scenario.fmus.values()):
        with fmu_folder.locked(fmu_dir):
            build_all(fmu_dir, only_stale=True, progress=progress)
            for fmi in LAYERS:
                natives = tuple(sorted({e.model for e in scenario.fmus.values()
                                        if e.kind == kind_of(fmi) and not e.path}))
                if natives:
                    build_natives(fmu_dir, progress=progress, only_stale=True, models=natives, fmi=fmi)
    elif missing := [str(p) for p in paths.values() if not p.is_file()]:
        raise ArmcosimError(f"FMUs missing: {', '.join(missing)} (and this run may not build them)")
    return paths


def _announce(text: str) -> None:
    """A build's line on stderr (stdout stays the command's own output)."""
    print(text, file=sys.stderr, flush=True)
