"""Extended-state-observer controller of the comparison (eq. 30–31) as a digital controller.

The extended model [x; w1] with ẇ1 = 0 is discretised by exact ZOH and observed in predictor form;
its three error poles are placed at exp(−40π h) (the continuous design puts them all at −40π).
u = K1 x̂ + K2 xd + K3 τ − ŵ1 (u2 = −ŵ1 cancels the estimated disturbance since B1 = B3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import paper
from ..numerics import acker_observer, zoh
from .params import LawParams
from .sampled import SampledLaw


@dataclass
class EsoParams(LawParams):
    """The ESO comparison law: the complementary law's K1, K2, K3 with an extended-state observer of a triple pole."""
    K1: list = field(default_factory=lambda: list(paper.K1))
    K2: list = field(default_factory=lambda: list(paper.K2))
    K3: float = paper.K3
    observer_pole: float = paper.ESO_POLE  # rad/s, triple

    def problems(self) -> list[str]:
        """The common checks, and an observer pole that must be finite and negative."""
        out = super().problems()
        if not (math.isfinite(self.observer_pole) and self.observer_pole < 0):
            out.append(f"observer_pole = {self.observer_pole!r}: must be finite and < 0 (rad/s)")
        return out


def eso_matrices(m: float, b: float, k: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extended continuous model: states [θ, θ̇, w1]; input u + τ; output θ."""
    Ae = np.array([[0.0, 1.0, 0.0], [-k / m, -b / m, 1.0 / m], [0.0, 0.0, 0.0]])
    Be = np.array([[0.0], [1.0 / m], [0.0]])
    Ce = np.array([[1.0, 0.0, 0.0]])
    return Ae, Be, Ce


class EsoLaw(SampledLaw):
    """The ESO controller of the comparison (eq. 30–31): extended-state observer, disturbance
    compensation and feedforward; ``step`` is one sample.

    Parameters
    ----------
    params : EsoParams
        Model, desired admittance, gains and the observer's triple pole.
    h : float
        Sample period (s).

    Raises
    ------
    ValueError
        A parameter out of its range, named.
    """

    def __init__(self, params: EsoParams, h: float = 1e-3):
        problems = params.problems()
        if problems:
            raise ValueError("; ".join(problems))
        p = params
        self.params, self.h = p, h
        Ae, Be, Ce = eso_matrices(p.m, p.b, p.k)
        self.Phi, self.Gam = zoh(Ae, Be, h)
        self.Ld = acker_observer(self.Phi, Ce, np.full(3, math.exp(p.observer_pole * h)))
        Ad = np.array([[0.0, 1.0], [-p.kd / p.md, -p.bd / p.md]])
        Bd = np.array([[0.0], [1.0 / p.md]])
        self.Phid, self.Gamd = zoh(Ad, Bd, h)
        self.K1 = np.asarray(p.K1, dtype=float).reshape(2)
        self.K2 = np.asarray(p.K2, dtype=float).reshape(2)
        self.K3 = float(p.K3)
        self.limit = float(p.torque_limit)
        self.reset()

    def reset(self) -> None:
        """Back to the first sample: the observer starts where the arm is."""
        self.z = np.zeros(3)
        self.xd = np.zeros(2)
        self.values = [0.0] * len(self.outputs)
        self.started = False

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law as one discrete LTI system (no limit): states [ẑ (3), xd (2)], inputs [θ, τ], output u."""
        Cu = np.concatenate([self.K1, [-1.0], self.K2])[None, :]
        Du = np.array([[0.0, self.K3]])
        Cf = np.array([[-1.0, 0.0, 0.0, 0.0, 0.0]])  # f = θ − ẑ0
        Df = np.array([[1.0, 0.0]])
        Phi = np.zeros((5, 5))
        Gam = np.zeros((5, 2))
        Phi[:3, :] = self.Gam @ Cu + self.Ld @ Cf
        Phi[:3, :3] += self.Phi
        Gam[:3, :] = self.Gam @ (Du + np.array([[0.0, 1.0]])) + self.Ld @ Df
        Phi[3:, 3:] = self.Phid
        Gam[3:, 1] = self.Gamd[:, 0]
        return Phi, Gam, Cu, Du

    def step(self, theta: float, tau: float, regulator_on: bool = True) -> float:
        """One sample: θ and τ in, u out (the six outputs in ``values``)."""
        if not self.started:  # start where the arm is, as the complementary law does
            self.z[0] = self.xd[0] = theta
            self.started = True
        f = theta - self.z[0]
        u1 = float(self.K1 @ self.z[:2])
        u2 = -float(self.z[2]) if regulator_on else 0.0
        u3 = float(self.K2 @ self.xd) + self.K3 * tau
        u = u1 + u2 + u3
        if self.limit > 0:
            u = min(max(u, -self.limit), self.limit)
        theta_d = float(self.xd[0])
        self.z = self.Phi @ self.z + self.Gam[:, 0] * (u + tau) + self.Ld[:, 0] * f
        self.xd = self.Phid @ self.xd + self.Gamd[:, 0] * tau
        self.values = [u, u1, u2, u3, theta_d, float(f)]  # in the order of ``outputs``
        return u
