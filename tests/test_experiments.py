"""Section V.C rebuilt as co-simulations: comparison, workload, 2-DOF, identified admittance,
passivity observer, and the report over all scenarios — every number computed from the logs."""

from __future__ import annotations

import re

import numpy as np
import pytest
from readme_numbers import check

from armcosim import scenario
from armcosim.cli import main
from armcosim.cosim import master
from armcosim.evaluation.check import run_checks
from armcosim.evaluation.identify import identify
from armcosim.evaluation.metrics import phase_stats
from armcosim.evaluation.workload import workload
from armcosim.mcaplog import read_log


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("experiments")


def run(name, out, fmu_dir, **kw):
    result = master.run(scenario.load(name), out, fmu_dir, **kw)
    return result, read_log(result.log_path)


@pytest.fixture(scope="module")
def fig12(out, fmu_dir):
    return {law: run(f"fig12_{law}", out, fmu_dir) for law in ("proposed", "tda", "nac", "eso")}


def test_comparison_ordering_follows_from_the_logs(fig12):
    swing = {law: next(s for s in phase_stats(log) if s.name == "swing").max_error
             for law, (res, log) in fig12.items() if res.completed}
    assert set(swing) == {"proposed", "tda", "nac"}
    assert swing["proposed"] < swing["tda"] < swing["nac"]  # the paper's order for these three
    for law in ("proposed", "tda", "nac"):
        assert 0.4 < np.max(np.abs(fig12[law][1].signal("plant.theta"))) < 0.6  # "about 0.5 rad"


def test_eso_diverges_with_the_heavy_load_and_is_reported_not_tuned_away(fig12):
    res, log = fig12["eso"]
    assert not res.completed and "diverged" in res.diagnosis
    assert log.complete and log.topics["plant"]["theta"].size > 1000
    assert "run completed" in {r.name for r in run_checks(log) if not r.passed}


def test_workload_is_computed_from_the_logged_signals(out, fmu_dir):
    res, log = run("fig13_workload", out, fmu_dir)
    assert res.completed
    w = workload(log)
    t, tau, u, om = log.time("plant"), log.signal("plant.tau"), log.signal("plant.u_applied"), log.signal("plant.omega")
    m = (t >= w["t_A"]) & (t <= w["t_B"])
    # independent rectangle-rule integrals of the same logged samples
    assert w["W_h"] == pytest.approx(np.sum(tau[m] * om[m]) * 1e-3, rel=0.02)
    assert w["W_r"] == pytest.approx(np.sum(u[m] * om[m]) * 1e-3, rel=0.02)
    assert 0 < w["W_h"] < 0.05 * w["W_r"]  # the human does a few percent of the robot's work
    lift = w["W_q_load_physics"] + w["W_q_link_physics"]
    assert lift < w["W_h"] + w["W_r"] < 1.5 * lift  # energy balance: potential rise + losses
    assert w["W_q_paper_formula"] == pytest.approx(8.8 * 9.8 * 0.91 * (np.sin(1.2293) - np.sin(0.0911)))


def test_passivity_observer_passes_the_paper_design_and_flags_a_non_passive_one(out, fmu_dir):
    _, good = run("passivity_probe", out, fmu_dir, log_name="good.mcap")
    _, bad = run("passivity_probe", out, fmu_dir, log_name="bad.mcap", parameters={"controller.K2[2]": 0.0})
    verdict = {name: next(r for r in run_checks(log) if r.name == "passivity observer")
               for name, log in (("good", good), ("bad", bad))}
    assert verdict["good"].passed and not verdict["bad"].passed
    assert verdict["bad"].value < -1.0  # joules returned to the human


def test_identified_admittance_is_within_one_db_of_the_design(out, fmu_dir):
    _, log = run("admittance_id", out, fmu_dir)
    data = identify(log)
    assert np.max(np.abs(data["gap_db"])) < 1.0
    assert np.max(np.abs(data["gap_deg"])) < 5.0
    assert all(r.passed for r in run_checks(log))


def test_two_dof_runs_two_controller_instances_side_by_side(out, fmu_dir):
    res, log = run("fig14_2dof", out, fmu_dir)
    assert res.completed
    t = log.time("plant")
    m = t >= 5.0
    e1 = np.max(np.abs(log.signal("controller1.theta_d")[m] - log.signal("plant.theta1")[m]))
    e2 = np.max(np.abs(log.signal("controller2.theta_d")[m] - log.signal("plant.theta2")[m]))
    assert e1 < 0.1 and e2 < 0.1
    assert not np.allclose(log.signal("controller1.u"), log.signal("controller2.u"))


