"""The native (C) kind of the FMUs (ArmController, ArmPlant, ArmPlant2Dof): the same interface as
the pythonfmu kind, the same trajectories, no Python in the host, FMI calls that refuse misuse
without crashing."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from armcosim.builder.pythonfmu import FMUS, fmu_path
from armcosim.errors import ArmcosimError
from armcosim.fmus.reference import HERE, read_csv, simulate

PLANT = next(s for s in FMUS if s.model == "ArmPlant")
ROOT = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def native(natives):
    return natives["ArmPlant"]


NATIVE = ["ArmController", "ArmPlant", "ArmPlant2Dof"]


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
    from armcosim.builder.native import compiler, fmi_headers

    tmp_path.mkdir(exist_ok=True)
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


def loop_plan(sc, log, natives, folder: Path) -> tuple[Path, Path]:
    """The plan and input table of tests/native/loop.c for a controller-plant scenario: the start
    values the master set, its connections, and the injected inputs and noise it drew, from its log."""
    from armcosim.cosim.start_values import start_values
    from armcosim.scenario import split_ref

    starts, _ = start_values(sc, None)
    lines = [f"step {sc.step!r} {sc.steps}"]
    variables = {}
    for name in ("controller", "plant"):
        fmu = natives[sc.fmus[name].model]
        unpacked = folder / name
        with zipfile.ZipFile(fmu) as z:
            z.extractall(unpacked)
        md = _description(fmu)
        variables[name] = {sv.get("name"): (sv.get("valueReference"), next(iter(sv)).tag)
                           for sv in md.iter("ScalarVariable")}
        lines.append(f"fmu {name} {unpacked / 'binaries' / 'linux64' / (md.get('modelName') + '.so')} {md.get('guid')} "
                     f"{(unpacked / 'resources').as_uri()}")
        for var, value in starts[name].items():
            vr, kind = variables[name][var]
            tag = {"Real": "real", "Integer": "int", "Boolean": "bool", "String": "string"}[kind]
            text = value if kind == "String" else repr(float(value))
            lines.append(f"{tag} {name} {vr} {text}")
    columns = {"time": log.signal("plant.time")}
    for c in sc.connections:
        (src, sv), (dst, dv) = split_ref(c.source), split_ref(c.target)
        noise = -1
        if c.noise_psd:
            noise = len(columns)
            columns[f"noise:{c.target}"] = log.signal(c.target) - log.signal(c.source)
        lines.append(f"link {src} {variables[src][sv][0]} {dst} {variables[dst][dv][0]} {noise}")
    for inj in sc.injections:
        for target in filter(None, (inj.target, inj.rate_target)):
            fmu, var = split_ref(target)
            lines.append(f"inject {fmu} {variables[fmu][var][0]} {len(columns)}")
            columns[target] = log.signal(target)
    booleans = sorted({key for e in sc.events for key in e.set})
    for key in booleans:
        value, k = np.zeros(sc.steps), np.arange(sc.steps)
        for e in sc.events:
            if key in e.set:
                value[k >= int(np.floor(e.time / sc.step + 1e-9))] = float(e.set[key])
        fmu, var = split_ref(key)
        lines.append(f"event {fmu} {variables[fmu][var][0]} {len(columns)}")
        columns[key] = value
    for ref in ("plant.theta", "controller.u"):
        fmu, var = split_ref(ref)
        lines.append(f"output {fmu} {variables[fmu][var][0]} {ref}")
    plan, table = folder / "plan.txt", folder / "table.csv"
    plan.write_text("\n".join(lines) + "\n")
    np.savetxt(table, np.column_stack(list(columns.values())), delimiter=",", fmt="%.17g",
               header=",".join(columns), comments="")
    return plan, table


def build_loop(folder: Path) -> Path:
    from armcosim.builder.native import compiler, fmi_headers

    host = folder / "loop"
    subprocess.run([compiler(), "-std=c99", "-O2", f"-I{fmi_headers()}", str(ROOT / "native" / "loop.c"), "-ldl",
                    "-o", str(host)], check=True)
    return host


def test_a_c_master_without_python_runs_the_fig10_loop_of_both_native_fmus_like_armcosim(natives, fmu_dir,
                                                                                        tmp_path):
    """Issue 11's second proof: the closed loop of Fig. 10 (native controller and plant) in a C
    process with no Python linked, LD_LIBRARY_PATH and PYTHONHOME pointing nowhere, equals the
    master's run to 1e-12 (measured 0: the same binaries, the same inputs, the same order)."""
    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    sc = scenario.load("fig10")
    log = read_log(master.run(sc, tmp_path / "run", fmu_dir).log_path)
    host = build_loop(tmp_path)
    assert "python" not in subprocess.run(["ldd", str(host)], capture_output=True, text=True).stdout.lower()
    plan, table = loop_plan(sc, log, natives, tmp_path)
    res = subprocess.run([str(host), str(plan), str(table)], capture_output=True, text=True, timeout=120,
                         env={"LD_LIBRARY_PATH": "/nonexistent", "PYTHONHOME": "/nonexistent"})
    assert res.returncode == 0, res.stderr[-2000:]
    (tmp_path / "loop.csv").write_text(res.stdout)
    got = np.genfromtxt(tmp_path / "loop.csv", delimiter=",", names=True, deletechars="")
    assert got.size == sc.steps == 40000
    for ref in ("plant.theta", "controller.u"):
        assert np.max(np.abs(got[ref] - log.signal(ref))) <= 1e-12, ref


