"""Exact positive-realness test for SISO admittances such as Z̄2 = θ̇/τ.

A phase reading on a frequency grid can miss a thin non-passive band, and a KYP LMI is numerically
inconclusive with gains of order 1e3. Instead: for T = n/d, Re T(jω)·|d(jω)|² is the even part of
n(s)·d(−s) at s = jω, a real polynomial p(ν) in ν = ω². T (stable) is positive real iff p(ν) ≥ 0
for all ν ≥ 0, which is decided from p's real roots — no grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .norms import freqresp, is_stable


@dataclass(frozen=True)
class PassivityResult:
    passive: bool
    stable: bool
    min_re_omega: float  # frequency (rad/s) of the most negative Re T(jω), nan if none negative
    min_re: float  # min over ω of Re T(jω) on the checked points
    reason: str


def re_polynomial(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Coefficients (highest power first) of p(ν) = Re[n(jω) d(−jω)], ν = ω²."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    # d(−s): flip sign of odd powers (coefficients are highest power first)
    deg = den.size - 1
    den_neg = den * np.array([(-1.0) ** (deg - i) for i in range(den.size)])
    q = np.polymul(num, den_neg)  # q(s), highest first
    q_asc = q[::-1]
    even = q_asc[0::2]  # coefficients of s^0, s^2, s^4, ...
    p_asc = even * np.array([(-1.0) ** i for i in range(even.size)])  # s^(2i) = (−1)^i ν^i
    return p_asc[::-1]


def _siso_tf(sys: ct.StateSpace) -> tuple[np.ndarray, np.ndarray]:
    tf = ct.ss2tf(sys)
    return np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float)


def positive_real(sys: ct.StateSpace, rtol: float = 1e-9) -> PassivityResult:
    """Decide whether a SISO system is positive real (stable and Re T(jω) ≥ 0 ∀ω)."""
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError("positive_real needs a SISO system")
    stable = is_stable(sys)
    if not stable:
        return PassivityResult(False, False, float("nan"), float("nan"), "unstable")
    A = np.asarray(sys.A, dtype=float)
    w0 = float(np.sqrt(np.prod(np.abs(np.linalg.eigvals(A))) ** (1.0 / A.shape[0]))) if A.size else 1.0
    # scale frequency s = w0·σ so the polynomial coefficients are balanced
    scaled = ct.ss(A / w0, np.asarray(sys.B) / w0, sys.C, sys.D)
    num, den = _siso_tf(scaled)
    p = re_polynomial(num, den)
    p = np.trim_zeros(p, "f")
    scale = float(np.max(np.abs(p))) if p.size else 0.0
    if scale == 0.0:
        return PassivityResult(True, True, float("nan"), 0.0, "Re T ≡ 0 (lossless)")
    p_asc = p[::-1] / scale
    # a root at ν = 0 (e.g. from the s of θ̇ = sθ) does not change the sign on ν > 0
    while p_asc.size > 1 and abs(p_asc[0]) < rtol:
        p_asc = p_asc[1:]
    roots = np.roots(p_asc[::-1]) if p_asc.size > 1 else np.array([])
    real_pos = np.sort(
        [r.real for r in roots if abs(r.imag) <= 1e-6 * max(1.0, abs(r)) and r.real > 0]
    )
    # sign of p between consecutive positive roots and beyond: test points in ν
    edges = np.concatenate([[0.0], real_pos, [real_pos[-1] * 4 + 1 if real_pos.size else 1.0]])
    tests = np.concatenate([(edges[:-1] + edges[1:]) / 2, [edges[-1]], [1e-6]])
    values = np.polyval(p_asc[::-1], tests)
    neg = values < -rtol * np.maximum(1.0, np.abs(tests) ** (p_asc.size - 1))
    omegas = np.sqrt(tests) * w0
    re = freqresp(sys, omegas)[:, 0, 0].real
    if np.any(neg):
        i = int(np.argmin(np.where(neg, re, np.inf)))
        return PassivityResult(False, True, float(omegas[i]), float(re[i]), "Re T(jω) < 0 in a band")
    return PassivityResult(True, True, float("nan"), float(min(re.min(), 0.0)), "positive real")


def phase_margin_grid(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """cos(phase) of T(jω) on a grid: ≥ 0 where passive; smooth, for use as optimiser constraints."""
    g = freqresp(sys, omega)[:, 0, 0]
    return g.real / np.maximum(np.abs(g), 1e-300)
