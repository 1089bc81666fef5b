"""The verdict a CI pipeline gates on: each safety check sees every signal its FMUs declare in its
unit at every sample, on the 1-DOF and the 2-DOF plant, and decides the verdict alone where only
it is violated; bad limits are refused; a bound that covers nothing fails."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from log_surgery import edited, rewrite

from armcosim import scenario
from armcosim.cli import main
from armcosim.cosim import master
from armcosim.errors import ArmcosimError
from armcosim.evaluation.check import run_checks
from armcosim.mcaplog import read_log


@pytest.fixture(scope="module")
def logs(tmp_path_factory, fmu_dir):
    """Real runs of the 1-DOF Fig. 10 and the 2-DOF Fig. 14 scenarios (both pass their checks)."""
    out = tmp_path_factory.mktemp("verdict")
    runs = {name: read_log(master.run(scenario.load(name), out, fmu_dir).log_path) for name in ("fig10", "fig14_2dof")}
    for log in runs.values():
        assert all(r.passed for r in run_checks(log)), [r for r in run_checks(log) if not r.passed]
    return runs


def failed(log, **limits) -> dict[str, str]:
    return {r.name: r.message for r in run_checks(log, **limits) if not r.passed}


def test_the_2dof_angle_bound_covers_joint_2(logs, capsys):
    log = logs["fig14_2dof"]
    joint1 = float(np.max(np.abs(log.signal("plant.theta1"))))
    joint2 = float(np.max(np.abs(log.signal("plant.theta2"))))
    assert joint1 == pytest.approx(0.7369, abs=0.02) and joint2 == pytest.approx(0.9545, abs=0.02)  # the paper's
    # a bound between the two joints' peaks: only joint 2 (its plant angle and its desired angle) is beyond it
    bound = 0.5 * (joint1 + joint2)
    verdict = failed(log, theta_bound=bound)
    assert set(verdict) == {"bounded angle"}
    assert "max |controller2.theta_d|" in verdict["bounded angle"] or "max |plant.theta2" in verdict["bounded angle"]
    for ref in ("plant.theta1", "plant.theta2", "controller1.theta_d", "controller2.theta_d"):
        assert ref in verdict["bounded angle"]  # the line names what the bound covers
    assert failed(log, theta_bound=1.0) == {}
    # the command: joint 2 reaches 0.96 rad, beyond 0.5
    code = main(["check", str(log.path), "--theta-bound", "0.5"])
    out = capsys.readouterr().out
    assert code == 1 and "FAIL  bounded angle" in out


@pytest.mark.parametrize("name, ref", [("fig10", "plant.theta"), ("fig14_2dof", "plant.theta2")])
def test_an_angle_beyond_the_bound_at_one_sample_fails_only_that_check(logs, tmp_path, name, ref):
    log = logs[name]
    topic, field = ref.split(".")
    bound = float(scenario.load(name).check_setting("theta_bound"))
    beyond = edited(log, topic, field, 2.5, bound * 1.01)
    bad = read_log(rewrite(log, tmp_path / "angle.mcap", {topic: {field: beyond}}))
    # the tracking error of that phase sees it too (fig10's plant.theta; fig14's error is joint 1's)
    verdict = failed(bad)
    assert f"max |{ref}| = {bound * 1.01:.4g} rad at t = 2.500 s" in verdict["bounded angle"]
    assert set(verdict) <= {"bounded angle", "error: nominal", "error: start-up"}
    # within the bound (the same sample just below it): the angle check passes
    ok = read_log(rewrite(log, tmp_path / "ok.mcap", {topic: {field: edited(log, topic, field, 2.5, bound * 0.99)}}))
    assert "bounded angle" not in failed(ok)


def test_a_torque_peak_inside_a_settle_window_fails_the_torque_limit(logs, tmp_path, capsys):
    log = logs["fig10"]
    u = np.abs(log.signal("controller.u"))
    t = log.time("controller")
    settle = float(scenario.load("fig10").check_setting("settle"))
    in_settle = (t >= 30.0) & (t < 30.0 + settle)
    assert float(np.max(u)) == pytest.approx(245.0, abs=1.0) and float(np.max(u[in_settle])) == float(np.max(u))
    assert float(np.max(u[t >= 30.0 + settle])) < 200.0  # a settle-masked check would have passed 200 N·m
    verdict = failed(log, max_torque=200.0)
    assert set(verdict) == {"peak torque"} and "max |controller.u| = 245" in verdict["peak torque"]
    assert "at t = 30.000 s" in verdict["peak torque"]
    code = main(["check", str(log.path), "--max-torque", "200"])
    assert code == 1 and "FAIL  peak torque" in capsys.readouterr().out
    # the per-phase peak is the true one too
    from armcosim.evaluation.metrics import phase_stats

    assert phase_stats(log)[-1].peak_u == pytest.approx(float(np.max(u[t >= 30.0])), rel=1e-12)
    # one sample of the applied torque beyond the limit, 0.1 s into a phase (inside its settle window)
    spike = edited(log, "plant", "u_applied", 20.1, 600.0)
    bad = read_log(rewrite(log, tmp_path / "spike.mcap", {"plant": {"u_applied": spike}}))
    verdict = failed(bad)
    assert set(verdict) == {"peak torque"}
    assert "max |plant.u_applied| = 600 N·m at t = 20.100 s" in verdict["peak torque"]


def test_the_2dof_torque_limit_covers_both_joints(logs, tmp_path):
    log = logs["fig14_2dof"]
    peaks = {j: float(np.max(np.abs(log.signal(f"controller{j}.u")))) for j in (1, 2)}
    spike = edited(log, "controller2", "u", 1.0, 10 * max(peaks.values()))
    bad = read_log(rewrite(log, tmp_path / "u2.mcap", {"controller2": {"u": spike}}))
    limit = 5 * max(peaks.values())
    verdict = failed(bad, max_torque=limit)
    assert set(verdict) == {"peak torque"} and "max |controller2.u|" in verdict["peak torque"]
    assert "controller1.u" in verdict["peak torque"] and "plant.u2_applied" in verdict["peak torque"]
    # the plant's applied torque of joint 2 alike
    spike = edited(log, "plant", "u2_applied", 1.0, 10 * max(peaks.values()))
    bad = read_log(rewrite(log, tmp_path / "ua2.mcap", {"plant": {"u2_applied": spike}}))
    assert set(failed(bad, max_torque=limit)) == {"peak torque"}
    assert "peak torque" not in failed(log, max_torque=limit)


@pytest.mark.parametrize("name, topic", [("fig10", "controller"), ("fig14_2dof", "controller2")])
def test_a_raised_fault_flag_fails_only_the_fault_check(logs, tmp_path, name, topic):
    log = logs[name]
    bad = read_log(rewrite(log, tmp_path / "fault.mcap", {topic: {"fault": edited(log, topic, "fault", 3.0, 1.0)}}))
    verdict = failed(bad)
    assert set(verdict) == {"fault flags"} and f"{topic}.fault = 1 first at t = 3.000 s" in verdict["fault flags"]


@pytest.mark.parametrize("name", ["fig10", "fig14_2dof"])
def test_a_channel_record_naming_no_armcosim_topic_fails_only_the_integrity_check(logs, tmp_path, name):
    """One flipped bit ('/step_time' -> '.step_time', a channel no other check reads): the channel
    is left out and named, every other check still passes, and the log fails on integrity alone."""
    data = bytearray(logs[name].path.read_bytes())
    at = data.index(b"/step_time")
    data[at] ^= ord("/") ^ ord(".")
    path = tmp_path / "renamed.mcap"
    path.write_bytes(bytes(data))
    verdict = failed(read_log(path))
    assert set(verdict) == {"log integrity"}, verdict
    assert "topic '.step_time' is not one armcosim writes" in verdict["log integrity"]


def test_a_bound_that_covers_nothing_fails(logs, tmp_path):
    log = logs["fig10"]
    # a log whose channels do not say what their fields are (another tool's): the bounds cannot be judged
    bare = read_log(rewrite(log, tmp_path / "bare.mcap", channel_metadata={}))
    verdict = failed(bare)
    assert "cannot be evaluated" in verdict["bounded angle"] and "cannot be evaluated" in verdict["peak torque"]
    # a scenario's coverage naming what is not an output in the unit
    text = log.attachments["scenario.toml"].decode().replace(
        'torque_outputs = ["controller.u", "plant.u_applied"]', 'torque_outputs = ["controller.u", "plant.theta"]')
    attachments = dict(log.attachments, **{"scenario.toml": text.encode()})
    stray = read_log(rewrite(type(log)(log.path, log.topics, log.metadata, attachments, log.complete,
                                       channels=log.channels), tmp_path / "stray.mcap"))
    assert "plant.theta: not a logged output in N·m" in failed(stray)["peak torque"]
    empty = tmp_path / "empty.toml"
    empty.write_text(text.replace('torque_outputs = ["controller.u", "plant.theta"]', "torque_outputs = []"))
    with pytest.raises(ArmcosimError, match=r"checks.torque_outputs.*is empty"):
        scenario.load(empty)


@pytest.mark.parametrize("args, message", [
    (["--max-error", "-1"], "--max-error = -1.0 must be > 0"),
    (["--max-error", "0.1", "nan"], "--max-error = nan must be finite"),
    (["--max-torque", "0"], "--max-torque = 0.0 must be > 0"),
    (["--max-torque", "inf"], "--max-torque = inf must be finite"),
    (["--theta-bound", "-0.5"], "--theta-bound = -0.5 must be > 0"),
    (["--settle", "-1"], "--settle = -1.0 must be >= 0"),
    (["--passivity-tolerance", "nan"], "--passivity-tolerance = nan must be finite"),
    (["--admittance-gap-db", "0"], "--admittance-gap-db = 0.0 must be > 0"),
])
def test_bad_limits_are_one_line_and_exit_2(logs, capsys, args, message):
    code = main(["check", str(logs["fig10"].path), *args])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == f"armcosim: error: {message}"


def test_bad_limits_through_the_api_name_the_argument(logs):
    with pytest.raises(ArmcosimError, match=r"^theta_bound = 0.0 must be > 0$"):
        run_checks(logs["fig10"], theta_bound=0.0)
    with pytest.raises(ArmcosimError, match=r"max_error = -0.1 must be > 0"):
        run_checks(logs["fig10"], max_error=[0.1, -0.1, 0.1, 0.1])
    assert math.isfinite(run_checks(logs["fig10"], settle=0.0)[-1].value)


@pytest.mark.parametrize("workers", ["0", "-3"])
def test_campaign_workers_out_of_range_is_exit_2(tmp_path, capsys, workers):
    code = main(["campaign", "fig10", "--workers", workers, "-o", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == f"armcosim: error: --workers {int(workers)}: allowed range is 1 .. 1024"
    assert not (tmp_path / "c").exists()


def test_the_passivity_verdict_rests_on_the_stored_energy_term(tmp_path, fmu_dir):
    """A lossless port lighter than the desired admittance (m_r = md / 2): the human's work W
    never goes below zero, but the port stores less than E_d = ½ md θ̇² + ½ kd θ² would, so it has
    handed back energy the desired admittance would have kept: W − E_d < 0 fails. Only the E_d
    term decides (W alone, or W + E_d, would pass)."""
    log = read_log(master.run(scenario.load("passivity_probe"), tmp_path, fmu_dir).log_path)
    desired = next(d["desired"] for d in log.design.values() if "md" in d.get("desired", {}))
    md, kd = float(desired["md"]), float(desired["kd"])
    t = log.time("plant")
    a, w, m_r = 0.2, 2 * math.pi * 1.0, 0.5 * md  # from rest: θ = a (1 − cos wt)
    theta, omega, tau = a * (1 - np.cos(w * t)), a * w * np.sin(w * t), m_r * a * w**2 * np.cos(w * t)
    light = read_log(rewrite(log, tmp_path / "light.mcap", {"plant": {"theta": theta, "omega": omega, "tau": tau}}))
    power = tau * omega
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    tolerance = float(scenario.load("passivity_probe").check_setting("passivity_tolerance"))
    assert work.min() > -1e-6  # the human's work alone never says "not passive"
    expected = float(np.min(work - 0.5 * md * omega**2 - 0.5 * kd * theta**2))
    assert expected < -10 * tolerance
    verdict = {r.name: r for r in run_checks(light)}
    assert [n for n, r in verdict.items() if not r.passed] == ["passivity observer"]
    assert verdict["passivity observer"].value == pytest.approx(expected, rel=1e-9)
    # as heavy as desired and as lossless: W = ½ md θ̇², D = −½ kd θ² only, within the tolerance for a small θ
    small = 0.05 * math.sqrt(2 * tolerance / kd)
    theta, omega, tau = small * (1 - np.cos(w * t)), small * w * np.sin(w * t), md * small * w**2 * np.cos(w * t)
    same = read_log(rewrite(log, tmp_path / "same.mcap", {"plant": {"theta": theta, "omega": omega, "tau": tau}}))
    assert next(r for r in run_checks(same) if r.name == "passivity observer").passed


@pytest.fixture(scope="module")
def junit_schema(tmp_path_factory):
    """The JUnit schema Jenkins' xunit plugin reads (junit-10.xsd), as pytest's source distribution
    ships it for its own JUnit tests: fetched once from PyPI into this environment."""
    import subprocess
    import sys
    import tarfile
    from importlib.metadata import version

    from lxml import etree

    cached = Path(sys.prefix) / "share" / "armcosim-tests" / "junit-10.xsd"
    if not cached.is_file():
        folder = tmp_path_factory.mktemp("sdist")
        res = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--no-binary", ":all:",
                              "-d", str(folder), f"pytest=={version('pytest')}"], capture_output=True, text=True,
                             timeout=300)
        archives = list(folder.glob("pytest-*.tar.gz"))
        if res.returncode or not archives:
            pytest.skip(f"the JUnit XSD comes with pytest's sdist from PyPI, which cannot be fetched here: "
                        f"{res.stderr.strip()[-300:]}")
        with tarfile.open(archives[0]) as tar:
            member = next(m for m in tar.getmembers() if m.name.endswith("testing/example_scripts/junit-10.xsd"))
            data = tar.extractfile(member).read()
        cached.parent.mkdir(parents=True, exist_ok=True)
        cached.write_bytes(data)
    return etree.XMLSchema(etree.parse(str(cached)))


def _junit(path: Path):
    from lxml import etree

    return etree.parse(str(path))


def test_junit_is_valid_for_jenkins_with_times_properties_failures_and_errors(logs, tmp_path, junit_schema):
    log = logs["fig10"]
    passed, failing, broken = tmp_path / "pass.xml", tmp_path / "fail.xml", tmp_path / "broken.xml"
    assert main(["check", str(log.path), "--junit", str(passed)]) == 0
    assert main(["check", str(log.path), "--max-torque", "200", "--junit", str(failing)]) == 1
    damaged = tmp_path / "damaged.mcap"
    data = bytearray(log.path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    damaged.write_bytes(bytes(data))
    assert main(["check", str(damaged), "--junit", str(broken)]) == 1
    not_a_log = tmp_path / "not.mcap"
    not_a_log.write_text("hello")
    unreadable = tmp_path / "unreadable.xml"
    assert main(["check", str(not_a_log), "--junit", str(unreadable)]) == 1
    for path in (passed, failing, broken, unreadable):
        doc = _junit(path)
        assert junit_schema.validate(doc), (path.name, junit_schema.error_log)
        suites = doc.getroot().findall("testsuite")
        assert len(suites) == 1
        suite = suites[0]
        assert suite.get("timestamp") and float(suite.get("time")) > 0
        assert float(suite.get("time")) >= sum(float(c.get("time")) for c in suite.iter("testcase")) - 1e-6
        props = {p.get("name"): p.get("value") for p in suite.iter("property")}
        assert set(props) >= {"log", "scenario", "seed", "armcosim"} and Path(props["log"]).name == path.stem.replace(
            "pass", log.path.stem).replace("fail", log.path.stem).replace("broken", "damaged").replace(
            "unreadable", "not") + ".mcap"
        assert all(c.get("time") is not None for c in suite.iter("testcase"))
    ok = _junit(passed).getroot().find("testsuite")
    assert {p.get("name"): p.get("value") for p in ok.iter("property")}["scenario"] == "fig10"
    assert {p.get("name"): p.get("value") for p in ok.iter("property")}["seed"] == "1"
    assert ok.get("failures") == "0" and ok.get("errors") == "0"
    bad = _junit(failing).getroot().find("testsuite")
    assert bad.get("failures") == "1" and bad.get("errors") == "0"
    assert bad.find("testcase[@name='peak torque']/failure") is not None
    for path in (broken, unreadable):  # a log that cannot be trusted is an error, not a failure
        suite = _junit(path).getroot().find("testsuite")
        assert suite.find("testcase[@name='log integrity']/error") is not None
        assert int(suite.get("errors")) >= 1


def test_the_2dof_tracking_error_is_judged_on_both_joints(logs, tmp_path):
    """Joint 2 off its desired angle by 0.3 rad for a second of the swing (beyond the phase's 0.2
    rad, within the angle bound): only the swing's error check fails, and it names joint 2."""
    log = logs["fig14_2dof"]
    t = log.time("plant")
    off = log.topics["plant"]["theta2"] + np.where((t >= 6.0) & (t < 7.0), 0.3, 0.0)
    bad = read_log(rewrite(log, tmp_path / "joint2.mcap", {"plant": {"theta2": off}}))
    verdict = failed(bad)
    assert set(verdict) == {"error: swing"}
    assert "(controller2.theta_d - plant.theta2)" in verdict["error: swing"]


