"""NAC (eq. 26–27) and TDA (eq. 29) as digital controllers built from their transfer functions.

Both contain the improper term −G_v sθ (the velocity is not measured). It is realised explicitly
as a backward difference, −c (θ[k] − θ[k−1]) / h, exactly as an implementation without a velocity
sensor must (the paper notes the resulting noise; a filter would break passivity). The proper parts
are realised in observable canonical form and discretised by exact ZOH.

TDA: u = [(1 + G_v Z2o) G_f + G_v Z2o] τ − G_v sθ with G_v = g_v/(s Z2o) splits into
  feedback  −g_v (m s + b + k/s) θ
  feedforward  G_f τ + g_v (G_f + 1) τ / s
and the two 1/s terms share one integrator, i' = g_v (k/kd τ − k θ) + (proper remainder), so the
law has a single marginal mode that the closed loop stabilises. u1 is the feedback path without
the integrator, u3 the feedforward path without it, and u2 the shared integral term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import paper
from ..numerics import companion_row, zoh
from .params import LawParams, positive
from .sampled import SampledLaw


@dataclass
class NacParams(LawParams):
    """NAC, the natural admittance controller: a velocity-feedback gain Gv on top of the common parameters."""
    Gv: float = paper.NAC_GV

    def problems(self) -> list[str]:
        """The common checks, and Gv that must be finite and positive."""
        return super().problems() + positive(self, ("Gv",))

    def spec(self) -> dict:
        """u = Gf τ − Gv sθ, Gf = [(m−md)s² + (b−bd+Gv)s + (k−kd)] / (md s² + bd s + kd)."""
        p = self
        return {
            "ff_num": [p.m - p.md, p.b - p.bd + p.Gv, p.k - p.kd],
            "ff_den": [p.md, p.bd, p.kd],
            "fb_num": [0.0],
            "fb_den": [1.0],
            "fb_derivative": -p.Gv,
            "int_theta": 0.0,
            "int_tau": 0.0,
        }


@dataclass
class TdaParams(LawParams):
    """TDA, the time-domain passivity approach as the paper compares it: a velocity gain gv."""
    gv: float = paper.TDA_GV

    def problems(self) -> list[str]:
        """The common checks, and gv that must be finite and positive."""
        return super().problems() + positive(self, ("gv",))

    def spec(self) -> dict:
        """The law's transfer functions, u = Gf τ plus g_v (Gf + 1)/s on the error, split into paths the sampled law
        discretises."""
        p = self
        gf_num = np.array([p.m - p.md, p.b - p.bd, p.k - p.kd])
        # g_v (Gf + 1)/s = g_v k/(kd s) + g_v [(kd m − k md) s + (kd b − k bd)] / (kd D2)
        rest = (p.gv / p.kd) * np.array([0.0, p.kd * p.m - p.k * p.md, p.kd * p.b - p.k * p.bd])
        return {
            "ff_num": list(gf_num + rest),
            "ff_den": [p.md, p.bd, p.kd],
            "fb_num": [-p.gv * p.b],
            "fb_den": [1.0],
            "fb_derivative": -p.gv * p.m,
            "int_theta": -p.gv * p.k,
            "int_tau": p.gv * p.k / p.kd,
        }


class _Path:
    """A proper SISO transfer function, ZOH-discretised."""

    def __init__(self, num, den, h: float):
        A, B, C, D = companion_row([np.asarray(num, dtype=float)], np.asarray(den, dtype=float))
        self.C, self.D = C[0], float(D[0, 0])
        if A.size:
            self.Phi, self.Gam = zoh(A, B, h)
        else:
            self.Phi, self.Gam = np.zeros((0, 0)), np.zeros((0, 1))
        self.x = np.zeros(A.shape[0])

    def output(self, v: float) -> float:
        return float(self.C @ self.x) + self.D * v

    def advance(self, v: float) -> None:
        if self.x.size:
            self.x = self.Phi @ self.x + self.Gam[:, 0] * v


class TransferLaw(SampledLaw):
    """NAC (eq. 26–27) or TDA (eq. 29) as their transfer functions, with a backward difference
    for sθ; ``step`` is one sample.

    Parameters
    ----------
    params : NacParams or TdaParams
        Model, desired admittance and the velocity gain Gv (NAC) or bandwidth gv (TDA).
    h : float
        Sample period (s).

    Raises
    ------
    ValueError
        A parameter out of its range, named.
    """

    def __init__(self, params: NacParams | TdaParams, h: float = 1e-3):
        problems = params.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.params, self.h = params, h
        self.spec = params.spec()
        p = params
        self._desired = _Path([1.0], [p.md, p.bd, p.kd], h)  # θd, for the error only
        self.limit = float(p.torque_limit)
        self.reset()

    def reset(self) -> None:
        """Back to the first sample: every path's state zero, started where the arm is."""
        s, h = self.spec, self.h
        self.ff = _Path(s["ff_num"], s["ff_den"], h)
        self.fb = _Path(s["fb_num"], s["fb_den"], h)
        self._desired.x = np.zeros_like(self._desired.x)
        self.integral = 0.0
        self.theta_prev: float | None = None
        self.theta0 = 0.0
        self.values = [0.0] * len(self.outputs)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law as one discrete LTI system (no limit): states [ff path, fb path, integral, θ[k−1]],
        inputs [θ, τ], output u — the backward difference is the θ[k−1] state."""
        s, h = self.spec, self.h
        nff, nfb = self.ff.x.size, self.fb.x.size
        has_int = s["int_theta"] != 0.0 or s["int_tau"] != 0.0  # NAC has none: no idle state
        n = nff + nfb + int(has_int) + 1
        Phi = np.zeros((n, n))
        Gam = np.zeros((n, 2))
        C = np.zeros((1, n))
        D = np.zeros((1, 2))
        Phi[:nff, :nff], Gam[:nff, 1] = self.ff.Phi, self.ff.Gam[:, 0]
        Phi[nff:nff + nfb, nff:nff + nfb], Gam[nff:nff + nfb, 0] = self.fb.Phi, self.fb.Gam[:, 0]
        C[0, :nff], C[0, nff:nff + nfb] = self.ff.C, self.fb.C
        if has_int:
            i = nff + nfb
            Phi[i, i] = 1.0
            Gam[i, :] = [h * s["int_theta"], h * s["int_tau"]]
            C[0, i] = 1.0
        p = n - 1
        Gam[p, 0] = 1.0  # θ[k−1] ← θ[k]
        C[0, p] = -s["fb_derivative"] / h
        D[0, 0] = self.fb.D + s["fb_derivative"] / h
        D[0, 1] = self.ff.D
        return Phi, Gam, C, D

    def step(self, theta: float, tau: float, regulator_on: bool = True) -> float:
        """One sample: θ and τ in, u out (the six outputs in ``values``)."""
        s, h = self.spec, self.h
        if self.theta_prev is None:
            self.theta0 = theta  # θd is reported about the starting angle, as for the other laws
        prev = theta if self.theta_prev is None else self.theta_prev
        u1 = self.fb.output(theta) + s["fb_derivative"] * (theta - prev) / h
        u2 = self.integral
        u3 = self.ff.output(tau)
        u = u1 + u2 + u3
        if self.limit > 0:
            u = min(max(u, -self.limit), self.limit)
        theta_d = self._desired.output(tau) + self.theta0

        self.fb.advance(theta)
        self.ff.advance(tau)
        self._desired.advance(tau)
        self.integral += h * (s["int_theta"] * theta + s["int_tau"] * tau)
        self.theta_prev = theta
        self.values = [u, u1, u2, u3, theta_d, 0.0]  # in the order of ``outputs``
        return u
