"""The paper's synthesis numbers (section V) and independent checks of the analysis tools."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from armcosim.design.comparison_laws import (
    PAPER_ESO_LW,
    PAPER_ESO_LX,
    closed_loop_admittance_transfer,
    eso_gains,
    nac_tf,
    tda_tf,
)
from armcosim.design.feedforward import design_optimal, design_pac, evaluate
from armcosim.design.loops import Gains, fi_channels, fi_loop
from armcosim.design.lqg import PAPER_K1, PAPER_L, design_lqg
from armcosim.design.model import DesiredAdmittance, Plant, Weights
from armcosim.design.norms import freqresp, hinf_norm, sigma_max
from armcosim.design.passivity import positive_real
from armcosim.design.pipeline import design_controller
from armcosim.design.regulator import (
    fig7_loop,
    paper_regulator,
    smallest_gamma2,
    synthesize_regulator,
    youla_regulator,
)
from armcosim.errors import ArmcosimError

PLANT, WEIGHTS = Plant(), Weights()
CASE1 = DesiredAdmittance.from_ratios(PLANT, 0.2, 0.2, 0.2)
CASE2 = DesiredAdmittance.from_ratios(PLANT, 0.1, 0.5, 0.5)
DENSE = np.logspace(-4, 5, 400_000)


def dense_peak(sys) -> float:
    """Independent H∞ estimate: the maximum over a 400 000-point log grid (no refinement)."""
    return float(sigma_max(sys, DENSE).max())


def test_mu1_within_one_percent_for_paper_and_optimal_gains():
    for gains in ("paper", "optimal"):
        assert design_lqg(PLANT, WEIGHTS, gains).mu1 == pytest.approx(0.0148, rel=0.01)


def test_optimal_riccati_gains_are_within_three_percent_of_the_published_ones():
    lq = design_lqg(PLANT, WEIGHTS, "optimal")
    assert np.allclose(lq.K1, PAPER_K1, rtol=0.03)
    assert np.allclose(lq.L, PAPER_L, rtol=0.03)
    # the cost is flat: the published gains are within 0.01 % of the optimal μ1
    assert design_lqg(PLANT, WEIGHTS, "paper").mu1 == pytest.approx(lq.mu1, rel=1e-4)


@pytest.mark.parametrize("desired,K2,K3", [(CASE1, [966.6743, 42.4026], 4.0), (CASE2, [926.6743, 13.4746], 9.0)])
def test_pac_gains_match_the_paper_and_render_exactly_Z2d(desired, K2, K3):
    ff = design_pac(PLANT, WEIGHTS, desired, PAPER_K1)
    assert np.allclose(ff.K2, [K2], atol=5e-5) and ff.K3 == pytest.approx(K3, abs=1e-12)
    assert ff.passive
    d = design_controller(PLANT, WEIGHTS, desired)
    assert d["analysis"]["hinf_Z2_minus_Z2d"] < 1e-9


def test_hinf_norm_survives_the_ab13dd_counterexample():
    ch = fi_channels(fi_loop(PLANT, WEIGHTS, CASE2, PAPER_K1, np.array([[941.99977, 26.40901]]), 4.75), 3)
    ours = hinf_norm(ch["z1w2"])
    independent = dense_peak(ch["z1w2"])
    assert ours.certified
    assert ours.gamma == pytest.approx(independent, rel=1e-6)
    assert ours.gamma == pytest.approx(6.546, abs=1e-3) and 25 < ours.omega < 35
    print("control.linfnorm (SLICOT AB13DD) says", ct.linfnorm(ch["z1w2"])[0])


@pytest.mark.parametrize("desired,gamma_paper_gains", [(CASE1, ([966.5966, 42.3581], 3.9998)),
                                                      (CASE2, ([918.6723, 13.8093], 5.4040))])
def test_eq19_reaches_the_paper_gamma1_with_a_true_norm(desired, gamma_paper_gains):
    K2p, K3p = gamma_paper_gains
    gamma_paper, passive_paper = evaluate(PLANT, WEIGHTS, desired, PAPER_K1, np.array([K2p]), K3p)
    assert passive_paper
    ff = design_optimal(PLANT, WEIGHTS, desired, PAPER_K1)
    assert ff.passive
    assert ff.gamma1 <= gamma_paper + 1e-6  # as good as the paper's optimum
    ch = fi_channels(fi_loop(PLANT, WEIGHTS, desired, PAPER_K1, ff.K2, ff.K3), 3)
    assert ff.gamma1 == pytest.approx(dense_peak(ch["z1w2"]), rel=1e-6)  # never below the true norm
    assert ff.K3 == pytest.approx(K3p, abs=2e-3)


def test_exact_passivity_test_agrees_with_a_dense_grid_and_catches_a_thin_band():
    for K2, K3, expected in [([966.6743, 42.4026], 4.0, True), ([966.6743, 0.0], 4.0, False),
                             ([966.6743, 60.0], 4.0, False), ([966.6743, 42.4026], -0.5, False)]:
        ch = fi_channels(fi_loop(PLANT, WEIGHTS, CASE1, PAPER_K1, np.array([K2]), K3), 3)
        result = positive_real(ch["z2w2"])
        grid_min = freqresp(ch["z2w2"], DENSE)[:, 0, 0].real.min()
        assert result.passive is expected
        assert bool(grid_min >= -1e-12) is expected


def test_paper_regulator_numbers():
    reg = paper_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L)
    assert reg.mu2 == pytest.approx(0.1893, rel=0.005)
    assert reg.hinf_z1w1 == pytest.approx(1.2, abs=0.002)  # "1.19 / 1.5 dB": a value at the bound
    assert np.all(np.linalg.eigvals(reg.Af).real < 0)
    d = design_controller(PLANT, WEIGHTS, CASE1)
    assert d["analysis"]["hinf_z1w1_open_loop"] == pytest.approx(100.0, rel=1e-9)  # 40 dB
    assert d["stable"] and d["passive"]


def independent_norms(reg) -> tuple[float, float]:
    """(μ2, ‖T_z1w1‖∞) of a regulator's Fig. 7 loop without the project's norm routines: the H2
    norm from scipy's Lyapunov solver, the H∞ norm as the peak over the 400 000-point grid."""
    from scipy.linalg import solve_continuous_lyapunov

    loop = fig7_loop(PLANT, WEIGHTS, PAPER_K1, PAPER_L, reg.Af, reg.Bf, reg.Cf)
    A, B, C = np.asarray(loop.A), np.asarray(loop.B), np.asarray(loop.C)
    assert np.all(np.linalg.eigvals(A).real < 0)
    P = solve_continuous_lyapunov(A, -B[:, :2] @ B[:, :2].T)
    return float(np.sqrt(np.trace(C @ P @ C.T))), dense_peak(ct.ss(A, B[:, 2:], C, 0))


