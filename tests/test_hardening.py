"""What once crashed a host, hung a campaign or wrote outside -o, reproduced from outside (a child
process that drives the native FMU through fmpy, as any FMI tool would): each must now end in a
logged error or a correct result, never a segmentation fault."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest


def _host(code: str, tmp_path) -> subprocess.CompletedProcess:
    """``code`` in a child Python (a crash there is a negative return code, not a dead test run)."""
    script = tmp_path / "host.py"
    script.write_text(textwrap.dedent(code))
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)


def _design(tmp_path, nf: int) -> str:
    """A design file whose regulator has order ``nf`` (stable: −(i + 1) on the diagonal)."""
    af = (-np.diag(np.arange(1.0, nf + 1))).tolist()
    gains = {"K1": [-966.6743, -42.4026], "L": [39.3831, 778.6601], "K2": [966.6743, 42.4026], "K3": 4.0,
             "Af": af, "Bf": [[1.0]] * nf, "Cf": [[0.0] * nf]}
    path = tmp_path / f"design-{nf}.json"
    path.write_text(json.dumps({"gains": gains}))
    return str(path)


@pytest.mark.parametrize("nf, accepted", [(12, True), (13, False), (40, False)])
def test_a_design_file_with_too_many_regulator_rows_is_refused_not_a_crash(natives, tmp_path, nf, accepted):
    """design_json.c wrote a 13th Af row past its 144-double array before the order check."""
    res = _host(f"""
        from fmpy import simulate_fmu
        try:
            simulate_fmu({str(natives["ArmController"])!r}, stop_time=0.01, output_interval=0.001,
                         start_values={{"design_file": {_design(tmp_path, nf)!r}}})
            print("ACCEPTED")
        except Exception as exc:
            print("REFUSED", exc)
    """, tmp_path)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    if accepted:
        assert "ACCEPTED" in res.stdout, res.stdout + res.stderr
    elif nf == 13:  # rows that fit a row's buffer: refused by the order check, before the 13th is stored
        assert "REFUSED" in res.stdout and "regulator order exceeds 12" in res.stdout + res.stderr
    else:  # rows longer than any regulator's
        assert "REFUSED" in res.stdout and "gains Af" in res.stdout + res.stderr


STATE_HOST = """
    import shutil, sys
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from armcosim.runtime.signal_table import encode

    fmu, folder = sys.argv[1], sys.argv[2]
    unzipped = str(extract(fmu, folder))
    table = np.column_stack([np.arange(100) * 0.5, np.ones(100)])  # column 0: 0.5 k at row k
    open(unzipped + "/resources/signals.bin", "wb").write(encode(table, 1e-3))
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def instance(name):
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        s.instantiate()
        return s

    a = instance("a")
    a.setInteger([vr["column"]], [0])
    a.setupExperiment(startTime=0.0)
    a.enterInitializationMode()
    a.exitInitializationMode()
    for k in range(5):
        a.doStep(k * 1e-3, 1e-3)
    state = a.getFMUstate()
    blob = a.serializeFMUstate(state)
    a.reset()  # frees the table; the state names its column
    a.setFMUstate(state)
    a.doStep(5e-3, 1e-3)
    after_reset = a.getReal([vr["value"]])[0]
    b = instance("b")  # a fresh instance that never loaded the table
    b.setFMUstate(b.deSerializeFMUstate(blob))
    b.doStep(5e-3, 1e-3)
    fresh = b.getReal([vr["value"]])[0]
    print("VALUES", after_reset, fresh)
