"""The numpy-only discretisation inside the FMUs against scipy / python-control, and the discrete
closed loop against the continuous design."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

from armcosim.runtime.laws import ComplementaryLaw, ComplementaryParams, make_law
from armcosim.runtime.numerics import acker_observer, companion_row, expm, zoh
from armcosim.runtime.plant.arm import Arm1Dof, ArmParams

rng = np.random.default_rng(0)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 50.0])
def test_expm_matches_scipy(scale):
    M = rng.standard_normal((6, 6)) * scale
    assert np.allclose(expm(M), scipy_expm(M), rtol=1e-12, atol=1e-14)


def test_zoh_matches_control_c2d():
    A = np.array([[0.0, 1.0], [-8.3, -6.0]])
    B = np.array([[0.0], [0.83]])
    Phi, Gam = zoh(A, B, 1e-3)
    d = ct.c2d(ct.ss(A, B, np.eye(2), 0), 1e-3, "zoh")
    assert np.allclose(Phi, d.A, rtol=1e-12) and np.allclose(Gam, d.B, rtol=1e-12)


def test_ackermann_places_the_observer_poles():
    Phi, _ = zoh(np.array([[0.0, 1.0], [-8.3, -6.0]]), np.array([[0.0], [0.83]]), 1e-3)
    poles = np.array([0.97 + 0.02j, 0.97 - 0.02j])
    L = acker_observer(Phi, np.array([[1.0, 0.0]]), poles)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(Phi - L @ np.array([[1.0, 0.0]]))), np.sort_complex(poles))


def test_companion_realisation_matches_the_transfer_function():
    num, den = [0.96, 75.8, 8.0], [0.24, 1.4464, 2.0]
    A, B, C, D = companion_row([np.array(num)], np.array(den))
    w = np.logspace(-1, 3, 20)
    ours = ct.ss(A, B, C, D)(1j * w)
    assert np.allclose(np.squeeze(ours), ct.tf(num, den)(1j * w), rtol=1e-10)


def test_plant_linear_mode_is_the_exact_solution_of_model_4_with_a_ramp_input():
    arm = Arm1Dof(ArmParams(linear=True))
    h, r0, r1 = 1e-3, 3.0, 200.0
    arm.step(0.0, r0, 0.0, h, r1)
    sys = ct.ss([[0, 1], [-10 / 1.2, -7.232 / 1.2]], [[0], [1 / 1.2]], np.eye(2), 0)
    t = np.linspace(0, h, 20001)
    ref = ct.forced_response(sys, t, r0 + r1 * t).states[:, -1]
    assert np.allclose(arm.x, ref, rtol=1e-7, atol=1e-14)


def test_rk4_nonlinear_mode_converges_with_substeps():
    def final(n):
        arm = Arm1Dof(ArmParams(substeps=n, load_mass=30.0))
        for _ in range(500):
            arm.step(200.0, 0.0, 0.0, 1e-3)  # at the longest RK4 step (1 ms), so the error shows
        return arm.theta

    e1, e2 = abs(final(1) - final(64)), abs(final(2) - final(64))
    assert 0 < e2 < e1 / 8  # fourth order: halving dt cuts the error ~16x


def test_a_long_communication_step_is_integrated_in_rk4_steps_of_at_most_1_ms():
    one, many = Arm1Dof(ArmParams(substeps=1)), Arm1Dof(ArmParams(substeps=1))
    one.step(20.0, 0.0, 0.0, 0.5)
    for _ in range(500):
        many.step(20.0, 0.0, 0.0, 1e-3)
    assert one.theta == pytest.approx(many.theta, rel=1e-12, abs=1e-15) and abs(one.theta) > 0.01


def test_discrete_complementary_loop_is_stable_and_renders_Z2_below_10_hz():
    law = ComplementaryLaw(ComplementaryParams(), 1e-3)
    Phi_c, Gam_c, Cu, Du = law.matrices()
    Phi_p, Gam_p = zoh(np.array([[0.0, 1.0], [-10 / 1.2, -7.232 / 1.2]]), np.array([[0.0], [1 / 1.2]]), 1e-3)
    # closed loop: plant x, controller z; controller inputs [θ, τ]; plant input u + τ
    n = Phi_c.shape[0]
    A = np.zeros((2 + n, 2 + n))
    A[:2, :2] = Phi_p + Gam_p @ Du[:, :1] @ np.array([[1.0, 0.0]])
    A[:2, 2:] = Gam_p @ Cu
    A[2:, :2] = Gam_c[:, :1] @ np.array([[1.0, 0.0]])
    A[2:, 2:] = Phi_c
    B = np.vstack([Gam_p * (1 + Du[0, 1]), Gam_c[:, 1:2]])
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1
    dsys = ct.ss(A, B, np.hstack([[[0.0, 1.0]], np.zeros((1, n))]), 0, 1e-3)
    w = 2 * np.pi * np.array([0.1, 0.5, 1.0, 3.0, 10.0])
    z2d = (1j * w) / (0.24 * (1j * w) ** 2 + 1.4464 * (1j * w) + 2.0)
    ours = np.squeeze(dsys(np.exp(1j * w * 1e-3)))
    # ZOH on the human torque and the sampled feedforward cost ≈ ωh/2 of phase: within 2 % below 10 Hz
    assert np.allclose(np.abs(ours), np.abs(z2d), rtol=0.02)


def test_pd_law_has_no_feedforward_and_no_regulator():
    law = make_law("pd", {})
    assert law.K3 == 0.0 and np.allclose(law.K2, -law.K1) and not np.any(law.Cf)


def test_law_parameters_are_validated_with_names():
    with pytest.raises(ValueError, match="md = -1"):
        make_law("complementary", {"md": -1.0})
    with pytest.raises(ValueError, match="Hurwitz"):
        make_law("complementary", {"Af": [[1.0]], "Bf": [[1.0]], "Cf": [[1.0]]})
    with pytest.raises(ValueError, match="allowed values"):
        make_law("fuzzy", {})


@pytest.mark.parametrize("law", ["complementary", "nac", "tda", "eso"])
def test_every_discrete_law_is_stable_on_model_4_and_renders_Z2d_at_low_frequency(law):
    from armcosim.design.discretize import closed_loop_admittance, discrete_laws
    from armcosim.design.model import DesiredAdmittance, Plant, Weights
    from armcosim.design.pipeline import design_controller

    plant = Plant()
    design = design_controller(plant, Weights(), DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2))
    loop = closed_loop_admittance(discrete_laws(design)[law], plant)
    assert np.max(np.abs(np.linalg.eigvals(loop.A))) < 1
    w = 2 * np.pi * np.array([0.1, 0.5, 1.0, 2.0])
    z2d = (1j * w) / (0.24 * (1j * w) ** 2 + 1.4464 * (1j * w) + 2.0)
    ours = np.squeeze(loop(np.exp(1j * w * 1e-3)))
    assert np.allclose(np.abs(ours), np.abs(z2d), rtol=0.03), np.abs(ours) / np.abs(z2d)


@pytest.mark.parametrize("name", ["complementary", "pd", "nac", "tda", "eso"])
def test_discrete_matrices_step_like_the_law(name):
    """matrices() (used by the stability and admittance analyses) is the law that step() runs."""
    law = make_law(name, {})
    A, B, C, D = law.matrices()
    rng = np.random.default_rng(3)
    inputs = rng.standard_normal((200, 2)) * [0.01, 1.0]
    inputs[0, 0] = 0.0  # the laws start their states at the first angle: with θ[0] = 0 that is x = 0
    x = np.zeros(A.shape[0])
    for v in inputs:
        u_law = law.step(v[0], v[1])
        u_ss = (C @ x + D @ v).item()
        x = A @ x + B @ v
        assert u_law == pytest.approx(u_ss, rel=1e-9, abs=1e-9)


def test_the_eso_loop_is_linearly_unstable_with_the_load_while_the_proposed_stays_stable():
    """Why fig12_eso diverges: linearised with the 8.8 kg load (inertia 1.2 + 8.8·0.91², stiffness
    10 + 8.8·9.8·0.91), the ESO loop has a pole outside the unit circle; the proposed one does not."""
    from armcosim.design.discretize import closed_loop_admittance, discrete_law
    from armcosim.design.model import Plant

    loaded = Plant(1.2 + 8.8 * 0.91**2, 7.232, 10.0 + 8.8 * 9.8 * 0.91)

    def radius(law):
        return np.max(np.abs(np.linalg.eigvals(closed_loop_admittance(discrete_law(law, {}), loaded).A)))

    assert radius("eso") > 1.0 > radius("complementary")
    assert radius("tda") < 1.0 and radius("nac") < 1.0


def test_the_eso_instability_with_the_load_is_not_a_sampling_effect():
    """The continuous ESO loop of eq. (30)-(31), built here from the paper's gains alone, is already
    unstable on the loaded arm: its model's input gain 1/m is seven times the loaded arm's."""
    m, b, k = 1.2, 7.232, 10.0
    K1, Lx, Lw = np.array([-966.6743, -42.4026]), [370.96, 4.51e4], 2.38e6

    def loop(M, K):
        # states [θ, θ̇, θ̂, θ̂̇, ŵ1]; u = K1 x̂ − ŵ1 (τ = 0, xd = 0)
        u = np.array([0.0, 0.0, K1[0], K1[1], -1.0])
        A = np.zeros((5, 5))
        A[0, 1] = 1.0
        A[1] = u / M
        A[1, 0] -= K / M
        A[1, 1] -= b / M
        A[2, 3] = 1.0
        A[3] = u / m
        A[3, 2] -= k / m
        A[3, 3] -= b / m
        A[3, 4] += 1.0 / m
        for row, gain in ((2, Lx[0]), (3, Lx[1]), (4, Lw)):
            A[row, 0] += gain
            A[row, 2] -= gain
        return np.linalg.eigvals(A)

    assert np.max(loop(m, k).real) < -20  # on the nominal model (4): stable, as designed
    loaded = loop(m + 8.8 * 0.91**2, k + 8.8 * 9.81 * 0.91)
    worst = loaded[np.argmax(loaded.real)]
    assert 1.5 < worst.real < 2.5 and abs(worst.imag) == pytest.approx(17.9, abs=0.3)


def test_the_observer_is_fed_the_applied_torque_when_the_limit_is_active():
    """With matching limits in controller and plant, saturation does not disturb the observer:
    f stays 0 (it would not if the observer saw the unsaturated command)."""
    residual = {}
    for limit in (0.0, 20.0):
        law = make_law("complementary", {"torque_limit": limit})
        arm = Arm1Dof(ArmParams(linear=True, torque_limit=limit))
        saturated, f_max = 0, 0.0
        for k in range(3000):
            tau = 15.0 * np.sin(2 * np.pi * 1.0 * k * 1e-3)  # held over each step
            u = law.step(arm.theta, tau, True)
            saturated += abs(u) >= limit > 0
            f_max = max(f_max, abs(law.last["f"]))
            arm.step(u, tau, 0.0, 1e-3)
        residual[limit] = (saturated, f_max)
    assert residual[20.0][0] > 100  # the limit was really active
    assert residual[20.0][1] < 1e-9 and residual[0.0][1] < 1e-9
