"""The strict scenario loader: each case of the CI-gate issue is refused at load with the key path
and one line, before anything runs; several problems are reported together."""

from __future__ import annotations

import pytest

from armcosim import scenario
from armcosim.errors import ArmcosimError

FIG10 = scenario.resolve("fig10").read_text(encoding="utf-8")


def load_with(tmp_path, old: str, new: str, name: str = "s.toml"):
    assert old in FIG10, old
    path = tmp_path / name
    path.write_text(FIG10.replace(old, new, 1), encoding="utf-8")
    return scenario.load(path)


CASES = [
    ("max_error = [", "max_eror = [", r"checks.max_eror: unknown key; did you mean 'max_error'\?"),
    ("parameters = { linear = true }", "parametrs = { linear = true }",
     r"fmus.plant.parametrs: unknown key; did you mean 'parameters'\?"),
    ("noise_psd = 1e-12", "noise_pds = 1e-12", r"connections\[0\].noise_pds: unknown key"),
    ('{ kind = "step", amplitude = -50.0 }', '{ kind = "step", amplitude = -50.0, strat = 1.0 }',
     r"inputs\[1\].signal\[0\].strat: unknown key; did you mean 'start'\?"),
    ("linear = true", 'linear = "no"', r"fmus.plant.parameters.linear: = 'no' must be true or false"),
    ("enabled = false", 'enabled = "false"', r"inputs\[1\].enabled: = 'false' must be true or false"),
    ('law = "complementary"', 'law = "complementary", nf = 1.5', r"parameters.nf: = 1.5 must be an integer"),
    ("noise_psd = 1e-12", "noise_psd = nan", r"connections\[0\].noise_psd: = nan must be finite"),
    ("duration = 40.0", "duration = 40.0005", r"step: = 0.001 s does not divide the duration 40.0005 s"),
    ("step = 0.001 ", 'step = "0.001" ', r"step: = '0.001' must be a number"),
    ("duration = 40.0", "duration = 1e308",
     r"duration: = 1e\+308 s is inf steps of 0.001 s; a run holds at most 1,000,000,000 steps"),
    ("step = 0.001 ", "step = true ", r"step: = true must be a number"),
    ('{ kind = "step", amplitude = -50.0 }', '{ kind = "step", amplitude = -50.0, start = nan }',
     r"signal\[0\].start: = nan must be finite"),
    ('{ kind = "step", amplitude = -50.0 }', '{ kind = "step", amplitude = -50.0, start = 5.0, stop = 1.0 }',
     r"signal\[0\].stop: = 1.0 must be > 5"),
    ('law = "complementary"', 'law = "bogus"', r"fmus.controller.parameters: law = 'bogus': allowed values are"),
    ('law = "complementary"', 'law = "complementary", m = -1.0', r"m = -1.0: must be finite and > 0"),
    ('law = "complementary"', 'law = "complementary", sample_period = 1e-9', r"sample_period = 1e-09: must be"),
    ('name = "fig10"', 'name = "../../x"', r"name: = '../../x' must be a file name"),
    ('design = { ratios = [0.2, 0.2, 0.2], lqg = "paper", feedforward = "pac", regulator = "paper" }',
     "design = 5", r"fmus.controller.design: = 5 must be a design file name or a table"),
    ("max_error = [0.002, 0.002, 0.5, 0.1]", "max_error = [0.002, 0.5]", r"checks.max_error: has 2 limits for 4"),
    ('to = "plant.d"', 'to = "plant.theta"', r"inputs\[1\].to: plant.theta is an output; expected input"),
    ('to = "controller.tau_meas"', 'to = "controller.regulator_on"',
     r"connections\[1\].to: controller.regulator_on is a Boolean; only Real variables can be connected"),
    ('set = { "controller.regulator_on" = true }', 'set = { "controller.regulator_on" = 1.0 }',
     r"events\[1\].set.controller.regulator_on: = 1.0 must be true or false"),
    # a signal the run does not log, named where a check or the report would look for it
    ('error = "controller.theta_d - plant.theta"', 'error = "controller.theta_d - plant.thetta"',
     r"checks.error: = 'plant.thetta': plant logs no signal 'thetta' \(it logs .*theta_meas"),
    ('error = "controller.theta_d - plant.theta"', 'error = "controller.theta_d - plant.b"',
     r"checks.error: = 'plant.b': plant logs no signal 'b'"),
    ("max_torque = 500.0", 'max_torque = 500.0\ntorque = "disturbance.rate"',
     r"checks.torque: = 'disturbance.rate': disturbance logs no signal 'rate' \(it logs value\)"),
    ("[checks]", '[report]\ncompare = [{ kind = "max_abs", signal = "plant.omeg" }]\n[checks]',
     r"report.compare\[0\].signal: = 'plant.omeg': plant logs no signal 'omeg'"),
    ("max_error = [", '"max\\nerror" = 1\nmax_error = [', r"checks.max\\x0aerror: unknown key"),
]