@pytest.mark.parametrize("method", ["paper", "synthesize", "youla"])
def test_regulator_norms_agree_with_an_independent_dense_grid(method):
    reg = {"paper": lambda: paper_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L),
           "synthesize": lambda: synthesize_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, nf=3, gamma2=1.2, seed=0),
           "youla": lambda: youla_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, gamma2=1.2, n=12)}[method]()
    mu2, peak = independent_norms(reg)
    assert reg.mu2 == pytest.approx(mu2, rel=1e-9)
    # the grid can only miss a peak, never exceed it: the certified norm is at least the grid's and
    # within the grid's resolution (2.3e-5 per point in log ω) of it
    assert peak <= reg.hinf_z1w1 * (1 + 1e-9)
    assert reg.hinf_z1w1 == pytest.approx(peak, rel=1e-5)
    if method != "paper":
        assert peak < 1.2  # the bound gamma2 holds by the independent measure too


def test_own_reduced_order_regulator_is_feasible_reproducible_and_near_the_paper():
    a = synthesize_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, nf=3, gamma2=1.2, seed=0)
    b = synthesize_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, nf=3, gamma2=1.2, seed=0)
    assert a.hinf_z1w1 < 1.2 and a.mu2 <= 0.20
    assert np.all(np.linalg.eigvals(a.Af).real < 0)
    assert np.array_equal(a.Af, b.Af) and a.mu2 == b.mu2  # (its time is benchmarks/bench_design.py's)