FIGURES = ["fig10", "fig12_nac", "fig12_tda", "fig12_eso", "fig12_proposed", "fig13_workload", "fig14_2dof"]


@pytest.mark.parametrize("name", FIGURES)
def test_a_native_run_equals_the_pythonfmu_run_of_every_figure_scenario(natives, fmu_dir, tmp_path, name):
    """Issue 11's first proof: controller and plant native against both pythonfmu, every θ and u
    signal within 1e-9 over the whole run (measured: at most 8e-12 rad in θ, 1e-10 N·m in u)."""
    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    sc = scenario.load(name)
    a = read_log(master.run(scenario.with_kind(sc, "native"), tmp_path / "a", fmu_dir).log_path)
    b = read_log(master.run(scenario.with_kind(sc, "python"), tmp_path / "b", fmu_dir).log_path)
    assert json.loads(a.metadata["run"]["kinds"]) == {n: "native" for n in sc.fmus}
    compared = [f"{topic}.{field}" for topic, fields in b.topics.items() for field in fields
                if field.startswith(("theta", "u")) and field != "time"]
    assert {"plant.theta", "plant.theta1"} & set(compared) and any(".u" in ref for ref in compared)
    steps = sc.steps if name != "fig12_eso" else 6127  # the ESO diverges with the load (README), in both kinds
    for ref in compared:
        assert a.signal(ref).size == b.signal(ref).size == steps, ref
        assert np.max(np.abs(a.signal(ref) - b.signal(ref))) <= 1e-9, ref
    assert not np.array_equal(a.signal(compared[0]), b.signal(compared[0])) or name == "fig12_tda"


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
    with pytest.raises(FmuCallError, match=r"b = -1.0: must be finite and > 0"):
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


def test_no_compiler_is_one_line_and_the_pythonfmu_fmus_still_build_and_run(tmp_path, monkeypatch, fmu_dir,
                                                                             capsys):
    from armcosim.cli import main

    monkeypatch.setenv("CC", "")
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    (tmp_path / "python").mkdir()
    for spec in FMUS:  # the pythonfmu kind is there already (copied, so the build is quick)
        shutil.copy(fmu_path(fmu_dir, spec), fmu_path(tmp_path, spec))
    assert main(["build", "--dest", str(tmp_path)]) == 2
    assert all(fmu_path(tmp_path, s).is_file() for s in FMUS)
    assert not (tmp_path / "ArmPlant.fmu").exists()
    capsys.readouterr()
    run = ["run", "fig10", "--fmus", str(tmp_path), "-o", str(tmp_path / "out"), "--no-report"]
    assert main(run) == 2  # the default kind is native: one line that names the way out
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler found" in err[0] and "--fmu-kind python" in err[0]
    assert main([*run, "--fmu-kind", "python"]) == 0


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


def _with_python_plant(tmp_path, name: str) -> Path:
    """A copy of a built-in scenario whose plant runs as the pythonfmu kind (the rest: the default)."""
    from armcosim import scenario

    text = scenario.resolve(name).read_text()
    assert '[fmus.plant]\nmodel = "ArmPlant"' in text
    path = tmp_path / f"{name}_mixed.toml"
    plant = '[fmus.plant]\nmodel = "ArmPlant"'
    text = text.replace(plant, plant + '\nkind = "python"')
    path.write_text(text.replace(f'name = "{name}"', f'name = "{name}_mixed"'))
    return path


