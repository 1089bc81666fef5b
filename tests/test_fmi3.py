"""The FMI 3.0 kind of the native FMUs (issue 27): the same C model sources as FMI 2.0 under the
FMI 3.0 layer, valid for fmpy, equal to the FMI 2.0 kind (each model's reference output, and the
figure runs within 1e-12), refusing misuse with fmi3Error, with FMU states and a C host."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from armcosim.fmus import NATIVE_MODELS
from armcosim.fmus.reference import HERE, read_csv, simulate

ROOT = Path(__file__).resolve().parent
OK, ERROR = 0, 3


@pytest.fixture(scope="session")
def fmi3s(natives, fmu_dir):
    """Every native model as an FMI 3.0 FMU, in fmu_dir/fmi3/ (needs the FMI 2.0 natives' compiler)."""
    from armcosim.builder.native import build_natives

    return {path.stem: path for path in build_natives(fmu_dir, progress=lambda s: None, fmi=3)}


def _description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_each_fmi3_fmu_is_valid_and_carries_sources_binaries_and_a_build_description(fmi3s, natives, model):
    from fmpy.validation import validate_fmu

    fmu = fmi3s[model]
    assert fmu.parent.name == "fmi3" and validate_fmu(str(fmu)) == []
    md = _description(fmu)
    assert md.get("fmiVersion") == "3.0" and md.find("CoSimulation").get("hasEventMode") == "false"
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        build = ET.fromstring(z.read("sources/buildDescription.xml"))
    assert f"binaries/x86_64-linux/{model}.so" in names
    if shutil.which("x86_64-w64-mingw32-gcc"):  # .ci/run installs it
        assert f"binaries/x86_64-windows/{model}.dll" in names
    declared = {f.get("name") for f in build.iter("SourceFile")}
    assert declared == {n.removeprefix("sources/") for n in names if n.startswith("sources/") and n.endswith(".c")}
    assert "fmi3.c" in declared and "fmi2.c" not in declared and "core.c" in declared
    # the same interface as FMI 2.0: every FMI 2.0 value reference is a variable or an array's element
    fmi2 = {int(sv.get("valueReference")) for sv in _description(natives[model]).iter("ScalarVariable")}
    ours = [v for v in md.find("ModelVariables") if v.get("causality") != "independent"]
    sizes = [int(np.prod([int(d.get("start")) for d in v.findall("Dimension")] or [1])) for v in ours]
    assert sum(sizes) == len(fmi2)
    assert {int(v.get("valueReference")) for v in ours} <= fmi2
    assert [v.get("name") for v in md.find("ModelVariables") if v.get("causality") == "independent"] == ["time"]


def test_the_controllers_gains_are_fmi3_arrays_with_dimensions_and_every_type_is_used(fmi3s):
    from fmpy import read_model_description

    md = read_model_description(str(fmi3s["ArmController"]))
    arrays = {v.name: [int(d.start) for d in v.dimensions] for v in md.modelVariables if v.dimensions}
    assert arrays == {"K1": [2], "L": [2], "K2": [2], "Af": [12, 12], "Bf": [12], "Cf": [12]}
    af = next(v for v in md.modelVariables if v.name == "Af")
    assert af.type == "Float64" and len(af.start.split()) == 144
    assert {v.type for v in md.modelVariables} == {"Float64", "Int32", "Boolean", "String"}


def test_the_fmi3_binary_needs_only_libc_and_libm_and_loads_on_glibc_2_28(fmi3s, tmp_path):
    if not shutil.which("objdump"):
        pytest.skip("objdump (binutils) is needed to inspect the binary")
    with zipfile.ZipFile(fmi3s["ArmController"]) as z:
        so = Path(z.extract("binaries/x86_64-linux/ArmController.so", tmp_path))
    versions = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True).stdout
    found = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([\d.]+)", versions)}
    assert max(found) <= (2, 28), max(found)
    needed = subprocess.run(["objdump", "-p", str(so)], capture_output=True, text=True).stdout
    assert set(re.findall(r"NEEDED\s+(\S+)", needed)) == {"libm.so.6", "libc.so.6"}


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_each_fmi3_fmu_replays_its_reference_run_through_fmpy(fmi3s, model):
    """input.csv through fmpy's simulate_fmu equals reference.csv within 1e-9 relative (measured:
    0 for the plants, signal and operator; 2e-13 for the controller, as its FMI 2.0 kind)."""
    got, ref = simulate(model, fmi3s[model]), read_csv(HERE / model / "reference.csv")
    assert got.size == ref.size
    for name in ref.dtype.names:
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-9 * max(1.0, np.max(np.abs(ref[name]))), name


