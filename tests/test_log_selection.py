"""A scenario's [log] table (issue 28): the log file keeps the channels or fields it names, every
N-th step, or no time series at all; the run, its campaign row (judged from memory) and a live
view still see everything. Bad tables are problems naming the key and what it must be."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armcosim import scenario
from armcosim.cosim import master
from armcosim.errors import ArmcosimError
from armcosim.evaluation.check import run_checks
from armcosim.mcaplog import read_log


def _with_log(tmp_path, table: str, duration: float = 12.0, name: str = "fig10"):
    base = scenario.resolve(name)
    (tmp_path / "base.toml").write_text(base.read_text(encoding="utf-8"), encoding="utf-8")
    path = tmp_path / "sel.toml"
    path.write_text(f'base = "base.toml"\n{table}', encoding="utf-8")
    return scenario.with_duration(scenario.load(path), duration)


def test_a_log_keeps_the_named_fields_every_nth_step_the_same_values(natives, tmp_path):
    fmus = natives["ArmPlant"].parent
    sc = _with_log(tmp_path, '[log]\nchannels = ["plant.theta", "controller"]\nevery = 10\n')
    result = master.run(sc, tmp_path / "small", fmus)
    small = read_log(result.log_path)
    full = read_log(master.run(scenario.with_duration(scenario.load("fig10"), 12.0), tmp_path / "full", fmus).log_path)
    assert sorted(small.topics) == ["controller", "plant"] and list(small.topics["plant"]) == ["time", "theta"]
    assert list(small.topics["controller"]) == list(full.topics["controller"])  # a whole channel by its topic
    assert small.topics["plant"]["time"].size == 1200
    for topic, fields in small.topics.items():
        for name, values in fields.items():
            assert np.array_equal(values, full.topics[topic][name][::10]), (topic, name)  # the same bits
    assert json.loads(small.info["log"]) == {"channels": ["plant.theta", "controller"], "every": 10}
    assert not small.problems and small.complete
    assert small.path.stat().st_size < 0.06 * full.path.stat().st_size  # the README's "under 6 %"
    # the layout names only what the file holds
    layout = json.loads(result.log_path.with_suffix(".layout.json").read_text())
    paths = [p["value"] for panel in layout["configById"].values() for p in panel["paths"]]
    assert "/plant.theta" in paths and not [p for p in paths if p.startswith(("/human", "/step_time", "/plant.om"))]
    # a check that needs a field the file lacks fails naming it
    [torque] = [c for c in run_checks(small) if c.name == "peak torque"]
    assert not torque.passed and "plant.u_applied: not a logged output in N·m" in torque.message


@pytest.mark.parametrize("name", ["fig10", "fig14_2dof"])
def test_a_log_of_no_time_series_fails_check_in_one_line_and_its_campaign_row_is_judged_from_memory(natives, tmp_path,
                                                                                                     name):
    from armcosim.campaign.runs import run_and_judge

    sc = _with_log(tmp_path, "[log]\nchannels = []\n", 12.0 if name == "fig10" else 5.0, name)
    row = run_and_judge(sc, {"index": 0, "point": 0, "seed": sc.seed, "parameters": {}}, str(tmp_path / "c"),
                         str(natives["ArmPlant"].parent), "fmu", True)
    assert row["checks_passed"] and all(v < 0.5 for k, v in row.items() if k.startswith("max_error["))  # all data
    log = read_log(tmp_path / "c" / row["log"])
    assert log.topics == {} and (tmp_path / "c" / row["log"]).stat().st_size < 20_000
    results = run_checks(log)
    assert [r.name for r in results] == ["log integrity", "run completed", "time series"]
    assert [r.passed for r in results] == [True, True, False]  # the time series alone decides
    assert "this log keeps no time series ([log] channels = [])" in results[-1].message


@pytest.mark.parametrize("table,message", [
    ("[log]\nevery = 0\n", "log.every: = 0 must be an integer >= 1"),
    ('[log]\nevery = "x"\n', "log.every: = 'x' must be an integer >= 1"),
    ('[log]\nchannels = "plant"\n', "log.channels: = 'plant' must be a list of 'topic' or 'topic.field' names"),
    ('[log]\nchannels = ["plnat"]\n', "log.channels[0]: = 'plnat' matches no logged channel or field (channels: "),
    ("[log]\nkeep = 1\n", "log.keep: unknown key; allowed: channels, every"),
])
def test_a_bad_log_table_is_a_problem_naming_the_key(tmp_path, table, message):
    import re

    with pytest.raises(ArmcosimError, match=re.escape(message)):
        _with_log(tmp_path, table)


def test_campaign_log_options_shrink_the_files_not_the_rows(natives, tmp_path):
    """--log-channels / --log-every over the scenario's [log]: every file keeps what they name, and
    every row is the one a full campaign gives (judged from memory, from every step)."""
    import subprocess
    import sys

    fmus = str(natives["ArmPlant"].parent)
    base = [sys.executable, "-m", "armcosim", "campaign", "fig10", "--duration", "12", "--monte-carlo", "2",
            "--workers", "1", "--fmus", fmus]
    for name, extra in (("full", []), ("small", ["--log-channels", "plant", "--log-every", "10"])):
        res = subprocess.run([*base, "-o", str(tmp_path / name), *extra], capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    full = json.loads((tmp_path / "full" / "results.json").read_text())
    small = json.loads((tmp_path / "small" / "results.json").read_text())
    judged = [k for k in full[0] if k.startswith(("check[", "max_error", "rms_error")) or k == "checks_passed"]
    assert judged and [[r[k] for k in judged] for r in small] == [[r[k] for k in judged] for r in full]
    for r in small:
        log = read_log(tmp_path / "small" / r["log"])
        assert list(log.topics) == ["plant"] and log.topics["plant"]["time"].size == 1200
    bad = subprocess.run([*base, "-o", str(tmp_path / "bad"), "--log-channels", "plnat"], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.strip().startswith(
        "armcosim: error: --log-channels: = 'plnat' matches no logged channel or field")
