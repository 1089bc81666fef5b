"""Build the pythonfmu FMUs into ``fmus/``: each slave of ``armcosim/fmus/<Model>/`` with exactly
the part of ``armcosim/runtime/`` that it imports.

pythonfmu FMUs share one Python interpreter per process, so two FMUs that bundled a package of the
same name would silently share (or clash over) one copy. Each FMU therefore carries its runtime
modules as a package named after its role and a hash of its sources (``acs_controller_1a2b3c4d``).
Which modules go in is read from the code: the slave's ``armcosim.runtime`` imports and, from
there, the runtime's own relative imports. The modules are copied unchanged; only the slave's
import statements are pointed at the package, located by the parser, never by a text search.

A short prologue in the slave script takes the FMU's resources folder off the host's ``sys.path``
again (pythonfmu's binary puts it first to import the script) and loads the runtime package by its
location: the host's packages, its own pythonfmu among them, are never shadowed. The same hash,
stored in ``resources/build_info.json``, tells whether an FMU is stale.
"""

from __future__ import annotations

import ast
import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..errors import ArmcosimError
from ..filesystem.writes import replacing
from ..fmus import ranges
from ..fmus.registry import HERE as MODELS_FOLDER
from ..fmus.registry import model as model_of
from ..fmus.registry import models
from ..provenance import digest_of

PKG = Path(__file__).resolve().parent.parent  # the armcosim package (this module is in builder/)
RUNTIME = PKG / "runtime"
RUNTIME_MODULE = "armcosim.runtime"


@dataclass(frozen=True)
class FmuSpec:
    """One FMU: its role (the bundled package's prefix) and model name (its folder in ``fmus/``)."""

    role: str
    model: str

    @property
    def script(self) -> Path:
        """The slave script pythonfmu builds the FMU from."""
        return PKG / "fmus" / self.model / "slave.py"


FMUS = tuple(FmuSpec(m.role, m.name) for m in models())  # every model folder, in its declared order

PROLOGUE = '''
# -- added by 'armcosim build': load the bundled runtime without touching the host's packages --
def _armcosim_bootstrap(package):
    """pythonfmu's binary has just put this FMU's resources folder first on sys.path to import this
    script: take it off again and load the runtime package (and, only if the host has none, the
    bundled pythonfmu) by location, so the host's own packages keep their priority."""
    import importlib.util
    import os
    import sys

    found = [p for p in sys.path if isinstance(p, str) and os.path.isdir(os.path.join(p, package))]
    # an unpacked FMU's resources folder (pythonfmu's builder, which also imports this script, keeps its own)
    sys.path[:] = [p for p in sys.path if not (p in found and os.path.isfile(os.path.join(p, "slavemodule.txt")))]

    def load(name, folder):
        spec = importlib.util.spec_from_file_location(name, os.path.join(folder, name, "__init__.py"),
                                                      submodule_search_locations=[os.path.join(folder, name)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)

    if package not in sys.modules:
        if not found:
            raise ImportError(package + ": not found in this FMU's resources folder")
        load(package, found[0])
    if "pythonfmu" not in sys.modules and found:
        try:
            host_has_one = importlib.util.find_spec("pythonfmu") is not None
        except ImportError:
            host_has_one = False
        if not host_has_one:
            load("pythonfmu", found[0])


_armcosim_bootstrap({package!r})
del _armcosim_bootstrap
# -- end of the prologue --
'''


def _module_file(module: str) -> Path:
    """The file of a runtime module given as a dotted path below ``armcosim.runtime``."""
    parts = module.split(".") if module else []
    base = RUNTIME.joinpath(*parts)
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    raise ArmcosimError(f"armcosim.runtime.{module}: no such runtime module")


def _runtime_imports(path: Path) -> set[str]:
    """The runtime modules (dotted, below ``armcosim.runtime``) that one file imports directly."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    inside = path.is_relative_to(RUNTIME)
    here = path.relative_to(RUNTIME).parent.parts if inside else ()
    found = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level == 0:
            if node.module == RUNTIME_MODULE or (node.module or "").startswith(RUNTIME_MODULE + "."):
                if inside:
                    raise ArmcosimError(f"{path}: the runtime imports itself by relative imports only")
                base = node.module[len(RUNTIME_MODULE) + 1:]
            else:
                continue
        elif inside:
            up = here[: len(here) - (node.level - 1)] if node.level > 1 else here
            base = ".".join([*up, *(node.module.split(".") if node.module else [])])
        else:
            continue
        found.add(base)
        for alias in node.names:  # ``from .laws import complementary`` names a submodule
            sub = f"{base}.{alias.name}" if base else alias.name
            try:
                _module_file(sub)
                found.add(sub)
            except ArmcosimError:
                pass
    return found


def runtime_closure(spec: FmuSpec) -> list[Path]:
    """Every runtime file the slave needs: its imports, theirs, and the packages they sit in."""
    todo, seen = list(_runtime_imports(spec.script)), set()
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        parts = module.split(".") if module else []
        for i in range(len(parts)):  # the enclosing packages run first on import
            todo.append(".".join(parts[:i]))
        todo.extend(_runtime_imports(_module_file(module)))
    return sorted({_module_file(m) for m in seen} | {RUNTIME / "__init__.py"})


def slave_script(spec: FmuSpec, package: str) -> str:
    """The slave's text with its runtime imports pointed at ``package`` and the prologue before them."""
    text = spec.script.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    tree = ast.parse(text)
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith(RUNTIME_MODULE):
            for i in range(node.lineno - 1, node.end_lineno):
                lines[i] = lines[i].replace(RUNTIME_MODULE, package, 1)
    first = next(n for n in tree.body
                 if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))  # the docstring
                 and not (isinstance(n, ast.ImportFrom) and n.module == "__future__"))
    at = first.lineno - 1
    return "".join(lines[:at]) + PROLOGUE.format(package=package) + "\n" + "".join(lines[at:])


