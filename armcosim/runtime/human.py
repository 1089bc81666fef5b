"""The human-operator model's arithmetic, shared by the master's participant
(``scenario.operator.Operator``) and the ArmOperator FMU, so that both push the same torque.

τ(t) = sat( K_h (θ_ref(t) − θ(t − T)) + B_h (θ̇_ref(t) − θ̇(t − T)) + J_ff θ̈_ref(t) [+ tremor] ),
with θ̇ a backward difference of the delayed samples. The target is a ramped sine or a cosine lift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TARGETS = ("sine", "lift")
MAX_DELAY_STEPS = 1000  # the FMU's ring buffer: a reaction delay of at most 1000 samples


@dataclass
class Target:
    """θ_ref(t): ``sine`` (amplitude, frequency, ramp) or ``lift`` (start, duration, from, to)."""

    kind: str = "sine"
    amplitude: float = 0.5
    frequency: float = 0.5
    ramp: float = 1.0
    lift_from: float = 0.0
    lift_to: float = 0.0
    lift_start: float = 0.0
    lift_duration: float = 1.0

    def at(self, t: float) -> tuple[float, float, float]:
        """θ_ref, θ̇_ref, θ̈_ref at t."""
        if self.kind == "sine":
            a, w = self.amplitude, 2 * math.pi * self.frequency
            ramp = self.ramp  # amplitude grows over the first seconds: no jerk at t = 0
            s = min(t / ramp, 1.0) if ramp > 0 else 1.0
            return a * s * math.sin(w * t), a * s * w * math.cos(w * t), -a * s * w * w * math.sin(w * t)
        t0, T, a, b = self.lift_start, self.lift_duration, self.lift_from, self.lift_to
        x = min(max((t - t0) / T, 0.0), 1.0)
        pos = a + (b - a) * 0.5 * (1 - math.cos(math.pi * x))
        vel = (b - a) * 0.5 * math.pi / T * math.sin(math.pi * x) if 0 < x < 1 else 0.0
        acc = (b - a) * 0.5 * (math.pi / T) ** 2 * math.cos(math.pi * x) if 0 < x < 1 else 0.0
        return pos, vel, acc


class HumanOperator:
    """The operator's state: the ring of what it saw, sampled every ``h``."""

    def __init__(self, stiffness: float, damping: float, delay: float, torque_limit: float,
                 feedforward_inertia: float, target: Target, h: float):
        self.K, self.B, self.limit, self.ff_inertia = stiffness, damping, torque_limit, feedforward_inertia
        self.h = h
        self.delay_steps = max(0, int(round(delay / h)))
        self.target = target
        self.history = [0.0] * (self.delay_steps + 2)
        self.count = 0

    def torque(self, t: float, theta: float, tremor: float = 0.0) -> float:
        """The torque at t, having seen θ(t) now (and pushing on what it saw a delay ago)."""
        n = len(self.history)
        self.history[self.count % n] = theta
        self.count += 1
        lag = min(self.delay_steps, self.count - 1)
        seen = self.history[(self.count - 1 - lag) % n]
        before = self.history[(self.count - 2 - lag) % n] if self.count - 1 - lag > 0 else seen
        seen_rate = (seen - before) / self.h
        ref, ref_rate, ref_acc = self.target.at(t)
        tau = self.K * (ref - seen) + self.B * (ref_rate - seen_rate) + self.ff_inertia * ref_acc
        if tremor:
            tau += tremor
        if self.limit > 0:
            tau = min(max(tau, -self.limit), self.limit)
        return tau