def test_youla_design_goes_below_the_paper_mu2_at_the_same_gamma2():
    y = youla_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, gamma2=1.2, n=12)
    assert y.hinf_z1w1 < 1.2
    assert y.mu2 < 0.1893 * 0.95


def test_infeasible_gamma2_reports_the_smallest_achievable():
    best = smallest_gamma2(PLANT, WEIGHTS, PAPER_K1, PAPER_L)
    assert 1.0 < best < 1.2
    with pytest.raises(ArmcosimError, match="infeasible.*smallest achievable"):
        youla_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, gamma2=0.9)


def test_eso_gains_from_poles_at_minus_40_pi_match_the_paper():
    Lx, Lw = eso_gains(PLANT)
    assert np.allclose(Lx, PAPER_ESO_LX, rtol=2e-3)
    assert Lw == pytest.approx(PAPER_ESO_LW, rel=2e-3)


@pytest.mark.parametrize("law", ["nac", "tda"])
def test_nac_and_tda_render_the_desired_admittance_in_continuous_time(law):
    s = ct.tf("s")
    if law == "nac":
        Gf, Gv = nac_tf(PLANT, CASE1)
        Z = closed_loop_admittance_transfer(PLANT, Gf, Gv * s)
    else:
        F, Gv = tda_tf(PLANT, CASE1)
        Z = closed_loop_admittance_transfer(PLANT, F, Gv * s)
    w = np.logspace(-2, 3, 50)
    z2d = s / (CASE1.md * s**2 + CASE1.bd * s + CASE1.kd)
    assert np.allclose(Z(1j * w), z2d(1j * w), rtol=1e-6)


def test_pd_like_law_loses_pac():
    g = Gains(PAPER_K1, PAPER_L, -PAPER_K1, 0.0, -np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)))
    from armcosim.design.analysis import Z2d_error

    assert Z2d_error(PLANT, WEIGHTS, CASE1, g) > 0.05  # PAC gives ~1e-15


@pytest.mark.parametrize("bad", [dict(md=0.0, bd=1.0, kd=1.0), dict(md=0.2, bd=-1.0, kd=1.0),
                                 dict(md=float("nan"), bd=1.0, kd=1.0)])
def test_non_passive_or_nan_desired_admittance_is_refused(bad):
    with pytest.raises(ArmcosimError, match="md, bd, kd > 0"):
        design_controller(PLANT, WEIGHTS, DesiredAdmittance(**bad))


def test_wrong_weight_shapes_name_the_matrix():
    with pytest.raises(ArmcosimError, match="B0 has shape"):
        design_controller(PLANT, Weights(B0=[[1.0, 0.0]]), CASE1)


def test_md_equal_to_m_is_allowed_and_noted():
    d = design_controller(PLANT, WEIGHTS, DesiredAdmittance(PLANT.m, 0.2 * PLANT.b, 0.2 * PLANT.k))
    assert d["gains"]["K3"] == pytest.approx(0.0, abs=1e-12)
    assert any("md = m" in n for n in d["notes"])


@pytest.mark.parametrize("spec", [{}, {"ratios": [0.5, 0.3, 0.1]}, {"desired": {"md": 0.6, "bd": 2.0, "kd": 3.0}},
                                  {"regulator": "none"}])
def test_the_closed_form_gains_of_a_run_equal_the_design_librarys_bit_for_bit(spec):
    """A run computes the paper's gains with eq. (13) without the design library; design_controller,
    which takes the long way, must give exactly the same numbers."""
    from armcosim.cosim.start_values import closed_form, synthesised

    fast, full = closed_form(spec), synthesised(spec)
    assert fast["gains"] == full["gains"]
    assert fast["plant"] == full["plant"] and fast["desired"] == full["desired"]


def test_closed_form_is_not_taken_where_the_design_library_is_needed():
    from armcosim.cosim.start_values import closed_form

    for spec in ({"lqg": "optimal"}, {"feedforward": "optimal"}, {"regulator": "youla"}):
        assert closed_form(spec) is None
    with pytest.raises(ArmcosimError, match="Table I"):
        closed_form({"plant": {"m": 2.0}})
