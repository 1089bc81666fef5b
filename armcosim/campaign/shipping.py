"""What a campaign run needs, carried to a worker that shares no disk with the client: the FMUs'
bytes (and the C stepper's library built beside them), the scenario's text and its bases, and the
files it names (CSV signals, design JSON), each by its path relative to the scenario. The worker
unpacks a bundle once into a folder of its own (named by the content's hash), runs there, and
sends the log's bytes back; it never reads the client's paths, never builds an FMU and never
compiles the stepper."""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from ..builder.pythonfmu import fmu_file
from ..cosim import native_loop
from ..errors import ArmcosimError
from ..filesystem import scratch
from ..scenario import Scenario


@dataclass(frozen=True)
class Bundle:
    """A scenario and everything it refers to, as bytes; ``digest`` names its content."""

    name: str  # the scenario file's name
    files: dict[str, bytes]  # path relative to the scenario's folder -> content (the scenario itself included)
    fmus: dict[str, bytes] = field(default_factory=dict)  # path in the FMU folder -> FMU bytes
    digest: str = ""


def _relative(sc: Scenario, path: str | Path, what: str) -> str:
    """Where ``path`` lies relative to the scenario's folder (where a worker recreates it); an
    error for a file outside that folder, which a worker could not be given in its place."""
    folder, target = Path(os.path.abspath(sc.path.parent)), Path(os.path.abspath(path))
    if not target.is_relative_to(folder):
        raise ArmcosimError(f"{sc.path}: {what} {str(path)!r} lies outside the scenario's folder; a worker that "
                            "shares no disk with this machine gets files by their place beside the scenario")
    return PurePosixPath(*target.relative_to(folder).parts).as_posix()


def referenced_files(sc: Scenario) -> dict[str, Path]:
    """The files a scenario names, by their path relative to it (the bases come as texts)."""
    out: dict[str, Path] = {}
    for inj in sc.injections:
        for term in inj.terms:
            if term.kind == "csv":
                out[_relative(sc, term.spec["file"], "csv file")] = Path(term.spec["file"])
    for name, entry in sc.fmus.items():
        if entry.design and "file" in entry.design:
            file = Path(entry.design["file"])
            target = file if file.is_absolute() else sc.path.parent / file
            out[_relative(sc, target, f"fmus.{name}.design file")] = target
    return out


def bundle(sc: Scenario, fmu_dir: Path) -> Bundle:
    """Everything a run of ``sc`` needs, read on the client."""
    files = {sc.path.name: sc.text.encode()}
    files.update({name: text.encode() for name, text in sc.bases.items()})
    files.update({rel: path.read_bytes() for rel, path in referenced_files(sc).items()})
    fmus = {}
    for entry in sc.fmus.values():  # the FMUs the scenario runs, of the kind each one runs as
        rel = fmu_file(Path(), entry.model, entry.kind).as_posix()
        fmus[rel] = fmu_file(fmu_dir, entry.model, entry.kind).read_bytes()
    stepper = native_loop.library(fmu_dir)  # the C stepper goes too: no worker compiles it again
    if stepper is not None:
        fmus[f"{native_loop.STEPPER_FOLDER}/{stepper.name}"] = stepper.read_bytes()
    h = hashlib.sha256()
    for key in sorted(files):
        h.update(key.encode() + b"\0" + hashlib.sha256(files[key]).digest())
    for key in sorted(fmus):
        h.update(key.encode() + b"\0" + hashlib.sha256(fmus[key]).digest())
    return Bundle(sc.path.name, files, fmus, h.hexdigest()[:16])


_UNPACKED: dict[str, Path] = {}
scratch.on_remove(_UNPACKED.clear)


def unpacked(b: Bundle) -> tuple[Path, Path]:
    """(scenario file, FMU folder) of a bundle in this process's scratch space, written once per
    content: every run of a campaign on this worker reuses them."""
    if b.digest not in _UNPACKED:
        root = Path(tempfile.mkdtemp(prefix=f"bundle-{b.digest}-", dir=scratch.folder()))
        depth = max((PurePosixPath(k).parts.count("..") for k in b.files), default=0)
        home = root.joinpath(*[f"d{i}" for i in range(depth)])  # room for bases named '../x.toml'
        for rel, data in b.files.items():
            target = (home / rel).resolve()
            if not target.is_relative_to(root.resolve()):
                raise ArmcosimError(f"{rel!r}: a bundled file must stay inside the bundle")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        fmus = root / "fmus"
        for rel, data in b.fmus.items():
            target = fmus / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        _UNPACKED[b.digest] = home
    home = _UNPACKED[b.digest]
    return home / b.name, _fmu_folder(home)


def _fmu_folder(home: Path) -> Path:
    """The FMU folder of the bundle whose scenario folder is ``home``."""
    root = home
    while not (root / "fmus").is_dir():
        root = root.parent
    return root / "fmus"