@pytest.mark.parametrize("old,new,match", CASES, ids=[c[2][:40] for c in CASES])
def test_each_bad_scenario_is_refused_naming_the_key(tmp_path, old, new, match):
    with pytest.raises(ArmcosimError, match=match) as info:
        load_with(tmp_path, old, new)
    assert str(info.value).startswith(str(tmp_path / "s.toml")) and "\n" not in str(info.value)


def test_all_problems_come_in_one_message(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(FIG10.replace("max_error = [", "max_eror = [").replace("linear = true", 'linear = "no"')
                    .replace("noise_psd = 1e-12", "noise_pds = 1e-12"), encoding="utf-8")
    with pytest.raises(ArmcosimError, match="3 problems") as info:
        scenario.load(path)
    for key in ("checks.max_eror", "fmus.plant.parameters.linear", "connections[0].noise_pds"):
        assert key in str(info.value)


def test_no_fmus_and_report_typos_are_refused(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("duration = 1.0\nfmus = {}\n", encoding="utf-8")
    with pytest.raises(ArmcosimError, match="fmus: is empty"):
        scenario.load(path)
    with pytest.raises(ArmcosimError, match=r"report.compre: unknown key; did you mean 'compare'\?"):
        load_with(tmp_path, "[checks]", "[report]\ncompre = 1\n[checks]")


def test_a_csv_signal_that_is_not_a_table_is_refused_at_load(tmp_path):
    (tmp_path / "one.csv").write_text("0\n1\n2\n")
    (tmp_path / "latin.csv").write_bytes(b"t,v\n0,1\n1,2\n# caf\xe9\n")
    for name, match in (("one.csv", "one column"), ("latin.csv", "not UTF-8")):
        with pytest.raises(ArmcosimError, match=match):
            load_with(tmp_path, '{ kind = "sine", amplitude = 10.0, frequency = 0.5 }',
                      f'{{ kind = "csv", file = "{name}" }}')


def test_a_file_that_is_not_toml_is_one_line(tmp_path):
    path = tmp_path / "x.toml"
    path.write_bytes(b"PK\x03\x04\x14\x00 binary \xff\xfe")
    with pytest.raises(ArmcosimError, match="not a UTF-8 TOML file"):
        scenario.load(path)
    path.write_text("a = " + "[" * 5000 + "]" * 5000)
    with pytest.raises(ArmcosimError, match="not valid TOML"):
        scenario.load(path)


def test_a_base_is_merged_table_by_table_and_arrays_replace():
    from armcosim.scenario.loader import merged

    base = {"a": 1, "t": {"x": 1, "y": {"p": 1, "q": 2}}, "arr": [1, 2]}
    expected = {"a": 1, "t": {"x": 1, "y": {"p": 1, "q": 3}}, "arr": [9]}
    assert merged(base, {"t": {"y": {"q": 3}}, "arr": [9]}) == expected


def test_the_fig12_scenarios_share_their_base_and_differ_in_the_law_only():
    loaded = {law: scenario.load(f"fig12_{law}") for law in ("proposed", "nac", "tda", "eso")}
    laws = {name: sc.fmus["controller"].parameters for name, sc in loaded.items()}
    assert laws["nac"] == {"law": "nac", "torque_limit": 150.0}  # merged over the base's parameters
    assert laws["proposed"]["law"] == "complementary"
    for sc in loaded.values():
        assert sc.bases.keys() == {"_fig12_base.toml"}
        assert sc.duration == 20.0 and sc.checks["max_error"] == [1.0, 0.1] and len(sc.connections) == 3
        assert sc.fmus["controller"].design == {"ratios": [0.2, 0.2, 0.2]}
    assert "_fig12_base" not in scenario.builtin_scenarios()


@pytest.mark.parametrize("base,match", [
    ('"missing.toml"', "cannot read base scenario"),
    ('"s.toml"', "bases form a loop"),
    ("3", "must be the file name of a base scenario"),
])
def test_a_bad_base_is_refused_in_one_line(tmp_path, base, match):
    (tmp_path / "s.toml").write_text(f"base = {base}\nduration = 1.0\n[fmus.p]\nmodel = \"ArmPlant\"\n")
    with pytest.raises(ArmcosimError, match=match):
        scenario.load(tmp_path / "s.toml")


def test_a_log_carries_its_base_so_it_is_judged_without_the_file(tmp_path, fmu_dir):
    import shutil

    from armcosim.cosim import master
    from armcosim.evaluation.metrics import log_scenario
    from armcosim.mcaplog import read_log

    base = tmp_path / "base.toml"
    base.write_text(scenario.resolve("fig10").read_text().replace('name = "fig10"', 'name = "based"'))
    (tmp_path / "s.toml").write_text('base = "base.toml"\n[checks]\nmax_torque = 1000.0\n')
    sc = scenario.load(tmp_path / "s.toml")
    log_path = master.run(sc, tmp_path / "out", fmu_dir).log_path
    base.unlink()
    copy = tmp_path / "copy.mcap"
    shutil.copyfile(log_path, copy)
    rebuilt = log_scenario(read_log(copy))
    assert rebuilt is not None and rebuilt.checks["max_torque"] == 1000.0 and rebuilt.duration == 40.0
    assert rebuilt.phases == sc.phases


def test_a_missing_scenario_file_is_an_error_not_the_builtin_of_that_name(tmp_path):
    for missing in (str(tmp_path / "fig10.toml"), "my/fig10.toml", "fig10.toml"):
        with pytest.raises(ArmcosimError, match="scenario file .* not found"):
            scenario.load(missing)
    assert scenario.load("fig10").name == "fig10"


def test_an_operator_delay_beyond_a_second_is_refused_before_it_is_allocated(tmp_path):
    """A 1e7-s reaction delay was a ring buffer of 1e10 samples: a MemoryError."""
    text = scenario.resolve("fig13_workload").read_text(encoding="utf-8")
    assert "delay = " in text
    import re

    path = tmp_path / "s.toml"
    path.write_text(re.sub(r"delay = [\d.e-]+", "delay = 1e7", text, count=1), encoding="utf-8")
    with pytest.raises(ArmcosimError, match=r"operator.delay: = 10000000.0 must be >= 0 and <= 1"):
        scenario.load(path)


def _fig10_with(tmp_path, *replacements):
    from armcosim.scenario import resolve

    text = resolve("fig10").read_text()
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "edited.toml"
    path.write_text(text)
    return path


def test_a_model_name_typo_is_one_problem_with_a_did_you_mean(tmp_path):
    """It was 12 problems in a 1017-character line: every reference to the FMU again."""
    with pytest.raises(ArmcosimError) as err:
        scenario.load(_fig10_with(tmp_path, ('model = "ArmPlant"', 'model = "ArmPlnt"')))
    assert str(err.value) == (f"{tmp_path / 'edited.toml'}: fmus.plant.model: = 'ArmPlnt'; did you mean 'ArmPlant'? "
                              "(allowed: ArmController, ArmPlant, ArmPlant2Dof)")


def test_problems_of_every_kind_come_in_one_pass(tmp_path):
    """A key typo used to hide the slaves' range checks until it was fixed and the file rerun."""
    with pytest.raises(ArmcosimError) as err:
        scenario.load(_fig10_with(tmp_path, ("noise_psd", "noise_pds"), ('law = "complementary"', 'law = "nacc"')))
    message = str(err.value)
    assert message.startswith(f"{tmp_path / 'edited.toml'}: 2 problems: ")
    assert "connections[0].noise_pds: unknown key; did you mean 'noise_psd'?" in message
    assert "fmus.controller.parameters: law = 'nacc': allowed values are" in message
