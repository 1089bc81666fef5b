"""A human-operator model, run by the master as a participant (not an FMU).

It drives the arm the way the paper's subject did: it wants the joint to follow a target motion
(a 0.5 rad, 0.5 Hz swing for Fig. 12; a lift from 0 towards −π/2 for Fig. 13) and pushes through an
arm impedance on what it perceived a reaction delay ago:

    τ(t) = sat( K_h (θ_ref(t) − θ(t − T)) + B_h (θ̇_ref(t) − θ̇(t − T)) + τ_ff(t) )

with θ̇ from a backward difference of the delayed measurement and a torque limit. τ_ff is an
optional feedforward of the target (``feedforward_inertia`` × θ̈_ref). Why a master participant:
the operator is part of the test set-up, not of the product, and keeping it in the master lets a
scenario swap it for a recorded torque (``kind = "csv"``). Its arithmetic is
``runtime.human``, which the ArmOperator FMU (the operator in an SSP archive) runs too.
"""

from __future__ import annotations

import numpy as np

from ..runtime.human import TARGETS, HumanOperator, Target
from . import schema
from .schema import Problems

TARGET_KEYS = {"sine": ("amplitude", "frequency", "ramp"), "lift": ("from", "to", "start", "duration")}
MAX_DELAY = 1.0  # s: a human's reaction delay is a fraction of a second (the ArmOperator FMU holds 1000 samples)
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
    for key in ("stiffness", "damping", "torque_limit"):
        schema.number(p, spec, key, where, ge=0.0)
    schema.number(p, spec, "delay", where, ge=0.0, le=MAX_DELAY)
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


def target_of(spec: dict) -> Target:
    """The target motion of an ``operator`` table, its defaults filled in."""
    tg = spec["target"]
    if tg["kind"] == "sine":
        return Target("sine", float(tg["amplitude"]), float(tg["frequency"]), float(tg.get("ramp", 1.0)))
    return Target("lift", lift_from=float(tg.get("from", 0.0)), lift_to=float(tg["to"]),
                  lift_start=float(tg.get("start", 0.0)), lift_duration=float(tg["duration"]))


def impedance_of(spec: dict) -> dict:
    """The arm impedance, delay and limit of an ``operator`` table (``HumanOperator``'s and the
    ArmOperator FMU's parameters of those names), its defaults filled in."""
    return {"stiffness": float(spec["stiffness"]), "damping": float(spec["damping"]), "delay": float(spec["delay"]),
            "torque_limit": float(spec["torque_limit"]),
            "feedforward_inertia": float(spec.get("feedforward_inertia", 0.0))}


class Operator(HumanOperator):
    """The operator of a scenario's ``operator`` table, with its tremor drawn from the run's generator."""

    def __init__(self, spec: dict, h: float, rng: np.random.Generator):
        self.source = spec["source"]
        super().__init__(**impedance_of(spec), target=target_of(spec), h=h)
        self.noise = float(spec.get("tremor_std", 0.0))
        self.rng = rng

    def reference(self, t: float) -> tuple[float, float, float]:
        """θ_ref, θ̇_ref, θ̈_ref at t."""
        return self.target.at(t)

    def torque(self, t: float, theta: float) -> float:
        return super().torque(t, theta, self.noise * self.rng.standard_normal() if self.noise > 0 else 0.0)