"""


def test_a_signal_state_restored_after_reset_or_into_a_fresh_instance_steps(natives, tmp_path):
    """ArmSignal kept its table outside the state: GetFMUstate, Reset, SetFMUstate, DoStep (or a
    state deserialised into a fresh instance) dereferenced a table that was not loaded."""
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(STATE_HOST), str(natives["ArmSignal"]),
                          str(tmp_path / "u")], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.returncode, res.stdout[-1000:], res.stderr[-2000:])
    values = [float(v) for v in res.stdout.split("VALUES")[1].split()]
    assert values == [2.5, 2.5]  # the step from t = 5 ms holds the row of 5 ms: 0.5 · 5


def test_a_state_whose_bytes_were_edited_is_refused_not_read_out_of_bounds(natives, tmp_path):
    """DeSerializeFMUstate checked only the header: a table column or a law index from edited
    bytes was then used as an index. The bytes to edit are found by difference: two states that
    differ only in that variable."""
    res = _host(f"""
        import struct
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        def blob(model, path, name, setter, value):
            md = read_model_description(path)
            s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, {str(tmp_path)!r} + "/" + name),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            s.instantiate()
            vr = {{v.name: v.valueReference for v in md.modelVariables}}
            setter(s, vr, value)
            return s, bytes(s.serializeFMUstate(s.getFMUstate()))

        cases = (
            ("ArmSignal", {str(natives["ArmSignal"])!r}, lambda s, vr, v: s.setInteger([vr["column"]], [v]), 0, 1),
            ("ArmController", {str(natives["ArmController"])!r},
             lambda s, vr, v: s.setString([vr["law"]], [v]), "complementary", "pd"),
        )
        for model, path, setter, one, other in cases:
            s, a = blob(model, path, model + "a", setter, one)
            _, b = blob(model, path, model + "b", setter, other)
            at = next(i for i in range(len(a)) if a[i] != b[i]) // 4 * 4  # the int32 that differs
            edited = bytearray(a)
            edited[at:at + 4] = struct.pack("<i", -7)
            try:
                s.deSerializeFMUstate(bytes(edited))
                print(model, "ACCEPTED")
            except Exception:
                print(model, "REFUSED")
    """, tmp_path)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert "ArmSignal REFUSED" in res.stdout and "ArmController REFUSED" in res.stdout, res.stdout + res.stderr
    assert "out of range" in res.stdout + res.stderr


def _armcosim(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "armcosim", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def test_a_link_at_the_log_path_is_replaced_never_written_through(fmu_dir, tmp_path):
    from armcosim.mcaplog import read_log

    out, target = tmp_path / "out", tmp_path / "precious.txt"
    out.mkdir()
    target.write_text("keep me")
    (out / "fig10.mcap").symlink_to(target)
    proc = _armcosim("run", "fig10", "-o", str(out), "--fmus", str(fmu_dir), "--no-report")
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert target.read_text() == "keep me"
    assert not (out / "fig10.mcap").is_symlink()
    log = read_log(out / "fig10.mcap")
    assert log.complete and not log.problems


def test_two_runs_into_one_name_each_write_a_whole_log(fmu_dir, tmp_path):
    """Written in place, the two interleaved their bytes and the file left failed its CRC."""
    from armcosim.mcaplog import read_log

    runs = [_armcosim("run", "fig10", "-o", str(tmp_path), "--fmus", str(fmu_dir), "--no-report", "--seed", str(s))
            for s in (1, 2)]
    for proc in runs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    log = read_log(tmp_path / "fig10.mcap")
    assert log.complete and not log.problems and log.info["seed"] in ("1", "2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig10.layout.json", "fig10.mcap"]  # no partial file left
    assert json.loads((tmp_path / "fig10.layout.json").read_text())["configById"]  # one whole layout, too


def test_a_killed_run_leaves_the_earlier_log_whole_and_its_own_as_a_partial_file(fmu_dir, tmp_path):
    import re
    import signal

    from armcosim import scenario
    from armcosim.mcaplog import read_log

    # 200 s on the pythonfmu kind: about 1.3 s of stepping after the 50 % mark, when the kill lands
    text = scenario.resolve("fig10").read_text(encoding="utf-8")
    long = tmp_path / "src" / "fig10.toml"
    long.parent.mkdir()
    long.write_text(re.sub(r"^duration = .*$", "duration = 200.0", text, count=1, flags=re.M), encoding="utf-8")
    first = _armcosim("run", "fig10", "-o", str(tmp_path), "--fmus", str(fmu_dir), "--no-report")
    assert first.wait(timeout=300) == 0
    before = (tmp_path / "fig10.mcap").read_bytes()
    proc = _armcosim("run", str(long), "-o", str(tmp_path), "--fmus", str(fmu_dir), "--no-report", "--seed", "9",
                     "--fmu-kind", "python")
    for line in proc.stderr:  # the run is under way and has flushed half of its blocks
        if "50%" in line:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert (tmp_path / "fig10.mcap").read_bytes() == before
    partial = list(tmp_path.glob(".fig10.mcap.*.part"))
    assert len(partial) == 1
    log = read_log(partial[0])  # readable up to its last chunk, and says it is cut short
    assert not log.complete and log.topics["plant"]["time"].size >= 100_000 and log.info["seed"] == "9"


@pytest.mark.parametrize("model", ["ArmController", "ArmPlant", "ArmOperator"])
def test_a_step_that_jumps_forward_in_time_is_refused_in_bounded_time(kind_fmus, model):
    """The native controller ran every sample between: doStep(t = 1e4) took 7.4 s, 1e9 would take
    days. FMI 2.0 has a step start where the last one ended; a gap is refused, as is going back."""
    from drive import Driver

    from armcosim.cosim.fmu_instance import FmuInstance
    from armcosim.cosim.instance import FmuCallError

    inst = FmuInstance(kind_fmus[model], "x")
    inst.initialise(0.0, 1e12)
    d = Driver(inst)
    d.step(0.0, 1e-3)
    d.step(1e-3, 1e-3)
    with pytest.raises(FmuCallError, match=r"the last step ended at t = 0\.002.*go unsimulated"):
        d.step(1e9, 1e-3)
    inst.close()
    fresh = FmuInstance(kind_fmus[model], "y")  # nor may the first step start after the experiment's start
    fresh.initialise(0.0, 1e12)
    with pytest.raises(FmuCallError, match="go unsimulated"):
        Driver(fresh).step(1e4, 1e-3)
    fresh.close()


def _loop_of(log_path) -> str:
    from armcosim.mcaplog import read_log

    return read_log(log_path).metadata["result"]["loop"]


def test_a_cached_stepper_with_altered_bytes_is_never_loaded(natives, fmu_dir, tmp_path):
    """The C stepper was trusted by its file name: a cached library whose bytes changed crashed
    the run. Its name records its bytes now; an altered one is passed over and built again."""
    import os
    import shutil

    from armcosim import scenario
    from armcosim.cosim import master, native_loop

    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus)
    good = native_loop.library(fmus)
    data = bytearray(good.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = b"\xcc" * 64  # int3 over a stretch of code
    good.write_bytes(bytes(data))
    assert not native_loop.verified(good)
    res = master.run(scenario.load("passivity_probe"), tmp_path / "out", str(fmus))
    assert res.completed and _loop_of(res.log_path) == "native"
    rebuilt = [p for p in (fmus / native_loop.STEPPER_FOLDER).glob("armcosim-loop-*.so") if native_loop.verified(p)]
    assert len(rebuilt) == 1 and rebuilt[0].read_bytes() != bytes(data)
    os.remove(good)


def test_a_stepper_without_its_entry_point_leaves_the_run_to_the_python_loop(natives, fmu_dir, tmp_path):
    import hashlib
    import shutil
    import subprocess

    from armcosim import scenario
    from armcosim.builder.native import compiler
    from armcosim.cosim import master, native_loop

    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus, ignore=shutil.ignore_patterns("armcosim-loop-*"))
    (tmp_path / "other.c").write_text("int something_else(void) { return 1; }\n")
    lib = tmp_path / "other.so"
    subprocess.run([compiler(), "-shared", "-fPIC", str(tmp_path / "other.c"), "-o", str(lib)], check=True)
    name = f"{native_loop.library_stem()}-{hashlib.sha256(lib.read_bytes()).hexdigest()[:16]}.so"
    (fmus / native_loop.STEPPER_FOLDER).mkdir(exist_ok=True)
    shutil.copy(lib, fmus / native_loop.STEPPER_FOLDER / name)
    res = master.run(scenario.load("passivity_probe"), tmp_path / "out", str(fmus))
    assert res.completed and _loop_of(res.log_path) == "python"


def test_a_read_only_fmu_folder_builds_the_stepper_in_the_scratch_folder(natives, fmu_dir, tmp_path):
    """As documented: the compiler cannot write into a read-only FMU folder, so the stepper is
    built in the scratch folder (it was a compile error, and the run fell back to the Python loop)."""
    import os
    import shutil

    from armcosim import scenario
    from armcosim.cosim import master, native_loop
    from armcosim.filesystem import scratch

    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a read-only tmpfs needs root (CI runs as root)")
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=20m", "tmpfs", str(ro)]).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        shutil.copytree(fmu_dir, ro / "fmus", ignore=shutil.ignore_patterns("armcosim-loop-*"))
        subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
        for old in scratch.folder().glob(f"{native_loop.library_stem()}-*.so"):
            old.unlink()
        res = master.run(scenario.load("passivity_probe"), tmp_path / "out", str(ro / "fmus"), build=False)
        assert res.completed and _loop_of(res.log_path) == "native"
        assert [p.parent for p in scratch.folder().glob(f"{native_loop.library_stem()}-*.so")] == [scratch.folder()]
    finally:
        subprocess.run(["umount", "-l", str(ro)], check=False)


def test_a_log_named_with_html_reaches_the_report_as_text_not_markup(fmu_dir, tmp_path):
    """A log's file name went into report.md as it stood: HTML in it was markup there."""
    import shutil

    from armcosim import scenario
    from armcosim.cli import main
    from armcosim.cosim import master

    log = master.run(scenario.load("passivity_probe"), tmp_path, fmu_dir).log_path
    odd = tmp_path / "x<img src=y onerror=alert(1)>`).mcap"
    shutil.copy(log, odd)
    assert main(["report", str(odd), "-o", str(tmp_path / "r")]) == 0
    for page in ("report.md", "index.html"):
        text = (tmp_path / "r" / page).read_text(encoding="utf-8")
        assert "<img src=y" not in text and "&lt;img src=y onerror=alert(1)&gt;" in text, page
