"""The arm models against physics: energy, friction law, limits, sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armcosim.runtime.plant.arm import Arm1Dof, Arm2Dof, Arm2Params, ArmParams, G, friction_torque
from armcosim.runtime.plant.sensors import encoder_resolution, quantise


def test_one_joint_conserves_energy_without_damping():
    p = ArmParams(b=1e-12, theta0=1.0)
    arm = Arm1Dof(p)

    def energy():
        return 0.5 * (p.m + p.m2) * arm.omega**2 + (p.k + p.load_mass * G * p.load_arm) * (1 - math.cos(arm.theta))

    e0 = energy()
    for _ in range(5000):
        arm.step(0.0, 0.0, 0.0, 1e-3)
    assert abs(energy() - e0) < 1e-9 * e0


def test_two_joints_conserve_energy_without_damping():
    p = Arm2Params(b=1e-12, theta1_0=0.5, theta2_0=-0.3)
    arm = Arm2Dof(p)
    mass = p.link_mass

    def energy():
        q1, q2, w1, w2 = arm.x
        w = np.array([w1, w2])
        kinetic = 0.5 * w @ arm.mass_matrix(q2) @ w
        potential = ((p.k + (mass + p.load_mass) * G * p.link1) * (1 - math.cos(q1))
                     + (p.k + p.load_mass * G * p.link2) * (1 - math.cos(q1 + q2)))
        return kinetic + potential

    e0 = energy()
    for _ in range(3000):
        arm.step([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 1e-3)
    assert abs(energy() - e0) < 1e-7 * e0
    assert not np.allclose(arm.x[:2], [0.5, -0.3])  # it did move


def test_stribeck_friction_breaks_away_high_and_slides_at_the_coulomb_level():
    level = 1.0 + (1.5 - 1.0) * math.exp(-((0.01 / 0.05) ** 2))  # Stribeck curve at 0.01 rad/s
    assert friction_torque(1e-2, 1.0, 1.5, 0.05, 1e-3) == pytest.approx(-level * math.tanh(10.0), rel=1e-9)
    assert friction_torque(2.0, 1.0, 1.5, 0.05, 1e-3) == pytest.approx(-1.0, rel=1e-6)
    assert friction_torque(-2.0, 1.0, 1.5, 0.05, 1e-3) == pytest.approx(1.0, rel=1e-6)
    assert friction_torque(0.0, 1.0, 1.5, 0.05, 1e-3) == 0.0


def test_the_motor_limit_saturates_the_applied_torque():
    arm = Arm1Dof(ArmParams(linear=True, torque_limit=75.0))
    arm.step(200.0, 0.0, 0.0, 1e-3)
    assert arm.applied == 75.0


def test_gravity_of_the_load_in_nonlinear_mode():
    arm = Arm1Dof(ArmParams())
    p = arm.p
    held = (p.k + 8.8 * G * 0.91) * math.sin(0.5)  # the torque that holds the arm at 0.5 rad
    assert arm.accel(0.5, 0.0, held) == pytest.approx(0.0, abs=1e-12)


def test_encoder_quantisation():
    q = encoder_resolution(2**16)
    assert q == pytest.approx(9.587379924285257e-05)
    assert quantise(0.1234567, q) == pytest.approx(round(0.1234567 / q) * q)
    assert abs(quantise(0.1234567, q) - 0.1234567) <= q / 2


def test_two_joint_accelerations_solve_the_mass_matrix_equation():
    # the closed-form 2x2 solve against numpy's, on the equation of motion written out here
    p = Arm2Params(coulomb=1.0, stribeck=1.5)
    arm = Arm2Dof(p)
    a = p.link_mass * p.link1 * p.lc + p.load_mass * p.link1 * p.link2
    rng = np.random.default_rng(4)
    for q1, q2, w1, w2, t1, t2 in rng.standard_normal((50, 6)) * [1.0, 1.0, 2.0, 2.0, 20.0, 20.0]:
        g2 = (p.k + p.load_mass * G * p.link2) * math.sin(q1 + q2)
        g1 = (p.k + (p.link_mass + p.load_mass) * G * p.link1) * math.sin(q1) + g2
        coriolis = np.array([-a * math.sin(q2) * (2 * w1 * w2 + w2**2), a * math.sin(q2) * w1**2])
        friction = np.array([friction_torque(w, 1.0, 1.5, p.v_stribeck, p.v_smooth) for w in (w1, w2)])
        rhs = np.array([t1, t2]) + friction - p.b * np.array([w1, w2]) - coriolis - np.array([g1, g2])
        expected = np.linalg.solve(arm.mass_matrix(q2), rhs)
        assert np.allclose(arm.accel(q1, q2, w1, w2, t1, t2), expected, rtol=1e-12, atol=1e-12)