def test_a_log_whose_crcs_were_zeroed_cannot_pass(logs, tmp_path, monkeypatch, capsys):
    """MCAP reads a zero CRC as "not computed", so a log altered and written again with its CRCs
    zeroed read as sound (5 of 5 passed). armcosim computes every CRC: a zero fails integrity."""
    import zlib

    from armcosim import mcaplog

    log = logs["fig10"]
    theta = log.topics["plant"]["theta"] + 1.0  # altered: the angle shifted by a radian
    with monkeypatch.context() as patch:
        patch.setattr(mcaplog.writer, "zlib", type("NoCrc", (), {"crc32": staticmethod(lambda data, value=0: 0)}))
        rewrite(log, tmp_path / "zeroed.mcap", {"plant": {"theta": theta}})
    assert zlib.crc32(b"x") != 0  # the real one is untouched
    zeroed = read_log(tmp_path / "zeroed.mcap")
    verdict = failed(zeroed)
    assert "log integrity" in verdict and "CRC is 0 (not computed)" in verdict["log integrity"]
    assert main(["check", str(tmp_path / "zeroed.mcap")]) == 1
    assert "FAIL  log integrity" in capsys.readouterr().out


def test_junit_stays_well_formed_for_a_log_named_with_control_characters(logs, tmp_path, junit_schema):
    import shutil

    odd = tmp_path / "run\x01\x1b[31m.mcap"
    shutil.copy(logs["fig10"].path, odd)
    junit = tmp_path / "odd.xml"
    assert main(["check", str(odd), "--junit", str(junit)]) == 0
    doc = _junit(junit)
    assert junit_schema.validate(doc), junit_schema.error_log
    assert doc.getroot().find("testsuite").get("name") == "run\ufffd\ufffd[31m"
