"""Exact solutions, run against both kinds of FMU through the master's own calls: a change made
alike in the Python and the C model (which the differential tests cannot see) fails here.

* the linear plant (model 4) is the exact solution: its free response is expm(A t) x0, and under
  a held motor torque plus a first-order-hold human torque (the ramp the master passes as
  ``tau_rate``) it is the exact solution of the augmented ramp system, step by step;
* the nonlinear plants conserve energy when undamped (1-DOF and 2-DOF);
* the controller's discrete poles are e^{λh} of its continuous design's poles: identified from
  the FMU closed around an exact plant model (Ho–Kalman on the Hankel matrix of its impulse
  response), not read from its matrices.
"""

from __future__ import annotations

import math

import numpy as np
from drive import Driver
from scipy.linalg import expm, svd

from armcosim.cosim.fmu_instance import FmuInstance
from armcosim.runtime import paper
from armcosim.runtime.plant.arm import Arm2Dof, Arm2Params, ArmParams, G

H = 1e-3
M, B, K = paper.M, paper.B, paper.K
A = np.array([[0.0, 1.0], [-K / M, -B / M]])  # model (4): m θ̈ + b θ̇ + k θ = u + τ + d
BU = np.array([0.0, 1.0 / M])


def _plant(kind_fmus, start: dict, model: str = "ArmPlant") -> tuple[FmuInstance, Driver]:
    p = FmuInstance(kind_fmus[model], "plant")
    p.set_start(start)
    p.initialise(0.0, 100.0)
    return p, Driver(p)


def test_the_linear_plants_free_response_is_expm(kind_fmus):
    x0 = np.array([0.3, -0.7])
    p, d = _plant(kind_fmus, {"linear": True, "theta0": x0[0], "omega0": x0[1]})
    out = p.port(["theta", "omega"])
    got = []
    for k in range(3000):
        d.step(k * H, H)
        got.append(d.read(out))
    p.close()
    exact = np.array([expm(A * (k + 1) * H) @ x0 for k in range(3000)])
    assert np.max(np.abs(np.array(got) - exact)) <= 1e-12 * np.max(np.abs(exact))
    assert abs(exact[-1, 0]) < 1e-2 * x0[0]  # it moved: model (4) is just overdamped (ζ = 1.04)


def test_the_linear_plant_under_a_held_and_a_first_order_hold_torque_is_exact(kind_fmus):
    """u held over each step, τ(t) = τ_k + τ̇_k (t − t_k): the exact discretisation of the
    augmented system [x, τ, τ̇] (a 4x4 matrix exponential), independent of the plant's own."""
    p, d = _plant(kind_fmus, {"linear": True})
    inputs, out = p.port(["u", "tau", "tau_rate"]), p.port(["theta", "omega", "tau_meas"])
    rng = np.random.default_rng(5)
    aug = np.zeros((5, 5))  # [θ, ω, u, τ, τ̇]: u and τ̇ held, τ ramps
    aug[:2, :2], aug[1, 2], aug[1, 3], aug[3, 4] = A, 1 / M, 1 / M, 1.0
    step = expm(aug * H)
    x = np.zeros(2)
    worst, scale = 0.0, 0.0
    for k in range(2000):
        t = k * H
        tau, rate = 10 * math.sin(math.pi * t), 10 * math.pi * math.cos(math.pi * t)
        u = float(rng.normal(0, 5))
        theta, omega, tau_meas = d.exchange(inputs, [u, tau, rate], out, t, H)
        assert tau_meas == tau  # the sensor is the feedthrough of τ at the step's start
        x = (step @ np.array([*x, u, tau, rate]))[:2]
        worst, scale = max(worst, float(np.max(np.abs([theta, omega] - x)))), max(scale, float(np.max(np.abs(x))))
    p.close()
    assert worst <= 1e-11 * scale and scale > 0.1


def test_the_undamped_nonlinear_one_joint_arm_conserves_energy(kind_fmus):
    params = ArmParams(b=1e-12, theta0=1.0)
    p, d = _plant(kind_fmus, {"b": params.b, "theta0": params.theta0})
    out = p.port(["theta", "omega"])

    def energy(theta, omega):
        return 0.5 * (params.m + params.m2) * omega**2 + \
            (params.k + params.load_mass * G * params.load_arm) * (1 - math.cos(theta))

    e0 = energy(params.theta0, 0.0)
    thetas = []
    for k in range(5000):
        d.step(k * H, H)
        theta, omega = d.read(out)
        thetas.append(theta)
        assert abs(energy(theta, omega) - e0) < 1e-9 * e0
    p.close()
    assert min(thetas) < -0.9  # it swung to the other side


