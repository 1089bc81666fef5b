"""Co-simulation of the FMUs by the master: the paper's Fig. 10 claims, and the master's own promises."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from loop_scenario import write_loop
from readme_numbers import check

from armcosim import scenario
from armcosim.cosim import master
from armcosim.errors import ArmcosimError
from armcosim.evaluation.check import run_checks
from armcosim.evaluation.metrics import phase_stats
from armcosim.mcaplog import read_log

CHECKS = "[checks]\nmax_error = 0.5"
SWITCHED_DISTURBANCE = """
[[inputs]]
name = "disturbance"
to = "plant.d"
enabled = false
signal = [{ kind = "step", amplitude = -5.0 }, { kind = "sin_of", of = "plant.theta", amplitude = 30.0 }]
[[events]]
time = 1.0
enable = ["disturbance"]
[[events]]
time = 2.5
disable = ["disturbance"]
"""


def write(tmp_path, **changes):
    return scenario.load(write_loop(tmp_path, **changes))


@pytest.fixture(scope="module")
def fig10(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("fig10")
    result = master.run(scenario.load("fig10"), out, fmu_dir)
    return result, read_log(result.log_path)


def test_fig10_regulator_cuts_the_disturbed_error_at_least_threefold(fig10):
    result, log = fig10
    assert result.completed
    s = {st.name: st for st in phase_stats(log, settle=0.5)}
    ratio = s["disturbed"].max_error / s["disturbed + regulator"].max_error
    assert ratio >= 3.0, ratio
    # and it leaves the nominal performance alone: both nominal phases are tiny next to the disturbed
    assert s["nominal"].max_error < 0.01 * s["disturbed"].max_error
    assert s["nominal + regulator"].max_error <= 1.5 * s["nominal"].max_error


def test_fig10_readme_table_and_ratio_are_what_the_run_gives(fig10):
    stats = {s.name: s for s in phase_stats(fig10[1])}
    for label, phase in (("nominal \\(u = u1 \\+ u3\\)", "nominal"), ("\\+ regulator", "nominal + regulator"),
                         ("disturbed", "disturbed"), ("disturbed \\+ regulator", "disturbed + regulator")):
        check(rf"\n\| {label} \| {{n}} \| {{n}} \|", stats[phase].max_error, stats[phase].rms_error)
    check(r"The regulator cuts the disturbed error {n}×",
          stats["disturbed"].max_error / stats["disturbed + regulator"].max_error)


def test_fig10_injections_reach_the_plant_as_the_paper_states_them(fig10):
    # independent formulas of section V: τ = 10 sin(πt); w1 = −50 + 100 pulse(0.6 s, 0.3 s) + 30 sin θ from 20 s
    _, log = fig10
    t = log.time("plant")
    assert np.allclose(t, np.arange(40000) * 1e-3, atol=1e-12, rtol=0)
    assert np.max(np.abs(log.signal("plant.tau") - 10.0 * np.sin(np.pi * t))) < 1e-9
    assert np.max(np.abs(log.signal("plant.tau_rate") - 10.0 * np.pi * np.cos(np.pi * t))) < 1e-9
    assert np.array_equal(log.signal("human.value"), log.signal("plant.tau"))
    d, theta = log.signal("plant.d"), log.signal("plant.theta")
    late = t >= 20.0 - 1e-9
    assert np.all(d[~late] == 0.0)
    pulse = np.where(np.mod(t + 1e-9, 0.6) < 0.3, 100.0, 0.0)
    expected = -50.0 + pulse + 30.0 * np.sin(theta)  # sampled with θ at the same t_k
    assert np.max(np.abs(d[late] - expected[late])) < 1e-9
    # unit-PSD process noise through B0: per-sample standard deviation 1.2e-3 / sqrt(h)
    assert np.std(log.signal("plant.noise_torque")) == pytest.approx(1.2e-3 / np.sqrt(1e-3), rel=0.02)


def test_fig10_log_has_the_named_fields_metadata_and_attachments(fig10):
    _, log = fig10
    for field in ("theta_d", "u", "u1", "u2", "u3", "f"):
        assert log.topics["controller"][field].size == 40000
    assert log.topics["plant"]["theta"].size == 40000 and "human" in log.topics and "disturbance" in log.topics
    assert log.info["seed"] == "1" and "armcosim" in log.info
    assert "scenario.toml" in log.attachments
    design = log.design["design_controller"]
    assert design["gains"]["K3"] == 4.0 and design["gains"]["Af"][0] == [-348.7, 47.6, 119.6]
    assert "closed form" in design["source"]  # the paper's gains and eq. (13): no design library needed
    t = log.time("plant")
    assert np.allclose(np.diff(t), 1e-3)


def test_fig10_checks_pass_and_a_stricter_limit_fails(fig10):
    _, log = fig10
    assert all(r.passed for r in run_checks(log))
    assert not all(r.passed for r in run_checks(log, max_error=0.01))


def test_one_max_error_applies_to_every_phase_and_a_count_that_fits_no_phase_is_refused(fig10, capsys):
    from armcosim.cli import main

    log = fig10[1]
    errors = [r for r in run_checks(log, max_error=[0.002]) if r.name.startswith("error: ")]
    assert [r.passed for r in errors] == [True, True, False, False]  # all four phases judged
    with pytest.raises(ArmcosimError, match="2 limits for 4 phases"):
        run_checks(log, max_error=[0.002, 0.5])
    assert main(["check", str(log.path), "--max-error", "0.002"]) == 1
    assert "9 passed, 2 failed" in capsys.readouterr().out
    assert main(["check", str(log.path), "--max-error", "0.002", "0.5"]) == 2


def test_the_html_report_escapes_names_it_did_not_choose(fig10, tmp_path):
    from armcosim.evaluation.report import write_report

    nasty = tmp_path / "x'><b>#1.mcap"
    shutil.copy(fig10[1].path, nasty)
    page = (write_report([nasty], tmp_path / "r", design=False).parent / "index.html").read_text()
    assert "<b>" not in page and "x&#x27;&gt;&lt;b&gt;" in page
    assert 'src="x%27%3E%3Cb%3E%231.png"' in page and (tmp_path / "r" / "x'><b>#1.png").is_file()


def test_a_log_with_no_samples_is_a_failed_check_with_junit(tmp_path, capsys):
    from armcosim.cli import main
    from armcosim.mcaplog import McapLogWriter

    writer = McapLogWriter(tmp_path / "empty.mcap")  # what a run refused at its first step leaves
    writer.add_attachment("scenario.toml", scenario.load("fig10").text.encode())
    writer.add_channel("/plant", ["theta", "omega"], "armcosim/ArmPlant")
    writer.add_channel("/controller", ["theta_d", "u"], "armcosim/ArmController")
    writer.add_metadata("result", {"completed": "false", "steps": "0", "diagnosis": "refused"})
    writer.close()
    junit = tmp_path / "empty.xml"
    code = main(["check", str(tmp_path / "empty.mcap"), "--junit", str(junit), "--passivity-tolerance", "0.1",
                 "--admittance-gap-db", "1"])
    out = capsys.readouterr().out
    assert code == 1 and "FAIL  messages logged: the log holds no messages" in out
    assert "FAIL  passivity observer: cannot be evaluated" in out and junit.read_text().count("<failure") >= 6


def test_pythonfmu_cosimulation_equals_the_in_process_run(fmu_dir, tmp_path):
    sc = scenario.with_kind(write(tmp_path, noise=1e-12), "python")  # the same slaves, in FMUs or not
    a = read_log(master.run(sc, tmp_path / "a", fmu_dir).log_path)
    b = read_log(master.run(sc, tmp_path / "b", fmu_dir, backend="local").log_path)
    for topic, fields in simulated(a).items():
        for name, values in fields.items():
            assert np.array_equal(values, b.topics[topic][name]), f"{topic}.{name}"  # bit for bit


def test_connection_noise_has_the_variance_its_psd_gives(fmu_dir, tmp_path):
    """noise_psd S on a connection: white noise of per-sample variance S / h added to the source."""
    psd, h = 1e-6, 1e-3
    log = read_log(master.run(write(tmp_path, noise=psd), tmp_path, fmu_dir).log_path)
    noise = log.signal("controller.theta_meas") - log.signal("plant.theta_meas")
    n = noise.size
    assert n == 4000
    variance = float(np.mean(noise**2))
    # the sample variance of n Gaussian samples has relative standard deviation sqrt(2 / n) = 2.2 %
    assert variance == pytest.approx(psd / h, rel=5 * np.sqrt(2 / n))
    assert abs(float(np.mean(noise))) < 5 * np.sqrt(psd / h / n)


def test_without_noise_and_disturbance_u2_stays_zero(fmu_dir, tmp_path):
    # the human torque held over each step, as the controller samples it: the observer's model is
    # then exact, f = 0 and the regulator never acts (with a ramping torque f is an O(h) sampling residue)
    log = read_log(master.run(write(tmp_path, rate=""), tmp_path, fmu_dir).log_path)
    assert np.max(np.abs(log.signal("controller.u2"))) < 1e-9
    assert np.max(np.abs(log.signal("controller.f"))) < 1e-12


def test_nominal_error_is_a_sampling_effect_that_shrinks_with_the_step(fmu_dir, tmp_path):
    errors = []
    for h in (2e-3, 1e-3, 5e-4):
        sc = write(tmp_path, name=f"h{h}", step=h, controller=f'law = "complementary", sample_period = {h}')
        log = read_log(master.run(sc, tmp_path, fmu_dir).log_path)
        errors.append(np.max(np.abs(log.signal("controller.theta_d") - log.signal("plant.theta"))))
    assert errors[0] > 1.7 * errors[1] > 1.7**2 * errors[2] > 0  # first order in h


def test_jacobi_adds_one_step_of_delay(fmu_dir, tmp_path):
    gs = read_log(master.run(write(tmp_path, name="gs"), tmp_path, fmu_dir).log_path)
    ja = read_log(master.run(write(tmp_path, name="ja", algorithm="jacobi"), tmp_path, fmu_dir).log_path)
    u_gs, u_applied_ja = gs.signal("controller.u"), ja.signal("plant.u")
    assert np.allclose(ja.signal("plant.u")[1:], ja.signal("controller.u")[:-1])  # plant applies u[k-1]
    assert np.allclose(gs.signal("plant.u"), u_gs)  # Gauss-Seidel: the same sample
    assert not np.allclose(u_applied_ja, u_gs)


def test_a_controller_stepped_after_the_plant_acts_one_step_late(fmu_dir, tmp_path):
    # Gauss-Seidel in the order plant -> controller: the plant can only apply the u of the step before
    log = read_log(master.run(write(tmp_path, top='order = ["plant", "controller"]'), tmp_path, fmu_dir).log_path)
    u, applied = log.signal("controller.u"), log.signal("plant.u")
    assert applied[0] == 0.0 and np.array_equal(applied[1:], u[:-1])


def test_switched_state_dependent_disturbance_is_logged_as_applied(fmu_dir, tmp_path):
    log = read_log(master.run(write(tmp_path, extra=SWITCHED_DISTURBANCE + CHECKS), tmp_path, fmu_dir).log_path)
    t, d, theta = log.time("plant"), log.signal("disturbance.value"), log.signal("plant.theta")
    assert np.array_equal(d, log.signal("plant.d"))  # the channel is what the plant received
    on = (t >= 1.0 - 1e-9) & (t < 2.5 - 1e-9)
    assert np.all(d[~on] == 0.0) and on.sum() == 1500
    # -5 + 30 sin θ with the θ of the same t_k (the plant is read before the signal is written)
    expected = -5.0 + 30.0 * np.sin(theta)
    assert np.max(np.abs(d[on] - expected[on])) < 1e-12


def test_a_state_dependent_signal_into_a_feedthrough_input_sees_the_plant_at_the_same_step(fmu_dir, tmp_path):
    # plant.tau feeds the torque sensor: the plant is read once more before the signal is written,
    # so τ = 20 sin θ(t_k) and the sensor shows that same τ at t_k
    human = '[{ kind = "constant", value = 2.0 }, { kind = "sin_of", of = "plant.theta", amplitude = 20.0 }]'
    log = read_log(master.run(write(tmp_path, human=human, rate=""), tmp_path, fmu_dir).log_path)
    tau, theta = log.signal("plant.tau"), log.signal("plant.theta")
    assert np.max(np.abs(theta)) > 0.05
    assert np.max(np.abs(tau - (2.0 + 20.0 * np.sin(theta)))) < 1e-12
    assert np.array_equal(log.signal("plant.tau_meas"), tau)


def test_the_fmus_declare_which_inputs_their_outputs_follow(fmu_dir):
    from fmpy import read_model_description

    deps = {}
    for model in ("ArmController", "ArmPlant", "ArmPlant2Dof"):
        md = read_model_description(str(fmu_dir / "python" / f"{model}.fmu"))
        deps.update({(model, u.variable.name): sorted(v.name for v in u.dependencies) for u in md.outputs})
    assert all(d == [] for (m, _), d in deps.items() if m == "ArmController")  # u changes only in doStep
    assert deps[("ArmPlant", "tau_meas")] == ["tau"] and deps[("ArmPlant", "theta")] == []
    assert deps[("ArmPlant2Dof", "tau2_meas")] == ["tau2"] and deps[("ArmPlant2Dof", "u1_applied")] == []


def test_the_log_does_not_depend_on_the_flush_block(fmu_dir, tmp_path):
    # a block's last row carries the previous step into the next block's first row; a block of one
    # row would make "previous" and "current" the same row, so it is refused
    sc = write(tmp_path, noise=1e-8, extra=SWITCHED_DISTURBANCE + CHECKS, algorithm="jacobi")
    with pytest.raises(ArmcosimError, match="flush_steps = 1: must be an integer >= 2"):
        master.run(sc, tmp_path / "one", fmu_dir, flush_steps=1)
    logs = [read_log(master.run(sc, tmp_path / str(n), fmu_dir, flush_steps=n).log_path) for n in (2, 7, 1000)]
    for other in logs[1:]:
        for topic, fields in simulated(logs[0]).items():
            for name, values in fields.items():
                assert np.array_equal(values, other.topics[topic][name]), f"{topic}.{name}"


def test_seeded_runs_are_bit_for_bit_repeatable(fmu_dir, tmp_path):
    sc = write(tmp_path, noise=1e-8)
    a = read_log(master.run(sc, tmp_path / "a", fmu_dir).log_path).signal("controller.u")
    b = read_log(master.run(sc, tmp_path / "b", fmu_dir).log_path).signal("controller.u")
    c = read_log(master.run(sc, tmp_path / "c", fmu_dir, seed=2).log_path).signal("controller.u")
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_a_diverging_run_stops_cleanly_keeps_its_log_and_fails_the_check(fmu_dir, tmp_path):
    sc = write(tmp_path, duration=20.0, controller='law = "complementary", "K1[1]" = 500.0')
    result = master.run(sc, tmp_path, fmu_dir)
    assert not result.completed and "diverged" in result.diagnosis
    log = read_log(result.log_path)
    assert log.complete and log.topics["plant"]["theta"].size > 0
    failed = [r.name for r in run_checks(log) if not r.passed]
    assert "run completed" in failed


def test_check_fails_on_a_nan_in_the_log(fig10, tmp_path):
    from armcosim.mcaplog import McapLogWriter

    _, log = fig10
    w = McapLogWriter(tmp_path / "nan.mcap")
    w.add_attachment("scenario.toml", log.attachments["scenario.toml"])
    w.add_metadata("result", {"completed": "true", "steps": "3"})
    fields = [f for f in log.topics["plant"] if f != "time"]
    w.add_channel("/plant", fields, "p")
    w.add_channel("/controller", ["u", "theta_d"], "c")
    values = np.zeros((3, len(fields)))
    values[1, fields.index("theta")] = np.nan
    w.write_block(np.array([0, 1_000_000, 2_000_000], dtype=np.uint64),
                  {"/plant": values, "/controller": np.zeros((3, 2))})
    w.close()
    failed = {r.name for r in run_checks(read_log(tmp_path / "nan.mcap")) if not r.passed}
    assert "finite signals" in failed


def test_a_log_cut_short_is_readable_up_to_its_last_chunk(fig10, tmp_path):
    result, _ = fig10
    cut = tmp_path / "cut.mcap"
    data = result.log_path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    log = read_log(cut)
    assert not log.complete and 0 < log.topics["plant"]["theta"].size < 40000
    assert log.topics["plant"]["theta"].size % 1000 == 0  # whole chunks only
    assert "run completed" in {r.name for r in run_checks(log) if not r.passed}


@pytest.mark.parametrize("text,match", [
    ("duration = -1\n[fmus.p]\nmodel='ArmPlant'", "duration: = -1 must be > 0"),
    ("duration = 1\n[fmus.p]\nmodel='Robot'", "fmus.p.model: = 'Robot'; allowed: ArmController"),
    ("duration = 1\n[fmus.p]\nmodel='ArmPlant'\n[[inputs]]\nname='h'\nto='p.tau'\nsignal={kind='saw'}",
     "inputs\\[0\\].signal"),
    ("duration = 1\n[fmus.p]\nmodel='ArmPlant'\n[[connections]]\nfrom='q.theta'\nto='p.u'", "connections\\[0\\].from"),
    ("duration = 1\nspeed = 2\n[fmus.p]\nmodel='ArmPlant'", "unknown key"),
])
def test_a_malformed_scenario_names_the_file_and_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ArmcosimError, match=match) as info:
        scenario.load(path)
    assert "bad.toml" in str(info.value)


def test_a_connection_into_an_output_is_refused_before_the_run(fmu_dir, tmp_path):
    with pytest.raises(ArmcosimError, match=r"connections\[3\].to: plant.theta is an output; expected input"):
        write(tmp_path, extra='[[connections]]\nfrom = "controller.theta_d"\nto = "plant.theta"\n' + CHECKS)


def test_unknown_parameter_override_is_refused(fmu_dir, tmp_path):
    with pytest.raises(ArmcosimError, match="no FMU named"):
        master.run(write(tmp_path), tmp_path, fmu_dir, parameters={"robot.m": 1.0})


def test_stale_fmus_are_rebuilt(fmu_dir, tmp_path):
    local = tmp_path / "fmus"
    shutil.copytree(fmu_dir, local)
    (local / "python" / "ArmPlant.fmu").unlink()
    result = master.run(write(tmp_path, duration=0.1), tmp_path, local)
    assert result.completed and (local / "python" / "ArmPlant.fmu").exists()


def test_the_official_mcap_reader_reads_the_log_with_its_index(fig10):
    from mcap.reader import make_reader

    result, log = fig10
    with open(result.log_path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 40000 * len(log.topics)
        schemas = {s.id: s for s in summary.schemas.values()}
        for schema, channel, message in reader.iter_messages(topics=["/controller"], log_time_order=True):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            fields = [line.split()[1] for line in schema.data.decode().splitlines()]
            values = np.frombuffer(message.data[4:], dtype="<f8")
            assert message.log_time == 0 and fields[0] == "u"
            assert values[0] == log.signal("controller.u")[0]
            break
        assert len(schemas) == len(log.topics)


# Fig. 10 made 200 s long: the pythonfmu kind steps the 100 s after the 50 % mark in ≈ 1.3 s, the native
# kind on the C stepper in ≈ 0.2 s; the signal goes once the run's progress has reached its mark (a
# state the run reports, not a delay that a loaded or faster machine would turn into another moment)
@pytest.mark.parametrize("sig,mark,kind", [("SIGINT", "25%", "native"), ("SIGTERM", "50%", "native"),
                                           ("SIGINT", "25%", "python"), ("SIGTERM", "50%", "python")])
def test_a_signal_during_a_run_stops_it_between_steps_and_keeps_a_valid_log(fmu_dir, tmp_path, sig, mark, kind):
    import re
    import signal
    import subprocess
    import sys

    text = scenario.resolve("fig10").read_text(encoding="utf-8")
    long = tmp_path / "fig10.toml"
    long.write_text(re.sub(r"^duration = .*$", "duration = 200.0", text, count=1, flags=re.M), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "run", str(long), "-o", str(tmp_path), "--fmus",
                             str(fmu_dir), "--fmu-kind", kind, "--no-report"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stderr:  # wait until the loop has reached the mark: its progress says so
        lines.append(line)
        if mark in line:
            break
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    errors = [x for x in (lines + err.splitlines(keepends=True)) if not x.startswith("run fig10")]
    assert proc.returncode == 130, errors
    assert len(errors) == 1 and errors[0].startswith(f"armcosim: run stopped: interrupted by {sig} at t = ")
    log = read_log(tmp_path / "fig10.mcap")
    assert log.complete and not log.problems  # footer, CRCs: a valid file with every step done
    steps = int(log.metadata["result"]["steps"])
    assert 50_000 <= steps < 200_000 and log.topics["plant"]["time"].size == steps
    assert log.metadata["result"]["diagnosis"] == f"interrupted by {sig} at t = {steps * 1e-3:.3f} s"


def test_the_loop_unpacks_each_plan_by_its_field_names():
    """The stepping loop unpacks its plans into locals (for speed); the names must be the
    NamedTuple's own fields in their order, so a reordered field cannot be read as another."""
    import ast
    import inspect
    import textwrap

    from armcosim.cosim import manipulators, master, plan, wiring

    plans = {cls.__name__: cls._fields for cls in (plan.PlantRead, plan.SweepStep, plan.StateRead,
                                                   plan.Refresh, plan.DiscreteRead, manipulators.SignalPlan,
                                                   wiring.Link, plan.ResolvedInputs)}
    unpacked = []
    for fn in (master._Stepper._read_plants, master._Stepper._sweep, master._Stepper._refresh,
               manipulators.evaluate):
        for node in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(fn)))):
            if isinstance(node, ast.For) and isinstance(node.target, ast.Tuple) and len(node.target.elts) >= 5:
                unpacked.append(tuple(e.id for e in node.target.elts))
    assert len(unpacked) == 12
    assert all(names in plans.values() for names in unpacked), set(unpacked) - set(plans.values())