@pytest.mark.parametrize("name, loop", [("fig10", "native"), ("fig12_proposed", "native"), ("fig14_2dof", "native"),
                                        ("fig10", "python")])
def test_an_fmi3_run_gives_the_fmi2_runs_log_within_1e_12(fmi3s, fmu_dir, tmp_path, monkeypatch, name, loop):
    """Every logged field of every topic but the step times, over the whole run, on the C stepper
    (FMI 3.0's own calls from C) and on the Python loop (measured: equal bit for bit, the same C
    code and the same calls in the same order)."""
    import json

    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    sc = scenario.load(name)
    b = read_log(master.run(scenario.with_kind(sc, "native"), tmp_path / "2", fmu_dir).log_path)
    if loop == "python":
        monkeypatch.setenv("ARMCOSIM_PYTHON_LOOP", "1")
    a = read_log(master.run(scenario.with_kind(sc, "fmi3"), tmp_path / "3", fmu_dir).log_path)
    assert json.loads(a.metadata["run"]["kinds"]) == {n: "fmi3" for n in sc.fmus}
    assert a.metadata["result"]["loop"] == loop
    compared = 0
    for topic, fields in b.topics.items():
        if topic == "step_time":
            continue
        assert set(a.topics[topic]) == set(fields), topic
        for field in fields:
            x, y = a.signal(f"{topic}.{field}"), b.signal(f"{topic}.{field}")
            assert x.shape == y.shape == (sc.steps,), (topic, field)
            assert np.max(np.abs(x - y)) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))), (topic, field)
            compared += 1
    assert compared >= 10


def test_run_fmi_3_on_the_command_line_writes_the_fmi3_log(fmi3s, fmu_dir, tmp_path):
    from armcosim.cli import main
    from armcosim.mcaplog import read_log

    assert main(["run", "fig10", "--fmi", "3", "--fmus", str(fmu_dir), "-o", str(tmp_path), "--no-report",
                 "--duration", "0.5"]) == 0
    assert '"fmi3"' in read_log(tmp_path / "fig10.mcap").metadata["run"]["kinds"]
    assert main(["run", "fig10", "--fmi", "3", "--fmu-kind", "python", "--fmus", str(fmu_dir),
                 "-o", str(tmp_path), "--no-report"]) == 2


class _Fmi3:
    """The FMI 3.0 functions of one FMU's library, called as a host calls them (ctypes)."""

    LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)

    def __init__(self, fmu: Path, folder: Path):
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        self.md = _description(fmu)
        self.token = self.md.get("instantiationToken").encode()
        self.lib = ctypes.CDLL(str(folder / "binaries" / "x86_64-linux" / f"{self.md.get('modelName')}.so"))
        self.messages: list[str] = []
        self._log = self.LOG(lambda env, status, cat, msg: self.messages.append(msg.decode()))
        self.vr = {v.get("name"): int(v.get("valueReference")) for v in self.md.find("ModelVariables")}
        self.lib.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
        for name in ("fmi3DoStep", "fmi3EnterInitializationMode"):
            getattr(self.lib, name).argtypes = None

    def instantiate(self, token: bytes | None = None, event_mode: bool = False):
        f = self.lib.fmi3InstantiateCoSimulation
        f.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool, ctypes.c_bool, ctypes.c_bool,
                      ctypes.c_bool, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, self.LOG, ctypes.c_void_p]
        return f(b"i", token or self.token, None, False, True, event_mode, False, None, 0, None, self._log, None)

    def init(self, inst, start: float = 0.0) -> tuple[int, int]:
        enter = self.lib.fmi3EnterInitializationMode
        enter.argtypes = [ctypes.c_void_p, ctypes.c_bool, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                          ctypes.c_double]
        self.lib.fmi3ExitInitializationMode.argtypes = [ctypes.c_void_p]
        return enter(inst, False, 0.0, start, False, 0.0), self.lib.fmi3ExitInitializationMode(inst)

    def step(self, inst, t: float, h: float) -> int:
        f = self.lib.fmi3DoStep
        f.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool] + [ctypes.c_void_p] * 4
        flags, last = (ctypes.c_bool * 3)(), ctypes.c_double()
        return f(inst, t, h, True, ctypes.byref(flags, 0), ctypes.byref(flags, 1), ctypes.byref(flags, 2),
                 ctypes.byref(last))

    def floats(self, inst, names: list[str], n: int, values=None):
        """get (values None) or set Float64 variables: (status, the values)."""
        vrs = (ctypes.c_uint32 * len(names))(*(self.vr[x] for x in names))
        buf = (ctypes.c_double * n)(*(values or []))
        f = self.lib.fmi3GetFloat64 if values is None else self.lib.fmi3SetFloat64
        f.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t]
        return f(inst, vrs, len(names), buf, n), list(buf)

    def call(self, name: str, inst) -> int:
        getattr(self.lib, name).argtypes = [ctypes.c_void_p]
        return getattr(self.lib, name)(inst)

    def free(self, inst) -> None:
        self.lib.fmi3FreeInstance.argtypes = [ctypes.c_void_p]
        self.lib.fmi3FreeInstance(inst)


