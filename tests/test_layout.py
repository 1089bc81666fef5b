"""The Foxglove layout each run writes beside its log (issue 26): the layout format's structure
(configById, the mosaic tree of panel ids, user scripts), every path naming what the log holds,
and the report's drawing of the same panels from the log, curve by curve."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from saved_figures import saved_figures

from armcosim import scenario
from armcosim.cosim import master
from armcosim.evaluation.extra_figures import layout_figure
from armcosim.evaluation.metrics import log_scenario
from armcosim.mcaplog import read_log
from armcosim.scenario.layout import SCRIPT_TOPIC


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) == {"first", "second", "direction", "splitPercentage"} and node["direction"] == "column"
    assert 0 < node["splitPercentage"] < 100
    return _leaves(node["first"]) + _leaves(node["second"])


@pytest.fixture(scope="module", params=["fig10", "fig14_2dof"])
def run(request, natives, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    log = read_log(master.run(scenario.with_duration(scenario.load(request.param), 1.0), out,
                              natives["ArmPlant"].parent).log_path)
    return log, json.loads((out / f"{request.param}.layout.json").read_text())


def test_the_layout_has_foxgloves_structure_and_names_only_what_the_log_holds(run):
    log, layout = run
    assert set(layout) >= {"configById", "layout", "userNodes", "globalVariables", "playbackConfig"}
    leaves = _leaves(layout["layout"])
    assert sorted(leaves) == sorted(layout["configById"])  # every panel placed, nothing placed twice
    assert all(re.fullmatch(r"(Plot|StateTransitions)!\w+", key) for key in leaves)
    fields = {f"/{topic}.{f}" for topic, fs in log.topics.items() for f in fs if f != "time"}
    scripts = {}
    for name, node in layout["userNodes"].items():
        code = node["sourceCode"]
        [inputs] = re.findall(r"export const inputs = (\[.*\]);", code)
        [output] = re.findall(r"export const output = (\".*\");", code)
        assert json.loads(output) == SCRIPT_TOPIC + name
        assert set(json.loads(inputs)) <= {f"/{t}" for t in log.topics}
        for topic, field in re.findall(r'latest\["(/\w+)"\]\.message\.(\w+)', code):
            assert f"{topic}.{field}" in fields, (name, topic, field)
        scripts[SCRIPT_TOPIC + name] = code
    for key, panel in layout["configById"].items():
        assert panel["paths"], key
        for path in panel["paths"]:
            assert path["timestampMethod"] == "receiveTime" and path["enabled"] is True
            topic = path["value"].rsplit(".", 1)[0]
            assert path["value"] in fields or topic in scripts, (key, path)
    sc = log_scenario(log)  # the run's, cut to its duration
    assert sc.phases
    phases = next(code for code in scripts.values() if "phases" in code)
    assert all(json.dumps(p["name"]) in phases for p in sc.phases)
    plots = {p["title"]: [q["value"] for q in p["paths"]] for p in layout["configById"].values()}
    timed = next(v for k, v in plots.items() if k.startswith("doStep"))
    assert timed == sorted(f"/step_time.{f}" for f in log.topics["step_time"] if f.endswith("_do_step"))


def test_the_report_draws_the_layouts_panels_from_the_log(run, tmp_path):
    log, layout = run
    [fig] = saved_figures(layout_figure, log, tmp_path / "layout.png", "t")
    panels = [layout["configById"][key] for key in _leaves(layout["layout"])]
    assert len(fig.axes) == len(panels)
    for ax, panel in zip(fig.axes, panels, strict=True):
        assert panel["title"].startswith(ax.get_title(loc="left"))
        lines = {line.get_label(): line for line in ax.get_lines()}
        for path in panel["paths"]:
            if path["value"].endswith(".phase"):
                continue  # drawn as the phases' shading and names
            line = lines[path["label"]]
            if path["value"].startswith(SCRIPT_TOPIC):  # an error: desired − actual, computed here again
                expr = path["label"].split(": ", 1)[-1].removeprefix("e = ")
                a, b = (s.strip() for s in expr.split(" - "))
                expected = log.signal(a) - log.signal(b)
            else:
                expected = log.signal(path["value"].lstrip("/"))
            assert np.array_equal(line.get_ydata(), expected), path


def test_a_campaigns_runs_write_no_layout(natives, tmp_path):
    from armcosim.campaign.runner import run_campaign

    run_campaign("fig10", tmp_path, monte_carlo=1, workers=1, progress=lambda line: None,
                 fmu_dir=natives["ArmPlant"].parent)
    assert list(tmp_path.glob("*.mcap")) and not list(tmp_path.glob("*.layout.json"))