def test_evaluators_read_the_loaders_own_scenario_rebuilt_from_the_log(fig10, tmp_path):
    """The evaluation works from the loader's objects, rebuilt offline from the TOML the log
    carries: here from a copy of the log in another folder, where no file it names exists."""
    import shutil

    from armcosim.evaluation.check import run_checks
    from armcosim.evaluation.metrics import check_setting, log_scenario

    result, _ = fig10
    copy = tmp_path / "elsewhere" / "fig10.mcap"
    copy.parent.mkdir()
    shutil.copyfile(result.log_path, copy)
    log = read_log(copy)
    sc, original = log_scenario(log), scenario.load("fig10")
    assert isinstance(sc, scenario.Scenario)
    assert (sc.name, sc.phases, sc.checks, sc.duration) == (original.name, original.phases, original.checks, 40.0)
    assert check_setting(log, "error") == "controller.theta_d - plant.theta"  # the one default
    assert [c.passed for c in run_checks(log)] == [c.passed for c in run_checks(read_log(result.log_path))]


def test_a_killed_run_leaves_no_figure_helper_behind(fmu_dir, tmp_path):
    """The figure helper is forked from the run; killed with its caller (SIGKILL: no clean-up at
    all) it must end on its own instead of waiting for work, holding the caller's pipes open."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "run", "fig10", "-o", str(tmp_path), "--fmus",
                             str(fmu_dir)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:
        if "25%" in line:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)

    def alive() -> list[str]:
        found = []
        for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
            try:
                if str(tmp_path).encode() in cmdline.read_bytes():
                    found.append(cmdline.parent.name)
            except OSError:
                pass
        return found

    deadline = time.monotonic() + 5.0
    while alive() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert alive() == []


class _Collector:
    """A second observer: keeps in memory what the log gets."""

    def __init__(self):
        self.channels, self.metadata, self.attachments, self.blocks, self.closed = {}, {}, {}, [], False

    def add_channel(self, topic, fields, schema_name, metadata=None):
        self.channels[topic] = list(fields)

    def add_metadata(self, name, data):
        self.metadata[name] = dict(data)

    def add_attachment(self, name, data, media_type="text/plain", log_time=0):
        self.attachments[name] = data

    def write_block(self, times_ns, blocks):
        self.blocks.append((times_ns.copy(), {k: v.copy() for k, v in blocks.items()}))

    def close(self):
        self.closed = True

    def abandon(self):
        self.closed = True


def test_a_second_observer_sees_exactly_what_the_log_gets(fmu_dir, tmp_path):
    sc = write(tmp_path, noise=1e-8)
    extra = _Collector()
    log = read_log(master.run(sc, tmp_path / "out", fmu_dir, observers=[extra]).log_path)
    assert extra.closed and extra.metadata["result"]["completed"] == "true"
    assert set(extra.attachments) == set(log.attachments)
    theta = np.concatenate([b["/plant"][:, extra.channels["/plant"].index("theta")] for _, b in extra.blocks])
    assert np.array_equal(theta, log.signal("plant.theta"))
    assert np.array_equal(np.concatenate([t for t, _ in extra.blocks]) * 1e-9, log.time("plant"))



@pytest.mark.parametrize("rows", [1, 250, 10_000])
def test_the_memory_log_holds_what_the_file_holds_bit_for_bit(fmu_dir, tmp_path, rows):
    """A campaign judges a run from its MemoryLog, not the file: every channel's times and fields
    equal to read_log's, whether the run's rows were known (one table made once), fewer were
    announced (the tables grow) or more."""
    from armcosim.mcaplog import MemoryLog

    sc = write(tmp_path, noise=1e-8)
    memory = MemoryLog(tmp_path / "out" / "m.mcap", rows)
    log = read_log(master.run(sc, tmp_path / "out", fmu_dir, observers=[memory], flush_steps=97).log_path)
    kept = memory.run_log()
    assert kept.topics.keys() == log.topics.keys() and not kept.read_back
    for topic, fields in log.topics.items():
        assert kept.topics[topic].keys() == fields.keys(), topic
        for name, values in fields.items():
            assert values.size == sc.steps and np.array_equal(kept.topics[topic][name], values), (topic, name)
            assert kept.topics[topic][name].flags.c_contiguous, (topic, name)
    assert kept.metadata == log.metadata

def test_integer_and_boolean_variables_are_logged(fig10):
    """The regulator switch (an event-set Boolean input) and the controller's fault code (an
    Integer output) are in the controller's channel, step by step."""
    result, _ = fig10
    log = read_log(result.log_path)
    c = log.topics["controller"]
    switched = c["time"][np.flatnonzero(np.diff(c["regulator_on"])) + 1]
    assert np.round(switched, 9).tolist() == [10.0, 20.0, 30.0]  # off, on, off, on: the scenario's events
    assert c["regulator_on"][0] == 0 and c["regulator_on"][-1] == 1
    assert c["fault"].size == c["time"].size and not c["fault"].any()


