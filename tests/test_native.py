"""The native (C) kind of the FMUs, so far the plants (ArmPlant, ArmPlant2Dof): the same interface
as the pythonfmu kind, the same trajectories, no Python in the host, FMI calls that refuse misuse
without crashing."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from armcosim.build import FMUS, fmu_path
from armcosim.errors import ArmcosimError
from armcosim.fmus.reference import HERE, read_csv, simulate

PLANT = next(s for s in FMUS if s.model == "ArmPlant")
ROOT = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def natives(fmu_dir):
    from armcosim.native_build import build_natives, compiler

    try:
        compiler()
    except ArmcosimError as exc:
        pytest.skip(f"the native FMUs cannot be built here: {exc}")
    return {path.stem: path for path in build_natives(fmu_dir, progress=lambda s: None)}


@pytest.fixture(scope="session")
def native(natives):
    return natives["ArmPlant"]


NATIVE = ["ArmPlant", "ArmPlant2Dof"]


def _description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("model", NATIVE)
def test_the_native_fmu_is_valid_self_contained_and_has_the_pythonfmu_interface(natives, fmu_dir, model):
    from fmpy.validation import validate_fmu

    native = natives[model]
    assert validate_fmu(str(native)) == []
    ours, theirs = _description(native), _description(fmu_path(fmu_dir, next(s for s in FMUS if s.model == model)))
    cs = ours.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false" and cs.get("modelIdentifier") == model
    assert ours.find("DefaultExperiment").get("stepSize") == "0.001"
    with zipfile.ZipFile(native) as z:
        names = set(z.namelist())
    declared = {f.get("name") for f in cs.iter("File")}
    assert declared and {f"sources/{n}" for n in declared} <= names and f"binaries/linux64/{model}.so" in names

    def interface(root):
        return [(sv.get("name"), sv.get("valueReference"), sv.get("causality"), sv.get("variability"),
                 sv.get("initial"), [(c.tag, sorted(c.attrib.items())) for c in sv])
                for sv in root.iter("ScalarVariable")]

    assert interface(ours) == interface(theirs)
    assert ET.tostring(ours.find("ModelStructure")) == ET.tostring(theirs.find("ModelStructure"))


@pytest.mark.parametrize("model", NATIVE)
def test_the_binary_needs_only_libc_and_libm_and_loads_on_glibc_2_28(natives, tmp_path, model):
    if not (shutil.which("ldd") and shutil.which("objdump")):
        pytest.skip("ldd and objdump (binutils) are needed to inspect the binary")
    with zipfile.ZipFile(natives[model]) as z:
        z.extract(f"binaries/linux64/{model}.so", tmp_path)
    so = tmp_path / "binaries" / "linux64" / f"{model}.so"
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True).stdout
    libs = {line.split()[0] for line in ldd.splitlines()}
    assert {lib for lib in libs if not lib.startswith(("linux-vdso", "/lib64/ld-linux"))} == {"libm.so.6", "libc.so.6"}
    versions = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True).stdout
    found = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([\d.]+)", versions)}
    assert max(found) <= (2, 28), max(found)


@pytest.mark.parametrize("model", NATIVE)
def test_the_native_fmu_reproduces_the_reference_output(natives, model):
    got, ref = simulate(model, natives[model]), read_csv(HERE / model / "reference.csv")
    for name in ref.dtype.names:
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-12 * max(1.0, np.max(np.abs(ref[name]))), name


def test_a_c_host_without_python_runs_the_native_fmu(native, tmp_path):
    from armcosim.native_build import compiler, fmi_headers

    host = tmp_path / "host"
    subprocess.run([compiler(), "-std=c99", "-O2", f"-I{fmi_headers()}", str(ROOT / "native" / "host.c"), "-ldl",
                    "-o", str(host)], check=True)
    assert "python" not in subprocess.run(["ldd", str(host)], capture_output=True, text=True).stdout.lower()
    with zipfile.ZipFile(native) as z:
        z.extractall(tmp_path / "fmu")
    md = _description(native)
    vr = {sv.get("name"): sv.get("valueReference") for sv in md.iter("ScalarVariable")}
    outputs = ["theta", "omega", "theta_meas", "tau_meas", "u_applied"]
    res = subprocess.run([str(host), str(tmp_path / "fmu" / "binaries" / "linux64" / "ArmPlant.so"), md.get("guid"),
                          (tmp_path / "fmu" / "resources").as_uri(), "2.0", "0.01",
                          f"u={vr['u']}:0:4,tau={vr['tau']}:3:3", ",".join(f"{n}={vr[n]}" for n in outputs)],
                         capture_output=True, text=True,
                         env={"LD_LIBRARY_PATH": "/nonexistent", "PYTHONHOME": "/nonexistent"})
    assert res.returncode == 0, res.stderr
    (tmp_path / "host.csv").write_text(res.stdout)
    got, ref = read_csv(tmp_path / "host.csv"), read_csv(HERE / "ArmPlant" / "reference.csv")
    assert got.size == ref.size == 201
    for name in ref.dtype.names:
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-12 * max(1.0, np.max(np.abs(ref[name]))), name


@pytest.mark.parametrize("name", ["fig10", "fig12_proposed", "fig13_workload", "fig14_2dof"])
def test_a_run_with_the_native_plant_equals_the_pythonfmu_run(natives, fmu_dir, tmp_path, name):
    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    mixed = tmp_path / "fmus"
    mixed.mkdir()
    for spec in FMUS:
        shutil.copy(natives.get(spec.model, fmu_path(fmu_dir, spec)), fmu_path(mixed, spec))
    sc = scenario.load(name)
    a = read_log(master.run(sc, tmp_path / "a", mixed, build=False).log_path)
    b = read_log(master.run(sc, tmp_path / "b", fmu_dir).log_path)
    compared = [f"{topic}.{field}" for topic, fields in b.topics.items() for field in fields
                if field.startswith(("theta", "u")) and field != "time"]
    assert "plant.theta" in compared or "plant.theta1" in compared
    for ref in compared:
        assert a.signal(ref).size == b.signal(ref).size == sc.steps, ref
        assert np.max(np.abs(a.signal(ref) - b.signal(ref))) <= 1e-9, ref


def test_misuse_is_refused_with_a_logged_error_never_a_crash(native):
    from drive import Driver

    from armcosim.cosim.fmu_instance import FmuInstance
    from armcosim.cosim.instance import FmuCallError

    p = FmuInstance(native, "p")
    with pytest.raises(FmuCallError, match="initialise the FMU first"):
        Driver(p).step(0.0, 1e-3)
    p.close()
    p = FmuInstance(native, "p")
    p.set_start({"b": -1.0})
    with pytest.raises(FmuCallError, match=r"b = -1: must be finite and > 0"):
        p.initialise(0.0, 1.0)
    p.close()
    p = FmuInstance(native, "p")
    p.initialise(0.0, 1.0)
    with pytest.raises(FmuCallError, match="fixed parameter"):
        p.set_value("m", 2.0)
    p.close()
    p = FmuInstance(native, "p")
    p.initialise(0.0, 1.0)
    d = Driver(p)
    with pytest.raises(FmuCallError, match="non-finite input u"):
        d.exchange(p.port(["u"]), [float("nan")], p.port(["theta"]), 0.0, 1e-3)
    with pytest.raises(FmuCallError, match=r"refused: the FMU failed earlier"):
        d.step(1e-3, 1e-3)
    p.close()


def test_no_compiler_is_one_line_and_the_pythonfmu_fmus_still_build(tmp_path, monkeypatch, fmu_dir):
    from armcosim.cli import main

    monkeypatch.setenv("CC", "")
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    for spec in FMUS:  # the pythonfmu kind is there already (copied, so the build is quick)
        shutil.copy(fmu_path(fmu_dir, spec), fmu_path(tmp_path, spec))
    assert main(["build", "--dest", str(tmp_path), "--native"]) == 2
    assert all(fmu_path(tmp_path, s).is_file() for s in FMUS)
    assert not (tmp_path / "native" / "ArmPlant.fmu").exists()


def test_a_wrong_guid_is_refused_at_instantiation(native, tmp_path):
    from fmpy import extract
    from fmpy.fmi2 import (
        FMU2Slave,
        calloc,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        free,
    )

    md = _description(native)
    said = []
    callbacks = fmi2CallbackFunctions()  # our own, kept alive here (fmpy's defaults share one global logger)
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: said.append(message))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    f = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=extract(str(native), tmp_path / "u"),
                  modelIdentifier=md.find("CoSimulation").get("modelIdentifier"), instanceName="p")
    with pytest.raises(Exception, match="Failed to instantiate"):
        f.instantiate(callbacks=callbacks)
    assert said == [b"the GUID does not match this FMU's modelDescription.xml"]
    f.freeLibrary()


def _with_native_plant(tmp_path, name: str) -> Path:
    """A copy of a built-in scenario whose plant runs as the native kind."""
    from armcosim import scenario

    text = scenario.resolve(name).read_text()
    assert '[fmus.plant]\nmodel = "ArmPlant"' in text
    path = tmp_path / f"{name}_native.toml"
    plant = '[fmus.plant]\nmodel = "ArmPlant"'
    text = text.replace(plant, plant + '\nkind = "native"')
    path.write_text(text.replace(f'name = "{name}"', f'name = "{name}_native"'))
    return path


def test_a_scenario_picks_the_native_kind_per_fmu_and_the_run_builds_and_uses_it(natives, fmu_dir, tmp_path):
    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    sc = scenario.load(_with_native_plant(tmp_path, "fig10"))
    assert sc.fmus["plant"].kind == "native" and sc.fmus["controller"].kind == "python"
    folder = tmp_path / "fmus"  # a fresh folder: the run builds both kinds itself
    a = read_log(master.run(sc, tmp_path / "a", folder).log_path)
    assert (folder / "native" / "ArmPlant.fmu").is_file()
    b = read_log(master.run(scenario.load("fig10"), tmp_path / "b", fmu_dir).log_path)
    assert np.max(np.abs(a.signal("plant.theta") - b.signal("plant.theta"))) <= 1e-9
    assert not np.array_equal(a.signal("plant.theta"), b.signal("plant.theta"))  # really the other kind


def test_an_unknown_kind_is_refused_at_load(tmp_path):
    from armcosim import scenario

    controller = 'model = "ArmController"'
    text = scenario.resolve("fig10").read_text().replace(controller, controller + '\nkind = "c"')
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(ArmcosimError, match=r"fmus.controller.kind: = 'c'; allowed: python, native"):
        scenario.load(tmp_path / "s.toml")


def test_ssp_export_and_a_shared_nothing_bundle_carry_the_native_kind(natives, fmu_dir, tmp_path):
    from armcosim import scenario
    from armcosim.shipping import bundle
    from armcosim.ssp import write_ssp

    sc = scenario.load(_with_native_plant(tmp_path, "fig10"))
    export = write_ssp(sc, tmp_path / "x.ssp", fmu_dir)
    with zipfile.ZipFile(export.path) as z, zipfile.ZipFile(z.open("resources/ArmPlant.fmu")) as plant:
        cs = ET.fromstring(plant.read("modelDescription.xml")).find("CoSimulation")
        assert cs.get("needsExecutionTool") == "false"
    assert "native/ArmPlant.fmu" in bundle(sc, Path(fmu_dir)).fmus


@pytest.mark.parametrize("model", NATIVE)
def test_a_win64_binary_is_built_where_a_cross_compiler_is_installed(natives, model, tmp_path):
    from armcosim.native_build import WIN64_CC

    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    if not (shutil.which(WIN64_CC) and objdump):
        pytest.skip(f"no {WIN64_CC} here (Debian: apt-get install gcc-mingw-w64-x86-64): no win64 binary to check")
    with zipfile.ZipFile(natives[model]) as z:
        z.extract(f"binaries/win64/{model}.dll", tmp_path)
        z.extract(f"binaries/linux64/{model}.so", tmp_path)
    dump = subprocess.run([objdump, "-p", str(tmp_path / "binaries" / "win64" / f"{model}.dll")],
                          capture_output=True, text=True).stdout
    exported = set(re.findall(r"\] (fmi2\w+)", dump))
    so = tmp_path / "binaries" / "linux64" / f"{model}.so"
    symbols = subprocess.run(["nm", "-D", str(so)], capture_output=True, text=True).stdout
    linux = set(re.findall(r" T (fmi2\w+)", symbols))
    assert len(linux) == 34 and exported == linux  # every FMI 2.0 co-simulation function, on both platforms
    assert set(re.findall(r"DLL Name: (\S+)", dump)) == {"KERNEL32.dll", "msvcrt.dll"}  # nothing else to install


def test_a_campaign_with_a_native_plant_builds_and_ships_it_from_a_fresh_fmu_folder(natives, tmp_path):
    import csv

    from loop_scenario import write_loop

    from armcosim.campaign import run_campaign

    path = write_loop(tmp_path, name="mini", duration=0.5, seed=3, noise=1e-10, design="", rate="",
                      human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')
    path.write_text(path.read_text().replace('model = "ArmPlant"', 'model = "ArmPlant"\nkind = "native"'))
    table = run_campaign(str(path), tmp_path / "c", monte_carlo=2, engine="dask", workers=1,
                         fmu_dir=str(tmp_path / "fresh"), progress=lambda s: None)
    rows = list(csv.DictReader(open(table)))
    assert len(rows) == 2 and all(r["completed"] == "True" for r in rows)
    assert (tmp_path / "fresh" / "native" / "ArmPlant.fmu").is_file()


def test_a_native_fmu_is_stale_when_its_sources_change(natives, fmu_dir, tmp_path, monkeypatch):
    from armcosim import native_build

    assert not native_build.is_stale(PLANT, Path(fmu_dir))
    extra = tmp_path / "changed.c"
    extra.write_text("/* a change */\n")
    sources = native_build.sources
    monkeypatch.setattr(native_build, "sources", lambda spec: [*sources(spec), extra])
    assert native_build.is_stale(PLANT, Path(fmu_dir))


def test_libcosim_runs_the_native_plant_like_the_pythonfmu_one(natives, fmu_dir, tmp_path):
    pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy has wheels for Linux x86_64 only")
    from test_interop import _wired_by_hand

    mixed = tmp_path / "fmus"
    mixed.mkdir()
    for spec in FMUS:
        shutil.copy(natives.get(spec.model, fmu_path(fmu_dir, spec)), fmu_path(mixed, spec))
    a, b = _wired_by_hand(mixed), _wired_by_hand(Path(fmu_dir))
    for ref in a:  # libcosim's own master, its own FMI loader, no LD_PRELOAD
        assert a[ref].size == 500 and np.max(np.abs(a[ref] - b[ref])) <= 1e-9, ref
