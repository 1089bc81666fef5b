"""--duration: a scenario cut (or stretched) without copying its TOML; phases, events and per-phase
limits from the new end on are dropped, or the cut is refused in one line."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace
from xml.etree import ElementTree as ET

import pytest

from armcosim import scenario
from armcosim.cli import main
from armcosim.errors import ArmcosimError
from armcosim.evaluation.check import run_checks
from armcosim.evaluation.metrics import log_scenario, phases
from armcosim.mcaplog import read_log


def test_a_cut_keeps_the_phases_that_start_before_it_and_their_limits():
    fig10 = scenario.load("fig10")
    assert [p["start"] for p in fig10.phases] == [0.0, 10.0, 20.0, 30.0]
    cut = scenario.with_duration(fig10, 15.0)
    assert cut.duration == 15.0 and [p["name"] for p in cut.phases] == [p["name"] for p in fig10.phases[:2]]
    assert fig10.checks["max_error"] == [0.002, 0.002, 0.5, 0.1] and cut.checks["max_error"] == [0.002, 0.002]
    assert [e.time for e in cut.events] == [0.0, 10.0]
    assert scenario.with_duration(fig10, None) is fig10
    assert scenario.with_duration(fig10, 60.0).phases == fig10.phases  # longer: the last phase lasts


@pytest.mark.parametrize("duration, message", [
    (0.0005, "must be a whole number (>= 1) of the scenario's 0.001 s steps"),
    (1.0005, "must be a whole number (>= 1) of the scenario's 0.001 s steps"),
    (-1.0, "must be a number of seconds > 0"),
    (float("nan"), "must be a number of seconds > 0"),
    (2e9, "a run holds at most"),
])
def test_a_duration_the_scenario_cannot_take_is_one_line_naming_the_option(duration, message):
    with pytest.raises(ArmcosimError, match="^--duration ") as err:
        scenario.with_duration(scenario.load("fig10"), duration)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_cut_that_leaves_the_passivity_check_nothing_to_judge_is_refused():
    fig10 = scenario.load("fig10")
    judged = replace(fig10, checks={**fig10.checks, "passivity_phases": [fig10.phases[-1]["name"]]})
    with pytest.raises(ArmcosimError, match="the passivity check's phases .* all start after it"):
        scenario.with_duration(judged, 15.0)


def test_run_with_a_duration_logs_and_judges_the_cut_scenario(fmu_dir, tmp_path, capsys):
    assert main(["run", "fig10", "--duration", "15", "-o", str(tmp_path), "--fmus", str(fmu_dir)]) == 0
    log = read_log(tmp_path / "fig10.mcap")
    assert log.time("plant").size == 15_000 and float(log.info["duration"]) == 15.0
    assert [p["end"] for p in phases(log)] == [10.0, 15.0] and log_scenario(log).duration == 15.0
    errors = [c for c in run_checks(log) if c.name.startswith("error: ")]
    assert [c.name for c in errors] == ["error: nominal", "error: nominal + regulator"]
    assert all(c.passed for c in run_checks(log))
    table = (tmp_path / "fig10.md").read_text()
    assert "nominal + regulator" in table and "disturbed" not in table


def test_an_archive_exported_with_a_duration_runs_that_long_with_its_phases_cut(fmu_dir, tmp_path):
    archive = tmp_path / "f.ssp"
    assert main(["ssp", "fig10", "--duration", "12", "-o", str(archive), "--fmus", str(fmu_dir)]) == 0
    with zipfile.ZipFile(archive) as z:
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
    stop = [e.get("stopTime") for e in ssd.iter() if e.tag.endswith("DefaultExperiment")]
    assert stop == ["12.0"]
    assert main(["run", str(archive), "-o", str(tmp_path / "run"), "--no-report"]) == 0
    log = read_log(tmp_path / "run" / "fig10.mcap")
    assert log.time("plant").size == 12_000 and [p["end"] for p in phases(log)] == [10.0, 12.0]
    assert main(["run", str(archive), "--duration", "5", "-o", str(tmp_path / "x")]) == 2


def test_a_campaign_with_a_duration_cuts_every_run_and_is_another_campaign(fmu_dir, tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["campaign", "fig10", "--monte-carlo", "2", "--workers", "1", "-o", str(out), "--fmus", str(fmu_dir)]
    assert main([*argv, "--duration", "3"]) == 0
    rows = json.loads((out / "results.json").read_text())
    assert len(rows) == 2 and all(r["completed"] and r["checks_passed"] for r in rows)
    assert {read_log(out / r["log"]).time("plant").size for r in rows} == {3000}
    assert json.loads((out / "campaign.json").read_text())["duration"] == 3.0
    capsys.readouterr()
    assert main([*argv, "--duration", "4"]) == 2  # not a resume of the 3 s campaign
    assert "holds another campaign" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["fig10", "fig14_2dof"])
def test_a_cut_shorter_than_the_settle_time_fails_its_error_check_alone_saying_why(name, fmu_dir, tmp_path):
    """A scenario cut to 0.3 s, judged with a 0.5-s settle time, leaves its first phase no sample
    to judge: its error check alone fails (a NaN never passes; every other check passes), and its
    line says there was nothing to judge, not max |e| = nan. The 1-DOF and the 2-DOF arm."""
    from armcosim.cosim import master

    res = master.run(scenario.with_duration(scenario.load(name), 0.3), tmp_path, fmu_dir, layout=False)
    checks = run_checks(read_log(res.log_path), settle=0.5)
    failed = [c for c in checks if not c.passed]
    assert [c.name for c in failed] == [next(c.name for c in checks if c.name.startswith("error: "))]
    expected = ("no sample to judge: the log holds none from 0.5 s (the phase's start 0 s plus the 0.5-s settle "
                "time) to its end 0.3 s (limit ")
    assert failed[0].message.startswith(expected), failed[0].message
