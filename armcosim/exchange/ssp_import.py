"""An SSP 1.0 archive as a scenario for armcosim's master: ``armcosim run ARCHIVE.ssp`` runs a system
made elsewhere, or by ``armcosim ssp``, with MCAP logging and the checks.

The archive is unpacked into this process's scratch folder, refusing any entry that would land
outside it (an absolute path or ``..``). Its SSD gives the components (FMU files inside the
archive), the connections (a LinearTransformation's factor becomes the connection's gain) and the
start values (each component's inline ParameterSet, or an .ssv file it names); the step comes
from armcosim's own annotation or OSP's FixedStepAlgorithm, the duration from DefaultExperiment.
An archive made by ``armcosim ssp`` also carries its scenario: its checks, phases and report
(and its Gauss-Seidel order) then come back with it. Anything malformed is one line naming the
archive and the element.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET

import tomllib
from fmpy import read_model_description

from ..errors import ArmcosimError
from ..filesystem.unpacking import check_room, unpack_error
from ..scenario import Scenario
from ..scenario.loader import parse, with_duration
from ..scenario.model import ALGORITHMS, MAX_STEPS, NAME_PATTERN, Connection, FmuEntry, file_name
from .ssp_export import ARMCOSIM, OSP, SCENARIO_BASES, SCENARIO_TEXT, SSC, SSD, SSV

TYPES = ("Real", "Integer", "Boolean", "String")


class SspError(ArmcosimError):
    """A malformed archive: the message names the archive and the element."""


def safe_extract(archive: Path, dest: Path) -> Path:
    """Unpack ``archive`` into ``dest``; an entry with an absolute path or '..' is refused before
    anything is written."""
    try:
        z = zipfile.ZipFile(archive)
    except (OSError, zipfile.BadZipFile) as exc:
        raise SspError(f"{archive}: not an SSP archive (a zip file): {exc}") from None
    with z:
        for info in z.infolist():
            name = info.filename
            parts = PurePosixPath(name.replace("\\", "/")).parts
            if name.startswith(("/", "\\")) or ".." in parts or (parts and ":" in parts[0]):
                raise SspError(f"{archive}: entry {name!r} points outside the archive's folder (refused, nothing "
                               "extracted)")
        dest.mkdir(parents=True, exist_ok=True)
        check_room(archive, z.infolist(), dest)
        try:
            z.extractall(dest)
        except OSError as exc:
            raise unpack_error(archive, dest, exc) from None
        except (zipfile.BadZipFile, RuntimeError, NotImplementedError, ValueError, EOFError, zlib.error) as exc:
            # a CRC mismatch, an encrypted entry, a compression method zipfile does not know
            raise SspError(f"{archive}: an entry cannot be unpacked ({type(exc).__name__}: {exc})") from None
    return dest


def _ns(tag: str) -> str:
    return tag.split("}", 1)[-1]


def _value(archive: Path, where: str, element: ET.Element):
    kind = _ns(element.tag)
    text = element.get("value")
    if kind not in TYPES or text is None:
        raise SspError(f"{archive}: {where}: a parameter needs one of {', '.join(TYPES)} with a value")
    try:
        if kind == "Real":
            value = float(text)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError
            return text in ("true", "1")
    except ValueError:
        raise SspError(f"{archive}: {where}: {kind} value {text!r} is not valid") from None
    return text


def _archive_file(archive: Path, folder: Path, source: str, where: str) -> Path:
    """The file ``source`` names in the unpacked archive, or one line: a source outside the
    archive's folder, or one that is not there, is refused."""
    path = (folder / source).resolve()
    if folder.resolve() not in path.parents or not path.is_file():
        raise SspError(f"{archive}: {where}: source {source!r} is not a file in the archive")
    return path


def _export(root: ET.Element) -> ET.Element | None:
    """armcosim's own Export annotation of an SSD (None in an archive made elsewhere): in the
    DefaultExperiment's Annotations, or at the root where archives before 0.1 wrote it."""
    for where in (f"{{{SSD}}}DefaultExperiment/{{{SSD}}}Annotations", f"{{{SSD}}}Annotations"):
        found = root.find(f"{where}/{{{SSC}}}Annotation/{{{ARMCOSIM}}}Export")
        if found is not None:
            return found
    return None


def _real(archive: Path, where: str, text: str) -> float:
    """A finite number of the SSD, or one line naming where it stands."""
    return _value(archive, where, ET.Element("Real", value=text))


def _parameters(archive: Path, folder: Path, comp: ET.Element, name: str) -> dict:
    """A component's start values: its bindings' inline parameter sets, or the .ssv files they name."""
    values: dict = {}
    for b, binding in enumerate(comp.iterfind(f"{{{SSD}}}ParameterBindings/{{{SSD}}}ParameterBinding")):
        where = f"Component {name!r} ParameterBinding {b + 1}"
        sets = list(binding.iterfind(f"{{{SSD}}}ParameterValues/{{{SSV}}}ParameterSet"))
        if source := binding.get("source"):
            path = _archive_file(archive, folder, source, where)
            try:
                sets.append(ET.parse(path).getroot())
            except ET.ParseError as exc:
                raise SspError(f"{archive}: {where}: {source}: not XML ({exc})") from None
        prefix = binding.get("prefix", "")
        for pset in sets:
            for par in pset.iterfind(f"{{{SSV}}}Parameters/{{{SSV}}}Parameter"):
                pname = par.get("name")
                if not pname or len(par) != 1:
                    raise SspError(f"{archive}: {where}: a Parameter needs a name and one typed value")
                values[pname.removeprefix(prefix)] = _value(archive, f"{where} Parameter {pname!r}", par[0])
    return values