@pytest.fixture
def plant3(fmi3s, tmp_path):
    return _Fmi3(fmi3s["ArmPlant"], tmp_path / "plant")


def test_every_illegal_call_answers_fmi3_error_and_says_why(plant3, fmi3s, tmp_path):
    """The state-mask discipline of FMI 2.0, with FMI 3.0's calls: a call out of order is refused
    with fmi3Error and a logged reason, and the instance refuses later steps."""
    p = plant3
    assert p.instantiate(token=b"{not-this-fmu}") is None
    assert "instantiationToken does not match" in p.messages[-1]
    assert p.instantiate(event_mode=True) is None and "no event mode" in p.messages[-1]
    inst = p.instantiate()
    assert p.step(inst, 0.0, 1e-3) == ERROR and "fmi3DoStep called in state instantiated" in p.messages[-1]
    p.free(inst)
    inst = p.instantiate()
    assert p.floats(inst, ["theta"], 1)[0] == ERROR and "fmi3GetFloat64 called in state instantiated" in p.messages[-1]
    p.free(inst)
    inst = p.instantiate()
    assert p.init(inst) == (OK, OK)
    assert p.floats(inst, ["theta", "omega"], 3)[0] == ERROR and "nValues is 3" in p.messages[-1]
    p.free(inst)
    inst = p.instantiate()
    assert p.init(inst) == (OK, OK)
    assert p.floats(inst, ["m"], 1, [2.0])[0] == ERROR and "fixed parameter" in p.messages[-1]
    assert p.step(inst, 0.0, 1e-3) == ERROR and "failed earlier" in p.messages[-1]
    p.free(inst)
    for call in ("fmi3EnterEventMode", "fmi3EnterStepMode", "fmi3EnterConfigurationMode",
                 "fmi3EnterContinuousTimeMode"):
        inst = p.instantiate()
        assert p.init(inst) == (OK, OK)
        assert p.call(call, inst) == ERROR and call in p.messages[-1], call
        p.free(inst)
    inst = p.instantiate()
    assert p.init(inst) == (OK, OK) and p.step(inst, 0.0, 1e-3) == OK
    assert p.step(inst, 0.5, 1e-3) == ERROR and "unsimulated" in p.messages[-1]
    p.free(inst)


def test_an_array_is_set_and_read_whole_as_its_fmi2_elements(fmi3s, natives, tmp_path):
    """K1 (2 values) through one value reference, in the order of FMI 2.0's K1[1], K1[2]."""
    c = _Fmi3(fmi3s["ArmController"], tmp_path / "c")
    inst = c.instantiate()
    assert c.floats(inst, ["K1"], 2, [-1.5, 2.5])[0] == OK
    assert c.init(inst) == (OK, OK)
    assert c.floats(inst, ["K1"], 2) == (OK, [-1.5, 2.5])
    status, af = c.floats(inst, ["Af", "K1"], 146)
    assert status == OK and af[144:] == [-1.5, 2.5]
    fmi2 = {sv.get("name"): sv for sv in _description(natives["ArmController"]).iter("ScalarVariable")}
    assert af[1] == float(fmi2["Af[1,2]"][0].get("start")) and af[12] == float(fmi2["Af[2,1]"][0].get("start"))
    c.free(inst)