def test_a_scenario_picks_the_kind_per_fmu_native_by_default_and_the_run_builds_and_uses_it(natives, fmu_dir,
                                                                                           tmp_path):
    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    sc = scenario.load(_with_python_plant(tmp_path, "fig10"))
    assert sc.fmus["plant"].kind == "python" and sc.fmus["controller"].kind == "native"
    folder = tmp_path / "fmus"  # a fresh folder: the run builds both kinds itself
    a = read_log(master.run(sc, tmp_path / "a", folder).log_path)
    assert (folder / "ArmController.fmu").is_file() and not (folder / "ArmPlant.fmu").exists()
    assert json.loads(a.metadata["run"]["kinds"]) == {"plant": "python", "controller": "native"}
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
    from armcosim.campaign.shipping import bundle
    from armcosim.exchange.ssp_export import write_ssp

    sc = scenario.load(_with_python_plant(tmp_path, "fig10"))  # a native controller, a pythonfmu plant
    export = write_ssp(sc, tmp_path / "x.ssp", fmu_dir)
    with zipfile.ZipFile(export.path) as z:
        for model, needs in (("ArmController", "false"), ("ArmPlant", "true")):
            with zipfile.ZipFile(z.open(f"resources/{model}.fmu")) as fmu:
                assert ET.fromstring(fmu.read("modelDescription.xml")).find("CoSimulation").get(
                    "needsExecutionTool") == needs, model
    shipped = sorted(bundle(sc, Path(fmu_dir)).fmus)
    assert [f for f in shipped if f.endswith(".fmu")] == ["ArmController.fmu", "python/ArmPlant.fmu"]