def test_one_command_reports_all_scenarios(tmp_path, fmu_dir, fig12):
    assert main(["report", "--scenarios", "all", "-o", str(tmp_path), "--fmus", str(fmu_dir)]) == 0
    text = (tmp_path / "report.md").read_text()
    for needle in ("0.3118", "0.0454", "0.0496", "0.0302", "1.8376", "113.789", "82.9307", "0.0545", "0.0382",
                   "4.0274", "5.6985", "STOPPED"):
        assert needle in text, needle
    # the simulated numbers beside the paper's, as the runs give them (not only the paper's, copied)
    for law, paper in (("proposed", "0.0302"), ("tda", "0.0454"), ("nac", "0.3118")):
        row = f"| maximum admittance error (rad) | {_swing_error(fig12[law][1]):.4g} | {paper} |"
        assert row in text, row
    page = (tmp_path / "index.html").read_text()
    assert page.count("<img ") == len(re.findall(r' alt="[^"]+"', page)) >= len(scenario.builtin_scenarios())
    assert len(list(tmp_path.glob("*.png"))) >= len(scenario.builtin_scenarios())
    # sections in the paper's order (V.A-B design, Fig. 10, the identified admittance, Fig. 12 a-d, 13, 14),
    # then the README's probe and its K2[2] = 0 variant; each names its log and seed
    logs = re.findall(r"<h2 id='run-[^']+'>[^<]*</h2><p>Log <code>([^<]+)</code>, seed \d+", page)
    assert logs == ["fig10.mcap", "admittance_id.mcap", "fig12_nac.mcap", "fig12_tda.mcap", "fig12_eso.mcap",
                    "fig12_proposed.mcap", "fig13_workload.mcap", "fig14_2dof.mcap", "passivity_probe.mcap",
                    "passivity_probe-K2_2_0.mcap"]
    assert page.index("<h2 id='summary'>") < page.index("<h2 id='design'>Design") < page.index("fig10.mcap")
    # each section's checks, as `armcosim check` judges its log, with their numbers
    assert page.count("<h3>Checks: ") == len(logs)
    probe = page[page.index("passivity_probe.mcap"):]  # the probe's two sections are the last
    energies = re.findall(r"<td>passivity observer</td><td class='(pass|fail)'>\w+</td><td>(-?[\d.]+) J</td>", probe)
    assert [kind for kind, _ in energies] == ["pass", "fail"]  # the paper's design, then K2[2] = 0
    assert float(energies[0][1]) >= -0.01 and float(energies[1][1]) < -6.0  # W − E_d (J)
    assert "fig12_eso" in page and "<td class='fail'>FAIL</td>" in page  # the ESO run diverges, and says so
    _renders_in_a_browser(tmp_path / "index.html")


def _renders_in_a_browser(page) -> None:
    """What a user sees: the page in headless Chromium, drawn from top to bottom (no broken images)."""
    import shutil
    import subprocess

    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        pytest.skip("no headless browser (apt-get install chromium; .ci/run installs it)")
    from matplotlib.image import imread

    shot = page.parent / "shot.png"
    res = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                          "--window-size=1100,30000", f"--screenshot={shot}", page.as_uri()],
                         capture_output=True, text=True, timeout=180)
    assert res.returncode == 0 and shot.is_file(), res.stderr[-800:]
    pixels = imread(shot)[:, :, :3]
    drawn = pixels.std(axis=1) > 0.02  # pixel rows with something on them
    assert drawn.sum() > 15_000, drawn.sum()  # ten sections of figures and tables, not a blank page


def _swing_error(log) -> float:
    return next(s for s in phase_stats(log) if s.name == "swing").max_error


def test_the_readme_table_of_section_v_c_is_what_the_runs_give(fig12, out, fmu_dir):
    check(r"`fig12_proposed` max admittance error \| {n} rad", _swing_error(fig12["proposed"][1]))
    check(r"`fig12_tda` \| {n} rad", _swing_error(fig12["tda"][1]))
    check(r"`fig12_nac` \| {n} rad", _swing_error(fig12["nac"][1]))
    eso = fig12["eso"][0]
    check(r"`fig12_eso` \| diverges at t ≈ {n} s", eso.steps * 1e-3)
    _, lift = run("fig13_workload", out, fmu_dir, log_name="readme13.mcap")
    w = workload(lift)
    check(r"`fig13_workload` W_h, W_r \(A→B\) \| {n} J, {n} J \(human {n} %\)", w["W_h"], w["W_r"],
          100 * w["W_h"] / w["W_r"])
    check(r"load potential, paper's formula / eq\. \(1\) physics \| {n} J / {n} J", w["W_q_paper_formula"],
          w["W_q_load_physics"])
    _, two = run("fig14_2dof", out, fmu_dir, log_name="readme14.mcap")
    m = two.time("plant") >= 5.0
    errors = [np.max(np.abs(two.signal(f"controller{j}.theta_d")[m] - two.signal(f"plant.theta{j}")[m]))
              for j in (1, 2)]
    check(r"`fig14_2dof` max errors joint 1, 2 \| {n}, {n} rad", *errors)
    check(r"`fig14_2dof` max interaction torques \| {n}, {n} N·m",
          *(np.max(np.abs(two.signal(f"human{j}.value"))) for j in (1, 2)))
    _, ident = run("admittance_id", out, fmu_dir, log_name="readme_id.mcap")
    data = identify(ident)
    check(r"`admittance_id` identified τ→θ̇ vs Z̄2, 0\.2–8 Hz \| ≤ {n} dB, ≤ {n}°",
          np.max(np.abs(data["gap_db"])), np.max(np.abs(data["gap_deg"])))
    _, good = run("passivity_probe", out, fmu_dir, log_name="readme_good.mcap")
    _, bad = run("passivity_probe", out, fmu_dir, log_name="readme_bad.mcap", parameters={"controller.K2[2]": 0.0})
    observer = {name: next(r for r in run_checks(log) if r.name == "passivity observer")
                for name, log in (("good", good), ("bad", bad))}
    assert observer["good"].passed and observer["good"].value >= -0.01  # README: ≥ 0 J (within the tolerance)
    check(r"`K2\[2\]=0` \| ≥ 0 J / {n} J \(flagged\)", observer["bad"].value)