def test_the_state_at_the_final_time_is_logged(fmu_dir, tmp_path):
    """No row holds the plant after the last step; the ``final`` metadata does. It equals the row at
    that time of the same run made one step longer (no noise, so the two runs agree)."""
    logs = {}
    for steps in (500, 501):
        (tmp_path / str(steps)).mkdir()
        path = write_loop(tmp_path / str(steps), name="final", duration=steps * 1e-3)
        logs[steps] = read_log(master.run(scenario.load(path), tmp_path / str(steps), fmu_dir).log_path)
    final = logs[500].metadata["final"]
    assert float(final["time"]) == 0.5
    longer = logs[501].topics["plant"]
    assert longer["time"][-1] == 0.5
    for name in ("theta", "omega", "theta_meas"):  # the state (tau_meas shows the last step's input)
        assert float(final[f"plant.{name}"]) == longer[name][-1], name
    assert logs[500].topics["plant"]["theta"][-1] != longer["theta"][-1]  # the final state is new information


def test_the_bode_plots_frequency_labels_do_not_overlap():
    """A log axis over 0.2-8 Hz, as the identified admittance spans: matplotlib's default labels
    every minor tick there and they run into each other; ``plain_log_ticks`` labels 1-2-5 values."""
    from armcosim.display.plotting import plain_log_ticks, subplots

    def overlaps(ax) -> int:
        fig = ax.figure
        fig.canvas.draw()
        boxes = [t.get_window_extent() for t in ax.get_xticklabels(which="both") if t.get_visible() and t.get_text()]
        return sum(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])

    fig, axes = subplots(1, 2, figsize=(7, 3))
    for ax in axes:
        ax.semilogx([0.2, 8.0], [0.0, 1.0])
    plain_log_ticks(axes[1])
    assert overlaps(axes[0]) > 0  # the default: the problem is real
    assert overlaps(axes[1]) == 0
    assert [t.get_text() for t in axes[1].get_xticklabels() if 0.2 <= t.get_position()[0] <= 8.0] == \
        ["0.2", "0.5", "1", "2", "5"]