def test_the_undamped_two_joint_arm_conserves_energy(kind_fmus):
    params = Arm2Params(b=1e-12, theta1_0=0.5, theta2_0=-0.3)
    p, d = _plant(kind_fmus, {"b": params.b, "theta1_0": params.theta1_0, "theta2_0": params.theta2_0},
                  "ArmPlant2Dof")
    out = p.port(["theta1", "theta2", "omega1", "omega2"])
    mass_matrix = Arm2Dof(params).mass_matrix  # tested against the Lagrangian in test_plant.py
    link = params.link_mass

    def energy(q1, q2, w1, w2):
        w = np.array([w1, w2])
        potential = ((params.k + (link + params.load_mass) * G * params.link1) * (1 - math.cos(q1))
                     + (params.k + params.load_mass * G * params.link2) * (1 - math.cos(q1 + q2)))
        return 0.5 * w @ mass_matrix(q2) @ w + potential

    e0 = energy(0.5, -0.3, 0.0, 0.0)
    moved = 0.0
    for k in range(3000):
        d.step(k * H, H)
        q1, q2, w1, w2 = d.read(out)
        moved = max(moved, abs(q2 + 0.3))
        assert abs(energy(q1, q2, w1, w2) - e0) < 1e-7 * e0
    p.close()
    assert moved > 0.1


def _closed_loop_impulse(kind_fmus, law: str, n: int) -> np.ndarray:
    """θ[k] of the controller FMU closed around the exact ZOH model of the linear plant (computed
    here with expm, not by any armcosim code), after a unit torque impulse d at the first sample:
    the Markov parameters from the disturbance to the angle."""
    c = FmuInstance(kind_fmus["ArmController"], "controller")
    c.set_start({"law": law})
    c.initialise(0.0, 100.0)
    d = Driver(c)
    inputs, out = c.port(["theta_meas", "tau_meas"]), c.port(["u"])
    phi, gam = _zoh(A, BU)
    x, response = np.zeros(2), []
    for k in range(n + 1):
        (u,) = d.exchange(inputs, [float(x[0]), 0.0], out, k * H, H)
        x = phi @ x + gam * (u + (1.0 if k == 0 else 0.0))
        response.append(float(x[0]))
    c.close()
    return np.array(response)


def _zoh(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = a.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = a, b
    e = expm(aug * H)
    return e[:n, :n], e[:n, n]


def _identified_poles(markov: np.ndarray, order: int) -> np.ndarray:
    """Ho–Kalman: the poles of the minimal realisation of a Markov sequence."""
    rows = (len(markov) - 1) // 2
    hankel = np.array([markov[i:i + rows] for i in range(rows)])
    shifted = np.array([markov[i + 1:i + 1 + rows] for i in range(rows)])
    u, s, vt = svd(hankel)
    root = np.diag(1 / np.sqrt(s[:order]))
    return np.linalg.eigvals(root @ u[:, :order].T @ shifted @ vt[:order].T @ root)


def _feedback_poles() -> np.ndarray:
    """eig(Φ + Γ K1): the state feedback on the exact discrete plant (separation principle)."""
    phi, gam = _zoh(A, BU)
    return np.linalg.eigvals(phi + np.outer(gam, paper.K1))


def test_the_complementary_controllers_discrete_poles_are_its_continuous_designs_mapped(kind_fmus):
    """Closed around the exact plant, the loop's poles are eig(Φ + Γ K1) ∪ e^{eig(A − L C) h}
    ∪ e^{eig(Af) h}: the observer and the regulator discretised exactly, as identified from the
    FMU's input-output data alone (an Euler regulator, 1 + λh, is off by (λh)²/2 ≈ 0.05 here)."""
    observer = np.linalg.eigvals(A - np.outer(paper.L, [1.0, 0.0]))
    regulator = np.linalg.eigvals(np.array(paper.AF))
    expected = np.concatenate([_feedback_poles(), np.exp(observer * H), np.exp(regulator * H)])
    poles = _identified_poles(_closed_loop_impulse(kind_fmus, "complementary", 600), order=7)
    for z in expected:
        assert np.min(np.abs(poles - z)) < 1e-7, (z, poles)
    euler = 1 + regulator * H
    assert all(np.min(np.abs(poles - z)) > 1e-3 for z in euler if np.min(np.abs(expected - z)) > 1e-3)


def test_the_eso_controllers_observer_poles_are_e_to_the_minus_40_pi_h(kind_fmus):
    """The ESO law's three observer error poles at −40π (eq. 30), mapped by e^{λh} = 0.88177 and
    not by Euler's 1 + λh = 0.87434, beside the state feedback's eig(Φ + Γ K1)."""
    poles = _identified_poles(_closed_loop_impulse(kind_fmus, "eso", 600), order=5)
    for z in _feedback_poles():
        assert np.min(np.abs(poles - z)) < 1e-7, (z, poles)
    triple = sorted(poles, key=lambda z: abs(z - math.exp(paper.ESO_POLE * H)))[:3]
    # a triple pole moves by the cube root of the data's rounding; the centroid stays put
    assert all(abs(z - math.exp(paper.ESO_POLE * H)) < 1e-3 for z in triple), triple
    assert abs(np.mean(triple) - math.exp(paper.ESO_POLE * H)) < 1e-8