def test_an_fmu_state_restores_and_survives_serialisation(plant3):
    """Get the state at 0.5 s, step on, restore it (and its serialised bytes in a new instance):
    the same steps give the same θ bit for bit; foreign bytes are refused."""
    p = plant3
    lib = p.lib
    inst = p.instantiate()
    p.floats(inst, ["u"], 1, [3.0])
    assert p.init(inst) == (OK, OK)
    for k in range(500):
        assert p.step(inst, k * 1e-3, 1e-3) == OK
    state = ctypes.c_void_p()
    lib.fmi3GetFMUState.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.fmi3SetFMUState.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    assert lib.fmi3GetFMUState(inst, ctypes.byref(state)) == OK
    for k in range(500, 700):
        p.step(inst, k * 1e-3, 1e-3)
    first = p.floats(inst, ["theta"], 1)[1]
    assert lib.fmi3SetFMUState(inst, state) == OK
    for k in range(500, 700):
        assert p.step(inst, k * 1e-3, 1e-3) == OK
    assert p.floats(inst, ["theta"], 1)[1] == first
    size = ctypes.c_size_t()
    lib.fmi3SerializedFMUStateSize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    assert lib.fmi3SerializedFMUStateSize(inst, state, ctypes.byref(size)) == OK
    data = (ctypes.c_ubyte * size.value)()
    lib.fmi3SerializeFMUState.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    assert lib.fmi3SerializeFMUState(inst, state, data, size.value) == OK
    other = p.instantiate()
    restored = ctypes.c_void_p()
    lib.fmi3DeserializeFMUState.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    assert lib.fmi3DeserializeFMUState(other, data, size.value, ctypes.byref(restored)) == OK
    assert lib.fmi3SetFMUState(other, restored) == OK
    for k in range(500, 700):
        assert p.step(other, k * 1e-3, 1e-3) == OK
    assert p.floats(other, ["theta"], 1)[1] == first
    data[0] ^= 0xFF
    assert lib.fmi3DeserializeFMUState(other, data, size.value, ctypes.byref(restored)) == ERROR
    assert "not a state of this FMU" in p.messages[-1]
    p.free(inst)
    p.free(other)


def _plan3(plan2: Path, sc, fmi3s, natives, folder: Path) -> Path:
    """The FMI 2.0 loop plan (test_native.loop_plan) for the FMI 3.0 FMUs: their libraries, tokens
    and resource paths, and each array's start values on one line, row-major. The value references
    of scalars are FMI 2.0's (an array has its first element's)."""
    lines, arrays = [], {}
    for line in plan2.read_text().splitlines():
        words = line.split()
        if words[0] == "fmu":
            name = words[1]
            fmu = fmi3s[sc.fmus[name].model]
            with zipfile.ZipFile(fmu) as z:
                z.extractall(folder / name)
            md = _description(fmu)
            lines.append(f"fmu {name} {folder / name / 'binaries' / 'x86_64-linux' / (md.get('modelName') + '.so')} "
                         f"{md.get('instantiationToken')} {folder / name / 'resources'}/")
            for var in md.find("ModelVariables"):
                if var.findall("Dimension"):
                    arrays[(name, var.get("name"))] = [var.get("valueReference"), var.get("start").split()]
            continue
        if words[0] in ("real", "int", "bool"):
            element = re.match(r"^(\w+)\[(\d+)(?:,(\d+))?\]$", _element_name(words, sc, natives))
            if element:
                base = (words[1], element[1])
                vr, values = arrays[base]
                size = [int(d.get("start")) for d in _array(fmi3s, sc, words[1], element[1]).findall("Dimension")]
                i, j = int(element[2]) - 1, int(element[3] or 1) - 1
                values[i * (size[1] if len(size) > 1 else 1) + j] = words[3]
                continue
        lines.append(line)
    for (name, _), (vr, values) in arrays.items():
        lines.append(f"real {name} {vr} {' '.join(values)}")
    plan = folder / "plan3.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan


def _element_name(words: list[str], sc, natives) -> str:
    names = {sv.get("valueReference"): sv.get("name")
             for sv in _description(natives[sc.fmus[words[1]].model]).iter("ScalarVariable")}
    return names[words[2]]


def _array(fmi3s, sc, fmu: str, name: str) -> ET.Element:
    return next(v for v in _description(fmi3s[sc.fmus[fmu].model]).find("ModelVariables") if v.get("name") == name)


def test_a_c_host_built_from_fmi3_headers_runs_the_fig10_loop_with_no_python(fmi3s, natives, fmu_dir, tmp_path):
    """tests/native/loop.c with -DLOOP_FMI3 (fmpy's fmi3Functions.h): the Fig. 10 loop of the FMI
    3.0 controller and plant in a process with no Python, equal to armcosim's run to 1e-12
    (measured: 0)."""
    from test_native import loop_plan

    from armcosim import scenario
    from armcosim.builder.native import compiler, fmi_headers
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    sc = scenario.load("fig10")
    log = read_log(master.run(sc, tmp_path / "run", fmu_dir).log_path)
    host = tmp_path / "loop3"
    subprocess.run([compiler(), "-std=c99", "-O2", "-DLOOP_FMI3", f"-I{fmi_headers()}", str(ROOT / "native" / "loop.c"),
                    "-ldl", "-o", str(host)], check=True)
    assert "python" not in subprocess.run(["ldd", str(host)], capture_output=True, text=True).stdout.lower()
    plan2, table = loop_plan(sc, log, natives, tmp_path)
    plan = _plan3(plan2, sc, fmi3s, natives, tmp_path / "fmi3")
    assert re.search(r"^real controller \d+ (\S+ ){143}\S+$", plan.read_text(), re.M)  # Af as one array
    res = subprocess.run([str(host), str(plan), str(table)], capture_output=True, text=True, timeout=120,
                         env={"LD_LIBRARY_PATH": "/nonexistent", "PYTHONHOME": "/nonexistent"})
    assert res.returncode == 0, res.stderr[-2000:]
    (tmp_path / "loop.csv").write_text(res.stdout)
    got = np.genfromtxt(tmp_path / "loop.csv", delimiter=",", names=True, deletechars="")
    assert got.size == sc.steps == 40000
    for ref in ("plant.theta", "controller.u"):
        assert np.max(np.abs(got[ref] - log.signal(ref))) <= 1e-12, ref


def test_ecos_runs_an_ssp_archive_of_the_fmi3_fmus_as_armcosim_does(fmi3s, fmu_dir, tmp_path):
    """ecos (ecospy) takes FMI 3.0 FMUs in an SSP archive: fig10's archive of the FMI 3.0 kind, cut
    to 2 s, run by ecos equals armcosim's Jacobi run of the same archive within 1e-9 rad (ecos steps
    every FMU on the outputs of the step before). libcosim and FMPy's SSP reader take FMI 2.0 only
    (README)."""
    import json

    from ssp_masters import ecos

    from armcosim import scenario
    from armcosim.cli import main
    from armcosim.exchange.ssp_export import write_ssp
    from armcosim.mcaplog import read_log

    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as exc:
        pytest.skip(f"ecospy cannot be loaded: {exc} (pip install ecospy; apt-get install libtbb12)")
    sc = scenario.with_duration(scenario.with_kind(scenario.load("fig10"), "fmi3"), 2.0)
    path = write_ssp(sc, tmp_path / "fig10.ssp", fmu_dir).path
    with zipfile.ZipFile(path) as z, zipfile.ZipFile(z.open("resources/ArmController.fmu")) as fmu:
        assert ET.fromstring(fmu.read("modelDescription.xml")).get("fmiVersion") == "3.0"
    assert main(["run", str(path), "-o", str(tmp_path), "--algorithm", "jacobi", "--no-report"]) == 0
    log = read_log(tmp_path / "fig10.mcap")
    assert set(json.loads(log.metadata["run"]["kinds"]).values()) == {"fmi3"}  # the import says what ran
    ours = log.signal("plant.theta")
    theirs = ecos(path, ["plant.theta"], ours.size)["plant.theta"]
    assert ours.size == 2000 and np.ptp(ours) > 0.01
    print(f"ecos vs armcosim: max |dtheta| = {np.max(np.abs(theirs - ours)):.3g} rad")
    assert np.max(np.abs(theirs - ours)) <= 1e-9, float(np.max(np.abs(theirs - ours)))


