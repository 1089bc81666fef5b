"""Build the FMUs into ``fmus/`` with pythonfmu, bundling the numpy-only runtime under unique names.

pythonfmu FMUs share one Python interpreter per process, so two FMUs that bundle a package of the
same name would silently share (or clash over) one copy. Each FMU therefore gets the runtime
sources copied into a package named after its role and a hash of those sources
(``acs_controller_1a2b3c4d``), and its slave script's ``armcosim.`` imports are rewritten to it.
The same hash, stored in ``resources/build_info.json``, tells whether an FMU is stale.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .errors import ArmcosimError
from .files import replacing

PKG = Path(__file__).resolve().parent
RUNTIME = [
    "__init__.py",
    "numerics.py",
    "fmi_base.py",
    "controller_fmu/__init__.py",
    "controller_fmu/laws/__init__.py",
    "controller_fmu/laws/complementary.py",
    "controller_fmu/laws/eso.py",
    "controller_fmu/laws/factory.py",
    "controller_fmu/laws/outputs.py",
    "controller_fmu/laws/params.py",
    "controller_fmu/laws/transfer.py",
    "plant_fmu/__init__.py",
    "plant_fmu/arm.py",
    "plant_fmu/sensors.py",
]


@dataclass(frozen=True)
class FmuSpec:
    role: str
    model: str
    script: str


FMUS = (
    FmuSpec("controller", "ArmController", "controller_fmu/fmu.py"),
    FmuSpec("plant", "ArmPlant", "plant_fmu/fmu.py"),
    FmuSpec("plant2dof", "ArmPlant2Dof", "plant_fmu/fmu2dof.py"),
)


def source_hash(spec: FmuSpec) -> str:
    h = hashlib.sha256(__version__.encode())
    for rel in [*RUNTIME, spec.script]:
        h.update(rel.encode())
        h.update((PKG / rel).read_bytes())
    return h.hexdigest()[:10]


def fmu_path(dest: Path, spec: FmuSpec) -> Path:
    return Path(dest) / f"{spec.model}.fmu"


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


def _rewrite_imports(text: str, package: str) -> str:
    return re.sub(r"\barmcosim\.", f"{package}.", text)


def build_one(spec: FmuSpec, dest: Path) -> Path:
    from pythonfmu import FmuBuilder

    digest = source_hash(spec)
    package = f"acs_{spec.role}_{digest}"
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="armcosim_build_") as tmp:
        tmp = Path(tmp)
        pkg_dir = tmp / package
        for rel in RUNTIME:
            target = pkg_dir / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(_rewrite_imports((PKG / rel).read_text(encoding="utf-8"), package), encoding="utf-8")
        script = tmp / f"{package}_slave.py"
        script.write_text(_rewrite_imports((PKG / spec.script).read_text(encoding="utf-8"), package), encoding="utf-8")
        info = tmp / "build_info.json"
        info.write_text(json.dumps({"source_hash": digest, "armcosim": __version__, "package": package}))
        built = FmuBuilder.build_FMU(script, dest=tmp / "out", project_files=[pkg_dir, info],
                                     needsExecutionTool="true")
        final = fmu_path(dest, spec)
        with replacing(final) as part:  # never a half-written FMU where a stale-check would trust it
            shutil.copyfile(built, part)
    return final


def validate(path: Path) -> list[str]:
    """fmpy's validation problems for one FMU (empty list: valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))


def build_all(dest: Path | str = "fmus", only_stale: bool = False, progress=print) -> list[Path]:
    """Build (or rebuild stale) FMUs; raise if fmpy finds a problem in any of them."""
    built = []
    for spec in FMUS:
        path = fmu_path(Path(dest), spec)
        if only_stale and not is_stale(Path(dest), spec):
            continue
        progress(f"building {path} ...")
        out = build_one(spec, Path(dest))
        problems = validate(out)
        if problems:
            raise ArmcosimError(f"{out} is not a valid FMU: " + "; ".join(problems))
        built.append(out)
    return built


def clean(dest: Path | str) -> None:
    for spec in FMUS:
        fmu_path(Path(dest), spec).unlink(missing_ok=True)
    shutil.rmtree(Path(dest) / ".cache", ignore_errors=True)