def _step(archive: Path, root: ET.Element) -> float:
    own = _export(root)
    text = own.get("stepSize") if own is not None else None
    if text is None:
        osp = root.find(f".//{{{OSP}}}FixedStepAlgorithm")
        text = osp.get("baseStepSize") if osp is not None else None
    if text is None:
        raise SspError(f"{archive}: DefaultExperiment: no step size (armcosim's Export annotation or OSP's "
                       "FixedStepAlgorithm baseStepSize)")
    try:
        step = float(text)
    except ValueError:
        raise SspError(f"{archive}: step size {text!r} is not a number") from None
    if not 1e-6 <= step <= 1.0:
        raise SspError(f"{archive}: step size {step:g} s: allowed range is 1e-06 .. 1 s")
    return step


def _duration(archive: Path, root: ET.Element) -> float:
    exp = root.find(f"{{{SSD}}}DefaultExperiment")
    try:
        start = float(exp.get("startTime", "0")) if exp is not None else 0.0
        stop = float(exp.get("stopTime")) if exp is not None and exp.get("stopTime") else math.nan
    except ValueError:
        raise SspError(f"{archive}: DefaultExperiment: startTime and stopTime must be numbers") from None
    if start != 0.0:
        raise SspError(f"{archive}: DefaultExperiment: startTime = {start:g}; armcosim runs start at 0")
    if not stop > 0:
        raise SspError(f"{archive}: DefaultExperiment: no stopTime > 0 (how long to run)")
    if not math.isfinite(stop):
        raise SspError(f"{archive}: DefaultExperiment: stopTime = {stop:g} must be finite")
    return stop


def _steps(archive: Path, duration: float, step: float) -> None:
    """The run the archive asks for is one armcosim runs: a whole number of steps, and not more
    than a run holds (the loader's rules for a scenario file)."""
    n = duration / step
    if n > MAX_STEPS:
        raise SspError(f"{archive}: DefaultExperiment: stopTime = {duration:g} s is {n:.3g} steps of {step:g} s; "
                       f"a run holds at most {MAX_STEPS:,} steps")
    if abs(round(n) * step - duration) > 1e-9 * max(duration, 1.0):
        raise SspError(f"{archive}: step size {step:g} s does not divide stopTime = {duration:g} s "
                       f"({n:.6g} steps)")


def _carried_scenario(archive: Path, folder: Path) -> Scenario | None:
    """The scenario an ``armcosim ssp`` archive was made from, read offline (its checks, phases)."""
    path = folder / SCENARIO_TEXT
    if not path.is_file():
        return None
    try:
        text = path.read_text(encoding="utf-8")
        bases = {p.name.removeprefix(Path(SCENARIO_BASES).name): p.read_text(encoding="utf-8")
                 for p in (folder / "resources").glob(Path(SCENARIO_BASES).name + "*")}
        return parse(tomllib.loads(text), text, archive, check_parameters=False, offline=True, bases=bases)
    except UnicodeDecodeError:
        raise SspError(f"{archive}: {SCENARIO_TEXT}: not UTF-8 text") from None
    except RecursionError:  # arrays nested thousands deep
        raise SspError(f"{archive}: {SCENARIO_TEXT}: nested too deeply to be a scenario") from None
    except (tomllib.TOMLDecodeError, ArmcosimError) as exc:
        raise SspError(f"{archive}: {SCENARIO_TEXT}: {exc}") from None