def test_a_bad_array_element_is_refused_naming_the_element(fmi3s):
    """Through armcosim's instance: the elements of Af are gathered into one fmi3SetFloat64, and the
    FMU names the element it refuses (the core's check, as in FMI 2.0)."""
    from armcosim.cosim.fmu_open import open_instance
    from armcosim.cosim.instance import FmuCallError

    inst = open_instance(fmi3s["ArmController"], "controller")
    try:
        assert type(inst).__name__ == "Fmu3Instance"
        inst.set_start({"Af[1,1]": -2.0, "Af[12,12]": -3.0, "K3": 1.5})
        assert inst._arrays["Af"][0] == -2.0 and inst._arrays["Af"][143] == -3.0
        with pytest.raises(FmuCallError, match=r"Af\[2,3\] = nan: must be finite"):
            inst.set_start({"Af[2,3]": float("nan")})
    finally:
        inst.close()


def test_an_ssp_export_refuses_an_array_element_ssp_1_cannot_carry(fmi3s, fmu_dir, tmp_path):
    from armcosim import scenario
    from armcosim.errors import ArmcosimError
    from armcosim.exchange.ssp_export import write_ssp

    sc = scenario.with_kind(scenario.load("fig10"), "fmi3")
    with pytest.raises(ArmcosimError, match=r"controller\.K1\[1\] = 5\.0: an element of the FMI 3\.0 array K1"):
        write_ssp(sc, tmp_path / "fig10.ssp", fmu_dir, parameters={"controller.K1[1]": 5.0})
    assert not (tmp_path / "fig10.ssp").exists()


@pytest.mark.parametrize("model", ["ArmController", "ArmPlant"])
def test_the_sources_build_from_the_build_description_with_fmpys_helper(fmi3s, model, tmp_path):
    """What an FMI 3.0 tool does with sources/: fmpy's build_platform_binary reads
    buildDescription.xml (its C files, ARMCOSIM_GLIBC_2_28) and compiles them with CMake; with the
    libm the description names, the rebuilt FMU replays its reference run as the shipped one does."""
    from test_native import rebuilt_with_fmpy

    rebuilt = rebuilt_with_fmpy(fmi3s[model], model, "x86_64-linux", tmp_path)
    got, ref = simulate(model, rebuilt), read_csv(HERE / model / "reference.csv")
    for name in ref.dtype.names:
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-9 * max(1.0, np.max(np.abs(ref[name]))), name


@pytest.mark.parametrize("model", ["ArmController", "ArmOperator"])
def test_both_binaries_export_every_function_fmi3_declares(fmi3s, model, tmp_path):
    """Every function fmpy's fmi3Functions.h declares is exported by the x86_64-linux binary and,
    where a cross compiler is installed, by the x86_64-windows DLL (which needs only KERNEL32 and
    msvcrt): a host that resolves them all finds them all."""
    from armcosim.builder.native import WIN64_CC, fmi_headers

    header = (fmi_headers() / "fmi3Functions.h").read_text()
    declared = set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", header))
    assert len(declared) > 70
    with zipfile.ZipFile(fmi3s[model]) as z:
        z.extractall(tmp_path)
    so = tmp_path / "binaries" / "x86_64-linux" / f"{model}.so"
    linux = set(re.findall(r" T (fmi3\w+)", subprocess.run(["nm", "-D", str(so)], capture_output=True,
                                                           text=True).stdout))
    assert linux == declared
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    if not (shutil.which(WIN64_CC) and objdump):
        pytest.skip(f"no {WIN64_CC} here (Debian: apt-get install gcc-mingw-w64-x86-64): no x86_64-windows binary")
    dump = subprocess.run([objdump, "-p", str(tmp_path / "binaries" / "x86_64-windows" / f"{model}.dll")],
                          capture_output=True, text=True).stdout
    assert set(re.findall(r"\] (fmi3\w+)", dump)) == declared
    assert set(re.findall(r"DLL Name: (\S+)", dump)) == {"KERNEL32.dll", "msvcrt.dll"}