@pytest.mark.parametrize("model", NATIVE)
def test_a_win64_binary_is_built_where_a_cross_compiler_is_installed(natives, model, tmp_path):
    from armcosim.builder.native import WIN64_CC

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

    from armcosim.campaign.runner import run_campaign

    path = write_loop(tmp_path, name="mini", duration=0.5, seed=3, noise=1e-10, design="", rate="",
                      human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')
    path.write_text(path.read_text().replace('model = "ArmPlant"', 'model = "ArmPlant"\nkind = "native"'))
    table = run_campaign(str(path), tmp_path / "c", monte_carlo=2, engine="dask", workers=1,
                         fmu_dir=str(tmp_path / "fresh"), progress=lambda s: None)
    rows = list(csv.DictReader(open(table)))
    assert len(rows) == 2 and all(r["completed"] == "True" for r in rows)
    assert (tmp_path / "fresh" / "ArmPlant.fmu").is_file()


def test_a_native_fmu_is_stale_when_its_sources_change(natives, fmu_dir, tmp_path, monkeypatch):
    from armcosim.builder import native as native_build

    assert not native_build.is_stale(PLANT, Path(fmu_dir))
    extra = tmp_path / "changed.c"
    extra.write_text("/* a change */\n")
    sources = native_build.sources
    monkeypatch.setattr(native_build, "sources", lambda spec, fmi=2: [*sources(spec, fmi), extra])
    assert native_build.is_stale(PLANT, Path(fmu_dir))


def test_libcosim_runs_the_native_plant_like_the_pythonfmu_one(natives, fmu_dir, tmp_path):
    pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy has wheels for Linux x86_64 only")
    from test_interop import _wired_by_hand

    mixed = tmp_path / "fmus"
    (mixed / "python").mkdir(parents=True)
    for spec in FMUS:
        shutil.copy(natives.get(spec.model, fmu_path(fmu_dir, spec)), fmu_path(mixed, spec))
    a, b = _wired_by_hand(mixed), _wired_by_hand(Path(fmu_dir))
    for ref in a:  # libcosim's own master, its own FMI loader, no LD_PRELOAD
        assert a[ref].size == 500 and np.max(np.abs(a[ref] - b[ref])) <= 1e-9, ref


def _slave(path: Path, folder: Path, name: str):
    """An fmpy FMU2Slave of a native FMU, instantiated (fmpy's own loader, not armcosim's)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = _description(path)
    slave = FMU2Slave(guid=md.get("guid"), unzipDirectory=extract(str(path), str(folder)),
                      modelIdentifier=md.find("CoSimulation").get("modelIdentifier"), instanceName=name)
    slave.instantiate()
    vr = {sv.get("name"): int(sv.get("valueReference")) for sv in md.iter("ScalarVariable")}
    return slave, vr


@pytest.mark.parametrize("model", NATIVE)
def test_an_fmu_state_restored_reruns_bit_for_bit_also_through_serialisation(natives, model, tmp_path, capsys):
    slave, vr = _slave(natives[model], tmp_path / "u", "s")
    inputs, outputs = {
        "ArmController": (["theta_meas", "tau_meas"], ["u", "u2", "theta_d", "f"]),
        "ArmPlant": (["u", "tau"], ["theta", "omega"]),
        "ArmPlant2Dof": (["u1", "u2"], ["theta1", "theta2"]),
    }[model]
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    h = 1e-3

    def run(first: int, last: int) -> list:
        out = []
        for k in range(first, last):
            slave.setReal([vr[n] for n in inputs], [0.3 * np.sin(0.01 * k * (i + 1)) + 0.1 for i in range(len(inputs))])
            slave.doStep(k * h, h)
            out.append(slave.getReal([vr[n] for n in outputs]))
        return out

    run(0, 200)
    state = slave.getFMUstate()
    blob = slave.serializeFMUstate(state)
    first = run(200, 600)
    slave.setFMUstate(state)
    assert run(200, 600) == first  # bit for bit
    other, _ = _slave(natives[model], tmp_path / "v", "t")  # another instance takes the serialised state
    restored = other.deSerializeFMUstate(blob)
    other.setFMUstate(restored)
    slave, kept = other, slave
    assert run(200, 600) == first
    capsys.readouterr()
    with pytest.raises(Exception, match="fmi2DeSerializeFMUstate failed with status 3"):
        other.deSerializeFMUstate(blob[:-1])
    assert "bytes are not a state of this FMU" in capsys.readouterr().out  # fmpy prints what the FMU logs
    with pytest.raises(Exception, match="fmi2SetFMUstate failed with status 3"):
        other.setFMUstate(None)  # a NULL state: a logged error, never a crash (pythonfmu's layer crashes)
    assert "the FMUstate is NULL" in capsys.readouterr().out
    kept.terminate()
    kept.freeInstance()
    with pytest.raises(Exception, match="fmi2Terminate failed with status 3"):
        other.terminate()  # a refused call leaves the FMU in the error state: it can only be reset or freed
    other.freeInstance()


@pytest.mark.parametrize("model", NATIVE)
def test_a_thousand_instantiate_free_cycles_leave_the_memory_flat(natives, model, tmp_path):
    """RSS of a C process (no Python noise) that instantiates, initialises, steps, takes a state and
    frees the FMU 1000 times after 100 warm-up cycles (measured: 0 kB; with the instance's free
    removed 9.5 MB for the controller, 344 kB for a plant)."""
    from armcosim.builder.native import compiler, fmi_headers

    host = tmp_path / "cycles"
    subprocess.run([compiler(), "-std=c99", "-O2", f"-I{fmi_headers()}", str(ROOT / "native" / "cycles.c"), "-ldl",
                    "-o", str(host)], check=True)
    with zipfile.ZipFile(natives[model]) as z:
        z.extractall(tmp_path / "fmu")
    res = subprocess.run([str(host), str(tmp_path / "fmu" / "binaries" / "linux64" / f"{model}.so"),
                          _description(natives[model]).get("guid"), (tmp_path / "fmu" / "resources").as_uri(), "1000"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert int(res.stdout) <= 8, f"RSS grew by {res.stdout.strip()} kB over 1000 cycles"


@pytest.mark.parametrize(("start", "when", "message"), [
    ({"law": "lqr"}, "set", r"law = 'lqr': allowed values are complementary, pd, nac, tda, eso"),
    ({"nf": 13}, "set", r"nf = 13: allowed range is 0..12"),
    ({"sample_period": 1e-9}, "init", r"sample_period = 1e-09: must be within 1e-05..1 s"),
    ({"Af[1,1]": 400.0}, "init", r"Af must be finite and Hurwitz"),
    ({"law": "eso", "observer_pole": 5.0}, "init", r"observer_pole = 5.0: must be finite and < 0"),
    ({"law": "nac", "Gv": -1.0}, "init", r"Gv = -1.0: must be finite and > 0"),
    ({"design_file": "/nonexistent/d.json"}, "init", r"design_file '/nonexistent/d.json' cannot be read: No such file"),
    ({"design_file": "BAD_JSON"}, "init", r"is not valid JSON \(near byte"),
    ({"design_file": "NO_GAINS"}, "init", r"design file: gains Af, Cf missing"),
])
def test_the_native_controller_refuses_bad_parameters_naming_them(natives, tmp_path, start, when, message):
    from armcosim.cosim.fmu_instance import FmuInstance
    from armcosim.cosim.instance import FmuCallError

    (tmp_path / "bad.json").write_text('{"gains": {"K1": [1, 2],, }')
    (tmp_path / "partial.json").write_text('{"gains": {"K1": [1, 2], "L": [1, 2], "K2": [0, 0], "K3": 1, "Bf": []}}')
    files = {"BAD_JSON": str(tmp_path / "bad.json"), "NO_GAINS": str(tmp_path / "partial.json")}
    start = {k: files.get(v, v) if isinstance(v, str) else v for k, v in start.items()}
    c = FmuInstance(natives["ArmController"], "c")
    if when == "set":
        with pytest.raises(FmuCallError, match=message):
            c.set_start(start)
    else:
        c.set_start(start)
        with pytest.raises(FmuCallError, match=message):
            c.initialise(0.0, 1.0)
    c.close()


def rebuilt_with_fmpy(fmu: Path, model: str, binaries: str, folder: Path) -> Path:
    """``fmu`` with its binaries removed and rebuilt from sources/ by fmpy's build_platform_binary
    (CMake, its own CMakeLists, the libm the README names), zipped again into ``folder``; the
    binary (in ``binaries/<binaries>``) must name libm (skipped, saying why, without cmake)."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (pip install cmake; it is in the test extra)")
    from fmpy.build import build_platform_binary

    unzipped = folder / "fmu"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (folder / "build").mkdir()
    build_platform_binary(unzipped, build_dir=folder / "build", cmake_options={"CMAKE_C_STANDARD_LIBRARIES": "-lm"})
    binary = unzipped / "binaries" / binaries / f"{model}.so"
    needed = subprocess.run(["objdump", "-p", str(binary)], capture_output=True, text=True).stdout
    assert "NEEDED               libm.so.6" in needed, needed[-800:]
    rebuilt = folder / f"{model}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for path in sorted(unzipped.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(unzipped).as_posix())
    return rebuilt


