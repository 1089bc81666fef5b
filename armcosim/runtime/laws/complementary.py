"""The paper's complementary controller (Fig. 4) as a 1 kHz digital controller.

Each sample k: read θ[k] and τ[k], compute u[k], hold it over [t_k, t_k + h). Realisation:

* observer in predictor form on the exact ZOH model of the plant (Φ, Γ):
  x̂[k+1] = Φ x̂[k] + Γ (u_applied[k] + τ[k]) + Ld f[k], f[k] = θ[k] − C3 x̂[k], with Ld placing
  eig(Φ − Ld C3) at exp(eig(A − L C3) h) — the continuous design's observer poles, mapped;
* desired model (9) and regulator (17) by exact ZOH of their continuous matrices;
* u1 = K1 x̂[k], u2 = Cf xf[k] (if enabled), u3 = K2 xd[k] + K3 τ[k].

The observer and the admittance model start at the first measured angle, at rest, so that a
controller switched on with the arm away from θ = 0 does not kick it.

Because the observer model is exact for inputs held over the step, a linear plant with no noise and
no disturbance gives f ≡ 0 and u2 ≡ 0: the complementary property survives discretisation. The
regulator state runs even while u2 is disabled: f does not depend on u2, so switching u2 on is
bumpless (u2 is exactly what it would have been had it been on all along).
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
class ComplementaryParams(LawParams):
    """Plant model, desired admittance and gains; defaults are the paper's case-1 design."""

    K1: list = field(default_factory=lambda: list(paper.K1))
    L: list = field(default_factory=lambda: list(paper.L))
    K2: list = field(default_factory=lambda: list(paper.K2))
    K3: float = paper.K3
    Af: list = field(default_factory=lambda: [list(row) for row in paper.AF])
    Bf: list = field(default_factory=lambda: [list(row) for row in paper.BF])
    Cf: list = field(default_factory=lambda: [list(row) for row in paper.CF])

    def problems(self) -> list[str]:
        """Everything wrong with these parameters, as messages that name the parameter."""
        out = super().problems()
        for name in ("K1", "L", "K2"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.size != 2 or not np.all(np.isfinite(a)):
                out.append(f"{name} must hold 2 finite numbers")
        if not math.isfinite(self.K3):
            out.append(f"K3 = {self.K3!r}: must be finite")
        af = np.atleast_2d(np.asarray(self.Af, dtype=float))
        nf = af.shape[0]
        if af.shape != (nf, nf) or np.asarray(self.Bf).size != nf or np.asarray(self.Cf).size != nf:
            out.append(f"Af must be nf x nf, Bf nf x 1, Cf 1 x nf (got Af {af.shape})")
        elif not np.all(np.isfinite(af)) or (nf and np.any(np.linalg.eigvals(af).real >= 0)):
            out.append("Af must be finite and Hurwitz (all eigenvalues in the open left half-plane)")
        return out


class ComplementaryLaw(SampledLaw):
    """The complementary controller (eq. 9) as a sampled law: observer, feedforward and robust
    regulator, discretised exactly by ZOH; ``step`` is one sample.

    Parameters
    ----------
    params : ComplementaryParams
        Model, desired admittance and gains (the paper's case 1 by default).
    h : float
        Sample period (s).

    Raises
    ------
    ValueError
        A parameter out of its range, named.
    """

    def __init__(self, params: ComplementaryParams, h: float = 1e-3):
        problems = params.problems()
        if problems:
            raise ValueError("; ".join(problems))
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"h = {h!r}: the sample time must be finite and > 0")
        p = params
        self.params, self.h = p, h
        A = np.array([[0.0, 1.0], [-p.k / p.m, -p.b / p.m]])
        B = np.array([[0.0], [1.0 / p.m]])
        C = np.array([[1.0, 0.0]])
        L = np.asarray(p.L, dtype=float).reshape(2, 1)
        self.Phi, self.Gam = zoh(A, B, h)
        self.Ld = acker_observer(self.Phi, C, np.exp(np.linalg.eigvals(A - L @ C) * h))
        Ad = np.array([[0.0, 1.0], [-p.kd / p.md, -p.bd / p.md]])
        Bd = np.array([[0.0], [1.0 / p.md]])
        self.Phid, self.Gamd = zoh(Ad, Bd, h)
        Af = np.atleast_2d(np.asarray(p.Af, dtype=float))
        nf = Af.shape[0]
        self.Phif, self.Gamf = zoh(Af, np.asarray(p.Bf, dtype=float).reshape(nf, 1), h)
        self.K1 = np.asarray(p.K1, dtype=float).reshape(2)
        self.K2 = np.asarray(p.K2, dtype=float).reshape(2)
        self.Cf = np.asarray(p.Cf, dtype=float).reshape(nf)
        self.K3 = float(p.K3)
        self.limit = float(p.torque_limit)
        # one fused update z = [x̂, xd, xf, f, τ, u]: z[:n] ← M z (M = [blockdiag(Φ, Φd, Φf) | G]),
        # outputs [u1, u2, K2 xd] = Cy z — two small products per sample instead of a dozen
        n = 4 + nf
        self.n = n
        M = np.zeros((n, n + 3))
        M[0:2, 0:2], M[2:4, 2:4], M[4:n, 4:n] = self.Phi, self.Phid, self.Phif
        M[0:2, n] = self.Ld[:, 0]  # f
        M[0:2, n + 1] = self.Gam[:, 0]  # τ
        M[0:2, n + 2] = self.Gam[:, 0]  # applied u
        M[2:4, n + 1] = self.Gamd[:, 0]
        M[4:n, n] = self.Gamf[:, 0]
        self.M = M
        # rows: u1, u2, K2 xd, and θ̂ and θd picked out, so that one product gives Python floats
        Cy = np.zeros((5, n + 3))
        Cy[0, 0:2], Cy[1, 4:n], Cy[2, 2:4] = self.K1, self.Cf, self.K2
        Cy[3, 0] = Cy[4, 2] = 1.0
        self.Cy = Cy
        self.reset()

    def reset(self) -> None:
        # two buffers for z, so that the update writes into the other one (no temporary, no copy)
        """Back to the first sample: observer, desired model and regulator at zero, started where the arm is."""
        self._z = (np.zeros(self.n + 3), np.zeros(self.n + 3))
        self._heads = (self._z[0][:self.n], self._z[1][:self.n])
        self._which = 0
        self.z = self._z[0]
        self.values = [0.0] * len(self.outputs)
        self.started = False

    @property
    def xhat(self) -> np.ndarray:
        """The observer's estimate of the plant state (view into the law's state)."""
        return self.z[0:2]

    @property
    def xd(self) -> np.ndarray:
        """The desired admittance model's state (view)."""
        return self.z[2:4]

    @property
    def xf(self) -> np.ndarray:
        """The robust regulator's state (view, nf entries)."""
        return self.z[4:self.n]

    def step(self, theta: float, tau: float, regulator_on: bool = True) -> float:
        """One sample: the torque u[k] to hold over the next step (after the limit).

        Parameters
        ----------
        theta : float
            Measured angle (rad).
        tau : float
            Measured human torque (N·m).
        regulator_on : bool
            Whether the robust regulator's u2 is added.
        """
        z, n = self.z, self.n
        if not self.started:
            # start observer and admittance model where the arm is, at rest: no kick at switch-on
            z[0] = z[2] = theta
            self.started = True
        u1, u2, u3, theta_hat, theta_d = (self.Cy @ z).tolist()
        if not regulator_on:
            u2 = 0.0
        u3 += self.K3 * tau
        f = theta - theta_hat
        u = u1 + u2 + u3
        if self.limit > 0:
            u = min(max(u, -self.limit), self.limit)
        # advance x̂, xd, xf to k + 1; the observer sees the applied u and the measured τ
        z[n] = f
        z[n + 1] = tau
        z[n + 2] = u
        other = 1 - self._which
        np.dot(self.M, z, out=self._heads[other])
        self._which, self.z = other, self._z[other]
        self.values = [u, u1, u2, u3, theta_d, f]  # in the order of ``outputs``
        return u

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law as one discrete LTI system (no limit, regulator on): states [x̂, xd, xf],
        inputs [θ, τ], output u."""
        nf = self.Cf.size
        n = 4 + nf
        Cu = np.concatenate([self.K1, self.K2, self.Cf])[None, :]
        Du = np.array([[0.0, self.K3]])
        Cfres = np.zeros((1, n))
        Cfres[0, 0] = -1.0
        Dfres = np.array([[1.0, 0.0]])
        Phi = np.zeros((n, n))
        Gam = np.zeros((n, 2))
        Phi[0:2, :] = self.Gam @ Cu + self.Ld @ Cfres
        Phi[0:2, 0:2] += self.Phi
        Gam[0:2, :] = self.Gam @ (Du + np.array([[0.0, 1.0]])) + self.Ld @ Dfres
        Phi[2:4, 2:4] = self.Phid
        Gam[2:4, 1] = self.Gamd[:, 0]
        Phi[4:, :] = self.Gamf @ Cfres
        Phi[4:, 4:] += self.Phif
        Gam[4:, :] = self.Gamf @ Dfres
        return Phi, Gam, Cu, Du