def test_chunk_indexes_beyond_the_spill_limit_go_to_a_file_and_the_log_stays_whole(tmp_path, monkeypatch):
    """A long run's chunk indexes wait for the summary in a spill file, not in memory: with the
    limit at 1 kB (about 8 chunks), 40 chunks spill, and the log reads back whole, its summary
    indexing every chunk."""
    from mcap.reader import make_reader

    from armcosim import mcaplog

    monkeypatch.setattr(mcaplog.writer, "SPILL_AFTER", 1024)
    writer = mcaplog.McapLogWriter(tmp_path / "spilled.mcap")
    writer.add_channel("/plant", ["theta"], "armcosim/Test")
    values = np.arange(40 * 100, dtype=float)
    for block in range(40):
        t = np.arange(block * 100, (block + 1) * 100, dtype=np.uint64) * 1_000_000
        writer.write_block(t, {"/plant": values[block * 100:(block + 1) * 100].reshape(-1, 1)})
    assert writer._chunk_spill._rolled  # the indexes went to the file
    writer.close()
    log = read_log(tmp_path / "spilled.mcap")
    assert log.complete and not log.problems
    assert np.array_equal(log.topics["plant"]["theta"], values)
    with open(tmp_path / "spilled.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count == 40


def simulated(log) -> dict:
    """The log's channels of simulated values: all but /step_time, whose wall-clock times differ
    from run to run (its log times do not, and are compared)."""
    if "step_time" in log.topics:
        assert np.array_equal(log.topics["step_time"]["time"], next(iter(log.topics.values()))["time"])
    return {topic: fields for topic, fields in log.topics.items() if topic != "step_time"}


def _same_logs(a, b) -> int:
    """Every field of every simulated channel equal, bit for bit; the number of fields compared."""
    n = 0
    assert a.topics.keys() == b.topics.keys()
    for topic, fields in simulated(a).items():
        for name, values in fields.items():
            assert np.array_equal(values, b.topics[topic][name]), (topic, name)
            n += 1
    return n


@pytest.mark.parametrize("name, algorithm", [("fig10", None), ("fig10", "jacobi"), ("admittance_id", None),
                                             ("passivity_probe", None), ("fig12_proposed", None),
                                             ("fig13_workload", None), ("fig14_2dof", None)])
def test_the_c_stepper_gives_the_python_loops_log(fmu_dir, tmp_path, monkeypatch, name, algorithm):
    """The C stepper (native_loop.c) and the Python loop: the same log bit for bit (Fig. 10 has
    a feedthrough read, connection noise, the sin θ term switched on at 20 s, events that switch a
    Boolean input, Gauss-Seidel or Jacobi; Fig. 12-14 the human-operator model, two in Fig. 14)."""
    from dataclasses import replace

    sc = scenario.load(name)
    sc = replace(sc, algorithm=algorithm) if algorithm else sc
    native = read_log(master.run(sc, tmp_path / "c", fmu_dir).log_path)
    monkeypatch.setenv("ARMCOSIM_PYTHON_LOOP", "1")
    python = read_log(master.run(sc, tmp_path / "py", fmu_dir).log_path)
    assert native.metadata["result"]["loop"] == "native" and python.metadata["result"]["loop"] == "python"
    assert _same_logs(native, python) >= 20
    assert native.metadata["final"] == python.metadata["final"]


def test_a_failing_fmu_stops_the_c_stepper_where_it_stops_the_python_loop(fmu_dir, tmp_path, monkeypatch):
    """An overflowing gain makes the controller's u non-finite: it answers an error with fault 2.
    Both loops stop at the same step with the same diagnosis and keep the same rows."""
    sc = scenario.load("passivity_probe")
    bad = {"controller.K1[1]": 1e306}
    native = master.run(sc, tmp_path / "c", fmu_dir, parameters=bad)
    monkeypatch.setenv("ARMCOSIM_PYTHON_LOOP", "1")
    python = master.run(sc, tmp_path / "py", fmu_dir, parameters=bad)
    assert not native.completed and native.steps == python.steps < sc.steps
    assert native.diagnosis == python.diagnosis and "controller" in native.diagnosis
    _same_logs(read_log(native.log_path), read_log(python.log_path))


def test_a_stepper_library_this_machine_cannot_load_leaves_the_run_to_the_python_loop(fmu_dir, natives, tmp_path):
    """A campaign ships the client's C stepper with the FMUs; a worker that cannot load it (another
    C library, a truncated copy) runs the Python loop and gives the same log, it does not fail."""
    import hashlib

    from armcosim.cosim import native_loop

    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus, ignore=shutil.ignore_patterns("armcosim-loop-*"))
    junk = b"\x7fELF not a library"  # named for its own bytes, so it passes the cache's check
    cache = fmus / native_loop.STEPPER_FOLDER
    cache.mkdir(exist_ok=True)
    (cache / f"{native_loop.library_stem()}-{hashlib.sha256(junk).hexdigest()[:16]}.so").write_bytes(junk)
    sc = scenario.load("passivity_probe")
    shipped = master.run(sc, tmp_path / "shipped", str(fmus))
    reference = master.run(sc, tmp_path / "reference", fmu_dir)
    assert shipped.completed and read_log(shipped.log_path).metadata["result"]["loop"] == "python"
    assert read_log(reference.log_path).metadata["result"]["loop"] == "native"
    assert _same_logs(read_log(shipped.log_path), read_log(reference.log_path)) >= 20


