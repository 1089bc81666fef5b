"""The figures the report adds as the paper draws them: Fig. 13's workload, the passivity
observer's W − E_d, Fig. 14's curves named in words with their legends beside the axes."""

from __future__ import annotations

import numpy as np
import pytest
from saved_figures import legend_outside, saved_figures

from armcosim import scenario
from armcosim.cosim import master
from armcosim.errors import ArmcosimError
from armcosim.evaluation.check import run_checks
from armcosim.evaluation.extra_figures import passivity_figure, sample_at, workload_figure
from armcosim.evaluation.metrics import cumulative_work, workload_setting
from armcosim.evaluation.report import time_figure
from armcosim.evaluation.workload import workload
from armcosim.mcaplog import read_log


def _figure_of(draw, *args):
    """The one Figure ``draw`` saved."""
    (fig,) = saved_figures(draw, *args)
    return fig


def _legend_texts(ax) -> list[str]:
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


@pytest.fixture(scope="module")
def logs(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    return {name: read_log(master.run(scenario.load(name), out, fmu_dir).log_path)
            for name in ("fig13_workload", "passivity_probe", "fig14_2dof")}


def test_fig13_draws_the_lift_from_a_to_b_and_both_works_beside_the_papers(logs, tmp_path):
    log = logs["fig13_workload"]
    w = workload(log)
    t = log.time("plant")
    omega = log.signal(workload_setting(log, "velocity"))
    for key, torque in (("W_h", "human"), ("W_r", "robot")):  # the curve's value at B is the table's W
        curve = cumulative_work(t, log.signal(workload_setting(log, torque)), omega, w["t_A"])
        assert abs(curve[sample_at(t, w["t_B"])] - w[key]) <= 1e-12 * abs(w[key]), key
        assert curve[t < w["t_A"]].max() == 0.0
    fig = _figure_of(workload_figure, log, tmp_path / "w.png", "Fig. 13")
    angle, tau_h, robot, works = fig.axes[:4]
    labels = _legend_texts(works)
    assert labels == [f"W_h(t) from A: {w['W_h']:.4g} J at B (paper 1.8376 J)",
                      f"W_r(t) from A: {w['W_r']:.4g} J at B (paper 113.7887 J)"]
    marked = [(round(float(line.get_xdata()[0]), 9), float(line.get_ydata()[0])) for line in angle.get_lines()
              if line.get_marker() == "o"]
    assert marked == [(round(w["t_A"], 9), 0.0911), (round(w["t_B"], 9), -1.2293)]
    assert [t.get_text().split(" (")[0] for t in angle.texts] == [" A", " B"]
    assert _legend_texts(tau_h) == ["τh, the human's torque (plant.tau)"]
    assert _legend_texts(robot) == ["the robot's torque (plant.u_applied)"]
    assert all(legend_outside(fig, ax) for ax in (angle, tau_h, robot))


def test_the_passivity_figure_shows_w_minus_e_d_against_zero_and_the_tolerance(logs, tmp_path):
    log = logs["passivity_probe"]
    observer = next(c for c in run_checks(log) if c.name == "passivity observer")
    fig = _figure_of(passivity_figure, log, tmp_path / "p.png", "the probe: dissipated energy W − E_d")
    (ax,) = fig.axes
    assert ax.get_title() == "the probe: dissipated energy W − E_d"
    flat = sorted(float(line.get_ydata()[0]) for line in ax.get_lines() if len(set(line.get_ydata())) == 1
                  and line.get_marker() in ("None", ""))
    assert flat == [-0.01, 0.0]  # the tolerance and the zero line
    lowest = next(line for line in ax.get_lines() if line.get_marker() == "o")
    assert float(lowest.get_ydata()[0]) == pytest.approx(observer.value, rel=1e-12)
    assert legend_outside(fig, ax)


def test_fig14_names_each_curve_once_in_words_beside_the_data(logs, tmp_path):
    fig = _figure_of(time_figure, logs["fig14_2dof"], tmp_path / "f.png", "Fig. 14")
    angle, error, torque = fig.axes
    assert _legend_texts(angle) == ["joint 1 desired", "joint 1 actual", "joint 2 desired", "joint 2 actual"]
    assert _legend_texts(error) == ["joint 1 error", "joint 2 error"]
    assert _legend_texts(torque) == ["joint 1 robot torque", "joint 2 robot torque", "joint 1 human torque",
                                     "joint 2 human torque"]
    colours = [line.get_color() for line in angle.get_lines()]
    assert colours[0] == colours[1] != colours[2] == colours[3]  # a joint's desired and actual share one
    assert all(legend_outside(fig, ax) for ax in fig.axes)


def test_a_label_for_a_signal_the_run_does_not_log_is_refused(tmp_path):
    from armcosim.scenario import resolve

    text = resolve("fig14_2dof").read_text().replace('"plant.theta1" = "joint 1 actual"', '"plant.nope" = "x"')
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ArmcosimError, match=r"report\.labels\.plant\.nope: .* logs no signal 'nope'"):
        scenario.load(tmp_path / "bad.toml")


def test_fig11_for_three_bounds_each_regulator_meets_its_own_and_a_lower_bound_lowers_the_peak(tmp_path):
    """The paper: 'reducing the given bound γ2 also brings down the maximum singular value'. Each
    own order-3 regulator's curve, computed on its own frequency grid, stays under its γ2, and the
    peaks fall with γ2; the figure labels each curve with its bound and its norms."""
    from armcosim.design.model import DesiredAdmittance, Plant, Weights
    from armcosim.design.paper_figures import GAMMA2_VARIANTS, gamma2_curves, gamma2_figure
    from armcosim.design.pipeline import design_controller

    plant, weights = Plant(), Weights()
    desired = DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2)
    designs = {g: design_controller(plant, weights, desired, regulator="synthesize", gamma2=g) for g in GAMMA2_VARIANTS}
    w = np.logspace(-2, 4, 2000)
    peaks = {g: float(sv.max()) for g, sv in gamma2_curves(plant, weights, desired, designs, w).items()}
    assert sorted(GAMMA2_VARIANTS) == list(GAMMA2_VARIANTS) and 1.2 in GAMMA2_VARIANTS
    for g, peak in peaks.items():
        assert peak <= g * (1 + 1e-6) and peak <= designs[g]["hinf_z1w1"] * (1 + 1e-6), (g, peak)
    assert peaks[1.05] < peaks[1.2] < peaks[2.0]
    fig = _figure_of(gamma2_figure, plant, weights, desired, designs, w / (2 * np.pi), w, tmp_path / "g.png")
    assert [t.split(":")[0] for t in _legend_texts(fig.axes[0])] == ["γ2 = 1.05", "γ2 = 1.2", "γ2 = 2"]


def test_a_variants_figures_carry_its_own_title(fmu_dir, tmp_path):
    """The probe's K2[2] = 0 variant had the base run's title on its time figure."""
    from loop_scenario import write_loop

    from armcosim.evaluation.report import write_run_report

    path = write_loop(tmp_path, name="variant", duration=0.2, seed=3, noise=1e-10, design="")
    log = read_log(master.run(scenario.load(path), tmp_path, fmu_dir, parameters={"controller.K3": 3.5}).log_path)
    time_response, step_times, layout = saved_figures(write_run_report, log, tmp_path / "r")
    assert time_response._suptitle.get_text().endswith("(with controller.K3 = 3.5)")
    assert "(with controller.K3 = 3.5): wall time per step" in step_times.axes[0].get_title().replace("\n", " ")
    assert "(with controller.K3 = 3.5): the Foxglove layout's" in layout._suptitle.get_text().replace("\n", " ")
