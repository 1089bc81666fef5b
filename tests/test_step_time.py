"""Step times and real-time pacing (issue 26): each FMU's doStep timed into /step_time by the C
stepper and the Python loop, the budget check on it (a controller made slow on purpose fails it,
the real one passes), and runs paced to the wall clock with their lateness and overruns.

No wall-time limit is asserted: under load a step may take any time. What holds on any machine is
asserted: a paced run cannot finish before its last release, the summary is what the channel
gives, and a doStep that busy-waits 1.5 ms cannot take less."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from armcosim import scenario
from armcosim.cosim import master
from armcosim.errors import ArmcosimError
from armcosim.evaluation.check import run_checks
from armcosim.mcaplog import read_log

DELAY = 1.5e-3  # s: the slow controller's busy wait in every doStep


def _short(duration: float = 0.3, name: str = "fig10"):
    return scenario.with_duration(scenario.load(name), duration)


@pytest.fixture(params=["c", "python"])
def loop(request, monkeypatch):
    """Each test runs with the C stepper and with the Python loop."""
    if request.param == "python":
        monkeypatch.setenv("ARMCOSIM_PYTHON_LOOP", "1")
    return request.param


def test_every_fmus_do_step_is_timed_into_its_own_channel(natives, tmp_path, loop):
    result = master.run(_short(), tmp_path, natives["ArmController"].parent)
    log = read_log(result.log_path)
    times = log.topics["step_time"]
    assert sorted(times) == ["controller_do_step", "plant_do_step", "step", "time"]
    assert np.array_equal(times["time"], log.time("plant")) and times["time"].size == 300
    assert {f: i.unit for f, i in log.fields("step_time").items()} == dict.fromkeys(
        ["controller_do_step", "plant_do_step", "step"], "s")
    assert log.fields("step_time")["controller_do_step"].variable == "controller.fmi2DoStep"
    for name in ("controller_do_step", "plant_do_step"):  # a call takes time, and less than its whole step
        assert np.all(times[name] > 0) and np.all(times[name] <= times["step"]), name
    assert "realtime" not in log.metadata  # not paced
    assert master.run(_short(), tmp_path / "off", natives["ArmController"].parent, step_times=False) \
        and "step_time" not in read_log(tmp_path / "off" / "fig10.mcap").topics


@pytest.fixture(scope="module")
def slow_fmus(natives, tmp_path_factory):
    """The FMU folder with a controller whose doStep busy-waits 1.5 ms: its own shipped sources
    compiled with the test-only ARMCOSIM_TEST_STEP_DELAY_NS (fmus/native/core.c)."""
    from armcosim.builder.native import CFLAGS, compile_library, compiler, fmi_headers

    folder = tmp_path_factory.mktemp("slow")
    for fmu in natives.values():
        shutil.copy(fmu, folder / fmu.name)
    work = tmp_path_factory.mktemp("slow-src")
    with zipfile.ZipFile(natives["ArmController"]) as z:
        z.extractall(work)
    library = work / "ArmController.so"
    compile_library(compiler(), [*CFLAGS, f"-DARMCOSIM_TEST_STEP_DELAY_NS={int(DELAY * 1e9)}",
                                 "-D_POSIX_C_SOURCE=200112L"], sorted((work / "sources").glob("*.c")), library,
                    "the slow controller", "-lm", include=(fmi_headers(), work / "sources"))
    with zipfile.ZipFile(natives["ArmController"]) as src, \
            zipfile.ZipFile(folder / "ArmController.fmu", "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = library.read_bytes() if item.filename == "binaries/linux64/ArmController.so" else src.read(item)
            dst.writestr(item, data)
    return folder


@pytest.mark.parametrize("name", ["fig10", "fig14_2dof"])
def test_a_controller_slower_than_the_budget_fails_the_step_time_check_and_the_real_one_passes(
        natives, slow_fmus, tmp_path, loop, name):
    sc = _short(1.0, name)  # past the checks' settle time: every other check has samples to pass on
    real = read_log(master.run(sc, tmp_path / "real", natives["ArmController"].parent).log_path)
    slow = read_log(master.run(sc, tmp_path / "slow", slow_fmus, build=False).log_path)
    controller = "controller" if name == "fig10" else "controller1"
    assert np.all(slow.topics["step_time"][f"{controller}_do_step"] >= DELAY)  # a busy wait cannot be shorter
    verdicts = run_checks(slow, max_step_time=1e-3)
    [bad] = [r for r in verdicts if not r.passed]  # the step time alone decides: every other check passes
    assert bad.name == "step time" and bad.value >= DELAY
    assert re.search(r"q0\.99 of controller\d?'s doStep", bad.message)  # the worse of fig14's two controllers
    assert "100.00% of steps over 1000 µs" in bad.message
    # the real controller: 1 ms is 10 000 times its typical doStep here; judged at the median, so
    # that no preemption of a loaded machine can decide the test
    [good] = [r for r in run_checks(real, max_step_time=1e-3, step_time_quantile=0.5) if r.name == "step time"]
    assert good.passed and good.value < 1e-3
    # the slow one's simulated channels are the real one's: only the time differs
    angle = "plant.theta" if name == "fig10" else "plant.theta1"
    assert np.array_equal(slow.signal(angle), real.signal(angle))


def test_the_check_on_the_command_line_gates_on_the_step_time(natives, slow_fmus, tmp_path):
    log = master.run(_short(), tmp_path, slow_fmus, build=False).log_path
    cmd = [sys.executable, "-m", "armcosim", "check", str(log), "--max-step-time", "0.001"]
    res = subprocess.run([*cmd, "--junit", str(tmp_path / "j.xml")], capture_output=True, text=True, timeout=300)
    assert res.returncode == 1 and "FAIL  step time: controller, plant: q0.99 of controller's doStep" in res.stdout
    assert 'name="step time"' in (tmp_path / "j.xml").read_text()  # its unit (s) known to the JUnit writer
    res = subprocess.run([*cmd, "--step-time-quantile", "0"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert res.stderr.strip() == "armcosim: error: --step-time-quantile = 0.0 must be > 0 and <= 1"
    off = master.run(_short(), tmp_path / "off", slow_fmus, build=False, step_times=False).log_path
    res = subprocess.run([sys.executable, "-m", "armcosim", "check", str(off), "--max-step-time", "0.001"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 1 and "FAIL  step time: the log has no step times" in res.stdout  # never a pass


def test_a_paced_run_keeps_to_the_wall_clock_and_says_how_late_it_was(natives, tmp_path, loop):
    sc, speed = _short(0.4), 2.0
    result = master.run(sc, tmp_path, natives["ArmController"].parent, realtime=speed)
    log = read_log(result.log_path)
    rt = log.metadata["realtime"]
    assert rt == result.realtime and rt["speed"] == "2" and rt["steps"] == "400"
    # absolute deadlines: step k starts no earlier than k·h/speed after step 0, so the run cannot be faster
    assert float(rt["wall_seconds"]) >= 399 * sc.step / speed
    late, busy = log.topics["step_time"]["lateness"], log.topics["step_time"]["step"]
    assert late.size == 400 and np.all(late >= 0)
    # the summary is what the channel holds (an independent computation from the log)
    assert int(rt["overruns"]) == int(np.count_nonzero(late + busy > sc.step / speed))
    assert float(rt["lateness_p99_s"]) == pytest.approx(float(np.quantile(late, 0.99)), rel=1e-5, abs=1e-9)
    assert float(rt["lateness_max_s"]) == pytest.approx(float(late.max()), rel=1e-5, abs=1e-9)
    assert float(rt["wall_per_sim"]) == pytest.approx(float(rt["wall_seconds"]) / 0.4, rel=1e-5)
    # and the simulation is the unpaced one, bit for bit (in blocks of 100 steps, not 1000)
    fast = read_log(master.run(sc, tmp_path / "fast", natives["ArmController"].parent).log_path)
    for topic, fields in fast.topics.items():
        if topic != "step_time":
            for name, values in fields.items():
                assert np.array_equal(values, log.topics[topic][name]), (topic, name)
    assert log.metadata["final"] == fast.metadata["final"] and not log.problems


def test_bad_speeds_are_refused_naming_the_option(natives, tmp_path):
    with pytest.raises(ArmcosimError, match=r"realtime speed = 0: must be a finite number > 0"):
        master.run(_short(), tmp_path, natives["ArmController"].parent, realtime=0)
    res = subprocess.run([sys.executable, "-m", "armcosim", "run", "fig10", "--speed", "-1", "-o", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and res.stderr.strip().startswith("armcosim: error: --speed -1: must be a finite "
                                                                 "number > 0")
    assert not list(Path(tmp_path).iterdir())  # refused before anything was written


def test_the_command_line_prints_the_paced_runs_summary(natives, tmp_path):
    res = subprocess.run([sys.executable, "-m", "armcosim", "run", "fig10", "--realtime", "--speed", "4",
                          "--duration", "0.2", "--no-report", "-o", str(tmp_path),
                          "--fmus", str(natives["ArmController"].parent)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    log = read_log(tmp_path / "fig10.mcap")
    rt = log.metadata["realtime"]
    assert f"paced at 4x real time: {rt['overruns']} of 200 steps overran" in res.stdout


def test_the_report_shows_the_step_time_distribution_against_the_sample_period(natives, tmp_path):
    from saved_figures import saved_figures

    from armcosim.evaluation.report import STEP_TIMES_TITLE, write_run_report

    log = read_log(master.run(_short(0.2), tmp_path, natives["ArmController"].parent, realtime=4.0).log_path)
    part = write_run_report(log, tmp_path / "r")
    rows = {row[0]: row for row in part["timing"]}
    v = log.topics["step_time"]["controller_do_step"]
    assert rows["controller_do_step"][2] == f"{np.quantile(v, 0.99) * 1e6:.3g}"  # p99, µs
    assert rows["controller_do_step"][4] == f"{np.quantile(v, 0.99) / 1e-3:.2%}"  # of the 1 ms period
    assert set(rows) == {"timed", "controller_do_step", "plant_do_step", "step", "lateness", "paced at 4x"}
    assert f"{STEP_TIMES_TITLE}:" in (tmp_path / "r" / "fig10.md").read_text()
    _, figure, _ = saved_figures(write_run_report, log, tmp_path / "r2")  # time response, step times, layout
    labels = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert labels[-1] == "sample period 1 ms: the budget" and labels[0].startswith("controller_do_step: p50")