def test_the_figure_helper_forks_only_a_process_that_runs_no_other_thread():
    """A fork copies no thread, so a lock another thread held would stay held in the helper: with a
    second thread running, the figure is drawn here instead."""
    import os
    import threading

    from armcosim.display.plotting import FigureHelper

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        with FigureHelper() as helper:
            assert helper.draw(os.getpid) == os.getpid()  # drawn in this process
    finally:
        stop.set()
        other.join()
    if threading.active_count() == 1 and (os.cpu_count() or 1) > 1:
        with FigureHelper() as helper:
            assert helper.draw(os.getpid) != os.getpid()  # drawn in the helper


def test_a_figure_started_in_the_helper_is_drawn_while_the_caller_goes_on(tmp_path):
    """A campaign starts its figure, then writes its tables while the helper draws: the figure
    waits for a file the caller creates after ``start`` returned (a ``start`` that drew at once would
    wait in vain, and return False). Without a helper the figure is drawn at ``result()``, here. In
    a fresh interpreter: the helper is forked only from a process with no other thread."""
    import os
    import subprocess
    import sys

    if (os.cpu_count() or 1) < 2 or not hasattr(os, "fork"):
        pytest.skip("no helper process on this machine: it is forked, and only where a core is to spare")
    code = ("import os, sys, time\n"
            "def waits_for(path):\n"
            "    deadline = time.monotonic() + 60  # a state waited for, not a sleep\n"
            "    while time.monotonic() < deadline:\n"
            "        if os.path.exists(path):\n"
            "            return os.getpid()\n"
            "        time.sleep(0.01)\n"
            "    return None\n"
            "from armcosim.display.plotting import FigureHelper\n"
            "flag = sys.argv[1]\n"
            "with FigureHelper() as helper:\n"
            "    drawing = helper.start(waits_for, flag)\n"
            "    open(flag, 'w').close()\n"
            "    drawer = drawing.result()\n"
            "with FigureHelper(enabled=False) as helper:\n"
            "    here = helper.start(os.getpid).result()\n"
            "print(drawer not in (None, os.getpid()), here == os.getpid())\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "tables written")], capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-800:]
    assert out.stdout.split() == ["True", "True"]  # drawn in the helper while this process went on; here


def test_the_figure_helper_imports_matplotlib_here_once_a_core_comes_free():
    """Where there is no helper process (no core to spare), ``prepare`` imports matplotlib as a
    campaign's last runs are in flight, so that the figure drawn at the end does not wait for the
    import; in the caller's own thread, every module of it: an import in a thread of its own ran
    beside Dask's and pandas' imports and once came out half made (CI: "Unable to import Axes3D").
    In a fresh interpreter: this one has imported matplotlib already."""
    import subprocess
    import sys

    code = ("import sys, threading\n"
            "threads = set()\n"
            "def hook(event, args):\n"
            "    if event == 'import' and args[0].split('.')[0] in ('matplotlib', 'mpl_toolkits'):\n"
            "        threads.add(threading.current_thread().name)\n"
            "sys.addaudithook(hook)\n"
            "from armcosim.display.plotting import FigureHelper\n"
            "h = FigureHelper(enabled=False); assert 'matplotlib' not in sys.modules\n"
            "h.prepare(); print('matplotlib.figure' in sys.modules, 'mpl_toolkits.mplot3d' in sys.modules,\n"
            "                  sorted(threads), h.draw(len, 'ab'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-800:]
    assert out.stderr == ""  # no "Unable to import Axes3D"
    assert out.stdout.split() == ["True", "True", "['MainThread']", "2"]
