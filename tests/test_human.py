"""The human-operator model: impedance, reaction delay, torque limit, target motions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armcosim.scenario.operator import Operator, validate_operator
from armcosim.scenario.schema import Problems

BASE = {"source": "plant.theta_meas", "stiffness": 8.0, "damping": 0.0, "delay": 0.03, "torque_limit": 20.0}


def operator(**kw):
    spec = {**BASE, "target": {"kind": "lift", "from": 0.0, "to": -1.0, "start": 0.0, "duration": 1.0}, **kw}
    return Operator(spec, 1e-3, np.random.default_rng(0))


def test_the_operator_reacts_to_what_it_saw_a_delay_ago():
    op = operator(target={"kind": "lift", "from": 0.0, "to": 0.0, "duration": 1.0})
    taus = [op.torque(k * 1e-3, 0.0 if k < 100 else 0.1) for k in range(200)]
    # the angle steps to 0.1 at k = 100; a 30 ms delay means the push answers at k = 130
    assert taus[129] == pytest.approx(0.0) and taus[130] == pytest.approx(-0.8)


def test_the_push_saturates_at_the_torque_limit():
    op = operator(stiffness=1000.0)
    assert op.torque(0.9, 0.5) == pytest.approx(-20.0)


def test_lift_reference_is_a_smooth_move_between_its_end_points():
    op = operator()
    assert op.reference(0.0)[0] == pytest.approx(0.0) and op.reference(1.0)[0] == pytest.approx(-1.0)
    assert op.reference(0.5) == pytest.approx((-0.5, -math.pi / 2, 0.0), abs=1e-12)


def test_sine_target_ramps_in():
    op = operator(target={"kind": "sine", "amplitude": 0.5, "frequency": 0.5, "ramp": 2.0})
    assert abs(op.reference(0.5)[0]) < 0.5 * 0.25 + 1e-12
    assert op.reference(3.0)[0] == pytest.approx(0.5 * math.sin(3 * math.pi))


def test_a_bad_operator_is_refused_with_the_key():
    p = Problems("f.toml")
    validate_operator({**BASE, "delay": -1, "target": {"kind": "sine"}}, {"plant": None}, "inputs[0].operator", p)
    assert "inputs[0].operator.delay: = -1 must be >= 0 and <= 1" in p.items
    assert "inputs[0].operator.target.frequency: missing (a number)" in p.items
    p = Problems("f.toml")
    validate_operator({**BASE, "target": {"kind": "jump"}}, {"plant": None}, "inputs[0].operator", p)
    assert p.items == ["inputs[0].operator.target.kind: = 'jump'; allowed: sine, lift"]
    p = Problems("f.toml")
    validate_operator({**BASE, "target": {"kind": "lift", "to": -1.0, "duration": 0.0}}, {"plant": None},
                      "inputs[0].operator", p)
    assert p.items == ["inputs[0].operator.target.duration: = 0.0 must be > 0"]
