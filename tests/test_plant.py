"""The arm models against physics: energy, friction law, limits, sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armcosim.plant_fmu.arm import Arm1Dof, Arm2Dof, Arm2Params, ArmParams, G, friction_torque
from armcosim.plant_fmu.sensors import encoder_resolution, quantise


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
