"""H2 and certified H∞ norms of continuous-time state-space systems.

H2 comes from python-control (Lyapunov equation). H∞ does not: SLICOT AB13DD, behind
``control.linfnorm``, under-reports some of this project's loops (the feedforward loop of case 2 at
K2 = [941.99977 26.40901], K3 = 4.75 gives 4.75 where the peak is ≈ 6.55 near 30 rad/s), and an
optimiser walks straight into such holes. Here the peak is found by a frequency sweep with local
refinement and then *certified* with the Hamiltonian test of Boyd–Balakrishnan–Bruinsma: if the
Hamiltonian at γ(1 + tol) still has imaginary-axis eigenvalues, those frequencies are added and the
search repeats.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import minimize_scalar


def freqresp(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """Complex response G(jω) as an array of shape (len(omega), p, m)."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if n == 0:
        return np.broadcast_to(D.astype(complex), (omega.size, *D.shape)).copy()
    lhs = 1j * omega[:, None, None] * np.eye(n)[None] - A[None]
    x = np.linalg.solve(lhs, np.broadcast_to(B, (omega.size, *B.shape)))
    return C[None] @ x + D[None]


def sigma_max(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """Largest singular value of G(jω) at each frequency."""
    g = freqresp(sys, omega)
    if g.shape[1] == 1 or g.shape[2] == 1:
        return np.sqrt((np.abs(g) ** 2).sum(axis=(1, 2)))
    return np.linalg.svd(g, compute_uv=False)[:, 0]


def singular_values(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """All singular values of G(jω), shape (len(omega), min(p, m))."""
    return np.linalg.svd(freqresp(sys, omega), compute_uv=False)


def is_stable(sys: ct.StateSpace) -> bool:
    """Is the system's state matrix Hurwitz (an empty one: yes)?"""
    A = np.asarray(sys.A, dtype=float)
    return A.size == 0 or bool(np.all(np.linalg.eigvals(A).real < 0))


def h2_norm(sys: ct.StateSpace) -> float:
    """H2 norm (inf for an unstable system or one with a feedthrough)."""
    if not is_stable(sys) or np.any(np.asarray(sys.D) != 0):
        return float("inf")
    return float(ct.norm(sys, 2))


@dataclass(frozen=True)
class HinfResult:
    """Peak gain, its frequency (rad/s; inf for the feedthrough, 0 for DC) and the certificate."""

    gamma: float
    omega: float
    certified: bool


def _hamiltonian_crossings(A, B, C, D, gamma: float) -> np.ndarray:
    """Frequencies where σ_max(G(jω)) = γ: imaginary eigenvalues of the BBBS Hamiltonian."""
    m = B.shape[1]
    p = C.shape[0]
    R = gamma**2 * np.eye(m) - D.T @ D
    S = gamma**2 * np.eye(p) - D @ D.T
    Ri = np.linalg.inv(R)
    Si = np.linalg.inv(S)
    H = np.block(
        [
            [A + B @ Ri @ D.T @ C, gamma * B @ Ri @ B.T],
            [-gamma * C.T @ Si @ C, -(A + B @ Ri @ D.T @ C).T],
        ]
    )
    ev = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(ev))))
    on_axis = np.abs(ev.real) < 1e-8 * scale
    return np.unique(np.abs(ev[on_axis].imag))


def hinf_norm(sys: ct.StateSpace, rtol: float = 1e-7, max_rounds: int = 8) -> HinfResult:
    """Certified H∞ norm: sweep, refine the local peaks, then prove no larger peak exists."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    if not is_stable(sys):
        return HinfResult(float("inf"), float("nan"), True)
    d_gain = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if A.shape[0] == 0:
        return HinfResult(d_gain, float("inf"), True)
    poles = np.linalg.eigvals(A)
    wn = np.abs(poles)
    lo, hi = max(wn.min(), 1e-6) * 1e-3, wn.max() * 1e3
    grid = np.concatenate([[0.0], np.logspace(np.log10(lo), np.log10(hi), 600), wn, np.abs(poles.imag)])

    def neg_gain(logw: float) -> float:
        return -float(sigma_max(sys, np.array([10.0**logw]))[0])

    best_gamma, best_omega = d_gain, float("inf")
    candidates = grid
    for _ in range(max_rounds):
        candidates = np.unique(candidates[np.isfinite(candidates)])
        gains = sigma_max(sys, candidates)
        order = np.argsort(gains)[::-1]
        # refine the five best local peaks on a log axis
        for idx in order[:5]:
            w0 = candidates[idx]
            if gains[idx] > best_gamma:
                best_gamma, best_omega = float(gains[idx]), float(w0)
            if w0 <= 0:
                continue
            res = minimize_scalar(
                neg_gain,
                bounds=(np.log10(w0) - 0.05, np.log10(w0) + 0.05),
                method="bounded",
                options={"xatol": 1e-10},
            )
            if -res.fun > best_gamma:
                best_gamma, best_omega = float(-res.fun), float(10.0**res.x)
        if best_gamma == 0.0:
            # zero at every one of the 600+ sampled frequencies: a rational function of degree n that
            # vanishes at more than 2n points is identically zero (an exact cancellation, e.g. PAC)
            return HinfResult(0.0, float("nan"), True)
        crossings = _hamiltonian_crossings(A, B, C, D, best_gamma * (1.0 + rtol))
        if crossings.size == 0:
            return HinfResult(best_gamma, best_omega, True)
        # peaks above the current estimate exist between these crossings: search there
        mids = np.concatenate([crossings, np.sqrt(crossings[:-1] * crossings[1:]) if crossings.size > 1 else []])
        candidates = np.concatenate([mids, crossings * (1 + 1e-4), crossings * (1 - 1e-4)])
    return HinfResult(best_gamma, best_omega, False)
