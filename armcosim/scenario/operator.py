"""A human-operator model, run by the master as a participant (not an FMU).

It drives the arm the way the paper's subject did: it wants the joint to follow a target motion
(a 0.5 rad, 0.5 Hz swing for Fig. 12; a lift from 0 towards −π/2 for Fig. 13) and pushes through an
arm impedance on what it perceived a reaction delay ago:

    τ(t) = sat( K_h (θ_ref(t) − θ(t − T)) + B_h (θ̇_ref(t) − θ̇(t − T)) + τ_ff(t) )

with θ̇ from a backward difference of the delayed measurement and a torque limit. τ_ff is an
optional feedforward of the target (``feedforward_inertia`` × θ̈_ref). Why a master participant:
the operator is part of the test set-up, not of the product, and keeping it in the master lets a
scenario swap it for a recorded torque (``kind = "csv"``) without another FMU.
"""

from __future__ import annotations

import math

import numpy as np

from . import schema
from .schema import Problems

TARGETS = ("sine", "lift")


TARGET_KEYS = {"sine": ("amplitude", "frequency", "ramp"), "lift": ("from", "to", "start", "duration")}
OPERATOR_KEYS = ("source", "stiffness", "damping", "delay", "torque_limit", "feedforward_inertia", "tremor_std",
                 "target")


def validate_operator(spec, fmus: dict, where: str, problems: Problems) -> None:
    """Every key of an ``operator`` table checked; problems recorded, not raised."""
    p = problems
    if not isinstance(spec, dict):
        p.add(where, f"= {schema.describe(spec)} must be a table")
        return
    schema.keys(p, spec, OPERATOR_KEYS, where)
    src = schema.string(p, spec, "source", where)
    if src and (src.count(".") != 1 or src.split(".")[0] not in fmus):
        p.add(schema.join(where, "source"), f"= {src!r} must be 'fmu.output' with fmu one of {', '.join(fmus)}")
    for key in ("stiffness", "damping", "delay", "torque_limit"):
        schema.number(p, spec, key, where, ge=0.0)
    schema.number(p, spec, "feedforward_inertia", where, 0.0)
    schema.number(p, spec, "tremor_std", where, 0.0, ge=0.0)
    target = schema.table(p, spec, "target", where, required=True)
    w = schema.join(where, "target")
    kind = schema.string(p, target, "kind", w, choices=TARGETS) if target else ""
    if kind:
        schema.keys(p, target, ("kind", *TARGET_KEYS[kind]), w)
    if kind == "sine":
        schema.number(p, target, "amplitude", w)
        schema.number(p, target, "frequency", w, gt=0.0)
        schema.number(p, target, "ramp", w, 1.0, ge=0.0)
    elif kind == "lift":
        schema.number(p, target, "from", w, 0.0)
        schema.number(p, target, "to", w)
        schema.number(p, target, "start", w, 0.0, ge=0.0)
        schema.number(p, target, "duration", w, gt=0.0)


class Operator:
    def __init__(self, spec: dict, h: float, rng: np.random.Generator):
        self.source = spec["source"]
        self.h = h
        self.K = float(spec["stiffness"])
        self.B = float(spec["damping"])
        self.limit = float(spec["torque_limit"])
        self.delay_steps = max(0, int(round(float(spec["delay"]) / h)))
        self.ff_inertia = float(spec.get("feedforward_inertia", 0.0))
        self.target = dict(spec["target"])
        self.noise = float(spec.get("tremor_std", 0.0))
        self.rng = rng
        self.history = np.zeros(self.delay_steps + 2)
        self.count = 0

    def reference(self, t: float) -> tuple[float, float, float]:
        """θ_ref, θ̇_ref, θ̈_ref at t."""
        tg = self.target
        if tg["kind"] == "sine":
            a, w = float(tg["amplitude"]), 2 * math.pi * float(tg["frequency"])
            ramp = float(tg.get("ramp", 1.0))  # amplitude grows over the first seconds: no jerk at t = 0
            s = min(t / ramp, 1.0) if ramp > 0 else 1.0
            return a * s * math.sin(w * t), a * s * w * math.cos(w * t), -a * s * w * w * math.sin(w * t)
        # lift: smooth (cosine) move from 'from' to 'to' over 'duration' after 'start'
        t0, T = float(tg.get("start", 0.0)), float(tg["duration"])
        a, b = float(tg.get("from", 0.0)), float(tg["to"])
        x = min(max((t - t0) / T, 0.0), 1.0)
        pos = a + (b - a) * 0.5 * (1 - math.cos(math.pi * x))
        vel = (b - a) * 0.5 * math.pi / T * math.sin(math.pi * x) if 0 < x < 1 else 0.0
        acc = (b - a) * 0.5 * (math.pi / T) ** 2 * math.cos(math.pi * x) if 0 < x < 1 else 0.0
        return pos, vel, acc

    def torque(self, t: float, theta: float) -> float:
        n = self.history.size
        self.history[self.count % n] = theta
        self.count += 1
        lag = min(self.delay_steps, self.count - 1)
        seen = self.history[(self.count - 1 - lag) % n]
        before = self.history[(self.count - 2 - lag) % n] if self.count - 1 - lag > 0 else seen
        seen_rate = (seen - before) / self.h
        ref, ref_rate, ref_acc = self.reference(t)
        tau = self.K * (ref - seen) + self.B * (ref_rate - seen_rate) + self.ff_inertia * ref_acc
        if self.noise > 0:
            tau += self.noise * self.rng.standard_normal()
        if self.limit > 0:
            tau = min(max(tau, -self.limit), self.limit)
        return tau