def _connection(archive: Path, c: ET.Element, fmus: dict, variables: dict) -> Connection:
    """One SSD Connection between two Components, its ends checked against their FMUs (an output
    to an input), its LinearTransformation a gain without offset."""
    ends = [c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector")]
    where = f"Connection {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}"
    for element, connector, causality in ((ends[0], ends[1], "output"), (ends[2], ends[3], "input")):
        if element not in fmus:
            raise SspError(f"{archive}: {where}: no Component {element!r} (the system's own connectors "
                           "are not supported)")
        v = variables[element].get(connector)
        if v is None:
            raise SspError(f"{archive}: {where}: {element} ({fmus[element].model}) has no variable {connector!r}")
        if v.causality != causality:
            raise SspError(f"{archive}: {where}: {element}.{connector} is an {v.causality}, not an {causality}")
    gain = 1.0
    transform = c.find(f"{{{SSC}}}LinearTransformation")
    if transform is not None:
        if _real(archive, f"{where}: LinearTransformation offset", transform.get("offset", "0")) != 0.0:
            raise SspError(f"{archive}: {where}: a LinearTransformation offset is not supported")
        gain = _real(archive, f"{where}: LinearTransformation factor", transform.get("factor", "1"))
    return Connection(f"{ends[0]}.{ends[1]}", f"{ends[2]}.{ends[3]}", 0.0, gain)


def load_ssp(archive: str | Path, folder: str | Path, algorithm: str | None = None) -> Scenario:
    """The scenario of an SSP archive, unpacked into ``folder``.

    Parameters
    ----------
    archive : str or Path
        The ``.ssp`` file.
    folder : str or Path
        Where to unpack it (it must stay while the run lasts).
    algorithm : {'gauss-seidel', 'jacobi'}, optional
        The master's algorithm; by default the one armcosim's annotation names, else 'jacobi'
        (what libcosim and ecos do).

    Returns
    -------
    Scenario
        With every component's FMU file (``FmuEntry.path``) inside ``folder``.
    """
    archive, folder = Path(archive), Path(folder)
    if not archive.is_file():
        raise SspError(f"SSP archive {str(archive)!r} not found")
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise SspError(f"algorithm = {algorithm!r}: allowed values are {', '.join(ALGORITHMS)}")
    safe_extract(archive, folder)
    ssd_path = folder / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise SspError(f"{archive}: no SystemStructure.ssd at the archive's root")
    try:
        root = ET.parse(ssd_path).getroot()
    except ET.ParseError as exc:
        raise SspError(f"{archive}: SystemStructure.ssd is not XML: {exc}") from None
    if root.tag != f"{{{SSD}}}SystemStructureDescription":
        raise SspError(f"{archive}: SystemStructure.ssd: the root is {_ns(root.tag)!r}, not an SSP 1.0 "
                       "SystemStructureDescription")
    system = root.find(f"{{{SSD}}}System")
    if system is None:
        raise SspError(f"{archive}: SystemStructure.ssd has no System")
    fmus: dict[str, FmuEntry] = {}
    variables: dict[str, dict] = {}
    for comp in system.iterfind(f"{{{SSD}}}Elements/{{{SSD}}}Component"):
        name, source = comp.get("name"), comp.get("source")
        if not name or not source:
            raise SspError(f"{archive}: a Component needs a name and a source")
        if not NAME_PATTERN.fullmatch(name) or "." in name:  # it names a log channel and 'name.variable'
            raise SspError(f"{archive}: Component {name!r}: a name of letters, digits, '_' and '-' is needed "
                           "(it names the component's log channel and its 'name.variable' references)")
        if name in fmus:
            raise SspError(f"{archive}: Component {name!r} appears twice")
        path = _archive_file(archive, folder, source, f"Component {name!r}")
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:
            raise SspError(f"{archive}: Component {name!r}: {source} is not an FMU ({exc})") from None
        if md.coSimulation is None:
            raise SspError(f"{archive}: Component {name!r}: {source} has no co-simulation interface")
        variables[name] = {v.name: v for v in md.modelVariables}
        kind = "python" if md.coSimulation.needsExecutionTool else \
            "fmi3" if str(md.fmiVersion).startswith("3.") else "native"
        fmus[name] = FmuEntry(name, md.modelName, _parameters(archive, folder, comp, name), None, kind, path)
        unknown = sorted(set(fmus[name].parameters) - set(variables[name]))
        if unknown:
            raise SspError(f"{archive}: Component {name!r}: {md.modelName} has no variable {unknown[0]!r}")
    if not fmus:
        raise SspError(f"{archive}: the System has no Components")
    connections = [_connection(archive, c, fmus, variables)
                   for c in system.iterfind(f"{{{SSD}}}Connections/{{{SSD}}}Connection")]
    own = _export(root)
    order = own.get("order", "").split() if own is not None else []
    if sorted(order) != sorted(fmus):
        order = list(fmus)
    carried = _carried_scenario(archive, folder)
    name = file_name(root.get("name") or archive.stem, file_name(archive.stem))
    duration, step = _duration(archive, root), _step(archive, root)
    _steps(archive, duration, step)
    if carried is not None:
        algorithm = algorithm or carried.algorithm
    algorithm = algorithm or (own.get("algorithm") if own is not None else None) or "jacobi"
    seed = _value(archive, "armcosim Export annotation seed", ET.Element("Integer", value=own.get("seed", "0"))) \
        if own is not None else 0
    if seed < 0:
        raise SspError(f"{archive}: armcosim Export annotation seed: {seed} must be >= 0")
    text = carried.text if carried else f'# {archive.name}: run from its SSP archive\nname = "{name}"\n'
    if carried is not None and carried.duration != duration:  # exported with --duration, or stopTime edited:
        carried = with_duration(carried, duration, "DefaultExperiment stopTime")  # its phases and checks cut to it
    return Scenario(
        name=name, description=system.get("description", name), path=archive, duration=duration, step=step,
        seed=seed, algorithm=algorithm, order=order, fmus=fmus, connections=connections, injections=[],
        events=[], phases=carried.phases if carried else [{"name": "run", "start": 0.0}],
        checks=carried.checks if carried else {}, report=carried.report if carried else {}, text=text,
        bases=carried.bases if carried else {},
    )