def source_hash(spec: FmuSpec) -> str:
    """A digest of everything that can go into one FMU: the whole runtime folder, the slave, the
    prologue, and its model's ``model.toml`` with the module that turns its ranges into the
    description's bounds. A change anywhere in the runtime rebuilds every FMU; in exchange, telling
    whether an FMU is stale (at every run) reads files and parses none."""
    files = [*sorted(RUNTIME.rglob("*.py")), spec.script, MODELS_FOLDER / spec.model / "model.toml",
             Path(ranges.__file__).resolve()]
    return digest_of([(str(path.relative_to(PKG)).encode(), path) for path in files],
                     __version__.encode() + PROLOGUE.encode())[:10]


def fmu_path(dest: Path, spec: FmuSpec) -> Path:
    """The pythonfmu kind of ``spec`` in an FMU folder."""
    return fmu_file(dest, spec.model, "python")


def fmu_file(dest: Path, model: str, kind: str = "native") -> Path:
    """Where the FMU of ``model`` of one kind lives in an FMU folder: the self-contained native kind
    at ``<Model>.fmu`` (the file a user drops into another tool), the pythonfmu kind, which needs
    Python in its host, in ``python/``; the native kind as FMI 3.0 (kind ``fmi3``) in ``fmi3/``."""
    return Path(dest) / {"python": "python", "fmi3": "fmi3"}.get(kind, "") / f"{model}.fmu"


def is_stale(dest: Path, spec: FmuSpec) -> bool:
    path = fmu_path(dest, spec)
    if not path.exists():
        return True
    try:
        with zipfile.ZipFile(path) as z:
            info = json.loads(z.read("resources/build_info.json"))
    except (KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return True
    return info.get("source_hash") != source_hash(spec)


def build_one(spec: FmuSpec, dest: Path) -> Path:
    """Build one FMU into ``dest`` (written whole, then renamed into place)."""
    from pythonfmu import FmuBuilder

    digest = source_hash(spec)
    package = f"acs_{spec.role}_{digest}"
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="armcosim_build_") as tmp:
        tmp = Path(tmp)
        pkg_dir = tmp / package
        for path in runtime_closure(spec):
            target = pkg_dir / path.relative_to(RUNTIME)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
        script = tmp / f"{package}_slave.py"
        script.write_text(slave_script(spec, package), encoding="utf-8")
        info = tmp / "build_info.json"
        info.write_text(json.dumps({"source_hash": digest, "armcosim": __version__, "package": package}))
        built = FmuBuilder.build_FMU(script, dest=tmp / "out", project_files=[pkg_dir, info],
                                     needsExecutionTool="true")
        final = fmu_path(dest, spec)
        final.parent.mkdir(parents=True, exist_ok=True)
        with replacing(final) as part:  # never a half-written FMU where a stale-check would trust it
            with_bounds(built, part, spec.model)
    return final


def bounded_description(xml: bytes, model: str) -> bytes:
    """The modelDescription with each parameter's ``min`` / ``max`` from its model's ``[ranges]``
    (the closed ends; ``ranges.description_bounds``)."""
    from xml.etree import ElementTree as ET

    table = model_of(model).ranges
    root = ET.fromstring(xml)
    for sv in root.iter("ScalarVariable"):
        if (r := table.get(sv.get("name"))) is not None:
            typed = next((child for child in sv if child.tag in ("Real", "Integer")), None)
            if typed is None:
                continue
            bounds = ranges.description_bounds(r)
            if typed.tag == "Integer":
                bounds = {k: str(int(float(v))) for k, v in bounds.items()}
            typed.attrib.update(bounds)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def with_bounds(fmu: Path, output: Path, model: str) -> None:
    """Copy the FMU ``fmu`` to ``output`` with its description's bounds (``bounded_description``)."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(output, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = bounded_description(data, model)
            dst.writestr(info, data)


def validate(path: Path) -> list[str]:
    """fmpy's validation problems for one FMU (empty list: valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))


def validated(path: Path) -> Path:
    """``path``, once fmpy finds no problem in it; else an error listing them."""
    problems = validate(path)
    if problems:
        raise ArmcosimError(f"{path} is not a valid FMU: " + "; ".join(problems))
    return path


def build_all(dest: Path | str = "fmus", only_stale: bool = False, progress=print) -> list[Path]:
    """Build (or rebuild stale) FMUs; raise if fmpy finds a problem in any of them."""
    built = []
    for spec in FMUS:
        path = fmu_path(Path(dest), spec)
        if only_stale and not is_stale(Path(dest), spec):
            continue
        progress(f"building {path} (pythonfmu) ...")
        built.append(validated(build_one(spec, Path(dest))))
    return built