@pytest.mark.parametrize("model", NATIVE)
def test_the_archived_sources_build_with_fmpys_helper_into_the_same_fmu(natives, model, tmp_path):
    """What a tool on another platform does with sources/: fmpy's build_platform_binary (CMake,
    its own CMakeLists, no armcosim flags but the libm the README names) compiles them, and the
    rebuilt FMU's standard run equals the committed reference as the shipped binary does, under
    fmpy and (the plant) in a C host with no Python, which loads only what the binary names."""
    rebuilt = rebuilt_with_fmpy(natives[model], model, "linux64", tmp_path)
    got, ref = simulate(model, rebuilt), read_csv(HERE / model / "reference.csv")
    for name in ref.dtype.names:
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-12 * max(1.0, np.max(np.abs(ref[name]))), name
    if model == "ArmPlant":
        test_a_c_host_without_python_runs_the_native_fmu(rebuilt, tmp_path / "host")


@pytest.mark.parametrize("model", ["ArmController", "ArmPlant", "ArmPlant2Dof", "ArmSignal", "ArmOperator"])
def test_the_c_defaults_are_the_modelDescriptions_start_values(natives, model):
    """Every parameter and input of a fresh native instance reads back as the start value its
    modelDescription declares (the pythonfmu kind's): the C models take their defaults from that
    table (set by the FMI layer after model_defaults), none is copied by hand (three models once did)."""
    from armcosim.cosim.fmu_instance import FmuInstance

    inst = FmuInstance(natives[model], "defaults")
    try:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        wrong = []
        for v in inst.md.modelVariables:
            if v.causality not in ("parameter", "input") or v.start is None:
                continue
            got = inst.get_value(v.name) if v.type != "String" else inst.fmu.getString([v.valueReference])[0].decode()
            cast = {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1"), "String": str}[v.type]
            want = cast(v.start)
            if got != want:
                wrong.append(f"{v.name}: {got!r}, declared {want!r}")
        assert wrong == []
    finally:
        inst.close()
