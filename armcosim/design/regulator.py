"""Robust regulator (eq. 17, 20): ẋf = Af xf + Bf f, u2 = Cf xf, with ‖T_z1w1‖∞ < γ2 and minimal
μ2 = ‖T̃_z1w0‖₂ for the loop of Fig. 7.

Because the observer sees the full applied u, the residual f does not depend on xf, and
T_z1w = T0 + T_z1u2 · Q · T_fw is affine in Q(s) = Cf (sI − Af)⁻¹ Bf (Youla form). Three designs:

* ``paper``: the published eq. (24).
* ``youla``: Q = Σ qᵢ φᵢ over an orthonormal Laguerre basis; μ2² is a convex quadratic in q and the
  H∞ bound is a set of second-order cones on a frequency grid, solved with cvxpy; the grid is
  refined until the certified H∞ norm meets γ2 (cutting planes).
* ``synthesize``: a reduced order nf — the Youla solution is cut to nf states by balanced
  truncation and then polished by SLSQP over a stable parametrisation of an nf-th order Q,
  re-certifying H∞ after each solve.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import control as ct
import cvxpy as cp
import numpy as np
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import minimize

from ..errors import ArmcosimError
from ..runtime import paper
from .model import Plant, Weights
from .norms import freqresp, hinf_norm, sigma_max

PAPER_AF = np.array(paper.AF)
PAPER_BF = np.array(paper.BF)
PAPER_CF = np.array(paper.CF)


@dataclass(frozen=True)
class RegulatorDesign:
    Af: np.ndarray
    Bf: np.ndarray
    Cf: np.ndarray
    mu2: float
    hinf_z1w1: float
    method: str
    seconds: float
    details: dict


def fig7_loop(plant: Plant, weights: Weights, K1, L, Af, Bf, Cf) -> ct.StateSpace:
    """Loop of Fig. 7 (w2 = 0): states [x, e_x, xf]; inputs [w0 (2), w1]; output z1."""
    A, B, C3 = plant.A, plant.B, plant.C3
    B0, D30, C11, D13 = weights.b0, weights.d30, weights.c11, weights.d13
    K1, L = np.atleast_2d(K1), np.atleast_2d(L).reshape(2, 1)
    Af, Bf, Cf = np.atleast_2d(Af), np.atleast_2d(Bf), np.atleast_2d(Cf)
    nf = Af.shape[0]
    z = np.zeros
    Acl = np.block(
        [
            [A + B @ K1, -B @ K1, B @ Cf],
            [z((2, 2)), A - L @ C3, z((2, nf))],
            [z((nf, 2)), Bf @ C3, Af],
        ]
    )
    Bcl = np.block([[B0, B], [B0 - L @ D30, B], [Bf @ D30, z((nf, 1))]])
    Ccl = np.hstack([C11 + D13 @ K1, -D13 @ K1, D13 @ Cf])
    return ct.ss(Acl, Bcl, Ccl, np.zeros((C11.shape[0], 3)))


def _h2(A, B, C) -> float:
    if np.any(np.linalg.eigvals(A).real >= 0):
        return float("inf")
    P = solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.sqrt(max(np.trace(C @ P @ C.T), 0.0)))


def _mu2(loop: ct.StateSpace) -> float:
    """‖T̃_z1w0‖₂ of a :func:`fig7_loop` (inputs 0, 1 are w0)."""
    return _h2(loop.A, loop.B[:, :2], loop.C)


def _w1_channel(loop: ct.StateSpace) -> ct.StateSpace:
    """The w1 → z1 channel of a :func:`fig7_loop` (input 2)."""
    return ct.ss(loop.A, loop.B[:, 2:], loop.C, 0)


def _loop_norms(loop: ct.StateSpace):
    """(μ2, certified H∞ result of T_z1w1) of a :func:`fig7_loop`."""
    return _mu2(loop), hinf_norm(_w1_channel(loop))


def evaluate(plant, weights, K1, L, Af, Bf, Cf) -> tuple[float, float]:
    """(μ2, certified ‖T_z1w1‖∞) of Fig. 7 for a given regulator."""
    mu2, h = _loop_norms(fig7_loop(plant, weights, K1, L, Af, Bf, Cf))
    return mu2, h.gamma


def paper_regulator(plant, weights, K1, L) -> RegulatorDesign:
    t = time.perf_counter()
    mu2, hinf = evaluate(plant, weights, K1, L, PAPER_AF, PAPER_BF, PAPER_CF)
    return RegulatorDesign(PAPER_AF, PAPER_BF, PAPER_CF, mu2, hinf, "paper", time.perf_counter() - t, {})


def laguerre(n: int, a: float) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal Laguerre chain: output i is √(2a)(s−a)^i/(s+a)^(i+1) · f."""
    A = -a * np.eye(n) - 2 * a * np.tril(np.ones((n, n)), -1)
    B = np.sqrt(2 * a) * np.ones((n, 1))
    return A, B


def _basis_system(plant, weights, K1, L, Al, Bl) -> tuple[ct.StateSpace, int]:
    """Inputs [w0, w1]; outputs [T0 (p); G_1 (p); ...; G_n (p)] where T_z1w = T0 + Σ qᵢ Gᵢ."""
    A, B, C3 = plant.A, plant.B, plant.C3
    B0, D30, C11, D13 = weights.b0, weights.d30, weights.c11, weights.d13
    p, n = C11.shape[0], Al.shape[0]
    z = np.zeros
    Ak = A + B @ K1
    Ae = A - L @ C3
    # states: x (2), e_x (2)  [nominal];  e2 (2) copy of e_x for f;  v (2) = T_z1u2 states;
    # Laguerre bank on each of the p components of v-output: p*n
    # f = C3 e + D30 w0 ; v' = Ak v + B f ; y_v = (C11 + D13 K1) v + D13 f (p-vector)
    Cv, Dv = C11 + D13 @ K1, D13
    Abank, Bbank = np.kron(np.eye(p), Al), np.kron(np.eye(p), Bl)
    nb = p * n
    Abig = np.block(
        [
            [Ak, -B @ K1, z((2, 2)), z((2, 2)), z((2, nb))],
            [z((2, 2)), Ae, z((2, 2)), z((2, 2)), z((2, nb))],
            [z((2, 2)), z((2, 2)), Ae, z((2, 2)), z((2, nb))],
            [z((2, 2)), z((2, 2)), B @ C3, Ak, z((2, nb))],
            [z((nb, 2)), z((nb, 2)), Bbank @ Dv @ C3, Bbank @ Cv, Abank],
        ]
    )
    Bw = np.hstack([B0, B])
    Bew = np.hstack([B0 - L @ D30, B])
    Bfw = np.hstack([D30, z((1, 1))])  # f feedthrough from w
    Bbig = np.vstack([Bw, Bew, Bew, B @ Bfw, Bbank @ Dv @ Bfw])
    # outputs: T0 then G_i: component c of G_i is Laguerre state (c, i)
    C0 = np.hstack([Cv, -D13 @ K1, z((p, 4)), z((p, nb))])
    rows = [C0]
    for i in range(n):
        sel = z((p, nb))
        for c in range(p):
            sel[c, c * n + i] = 1.0
        rows.append(np.hstack([z((p, 8)), sel]))
    return ct.ss(Abig, Bbig, np.vstack(rows), np.zeros((p * (n + 1), 3))), p


def _youla_problem(plant, weights, K1, L, n, a):
    """The basis system, the Laguerre chain, and μ2² = c0 + 2 bᵀq + ‖R q‖² as (c0, b, R)."""
    Al, Bl = laguerre(n, a)
    S, p = _basis_system(plant, weights, K1, L, Al, Bl)
    P = solve_continuous_lyapunov(S.A, -S.B[:, :2] @ S.B[:, :2].T)
    G = S.C @ P @ S.C.T
    blocks = np.array([[np.trace(G[i * p:(i + 1) * p, j * p:(j + 1) * p]) for j in range(n + 1)] for i in range(n + 1)])
    c0, b, M = blocks[0, 0], blocks[0, 1:], blocks[1:, 1:]
    w, V = np.linalg.eigh((M + M.T) / 2)
    R = (V * np.sqrt(np.clip(w, 0, None))).T  # qᵀMq = ‖R q‖²
    return S, p, Al, Bl, (c0, b, R)


def _solve_youla(S, p, n, quad, grid, gamma2, minimise_gamma=False):
    """min μ2² s.t. σ(T_z1w1(jω_i)) ≤ γ2 on the grid (or min γ): second-order cones in q."""
    c0, b, R = quad
    F = freqresp(ct.ss(S.A, S.B[:, 2:], S.C, S.D[:, 2:]), grid)[:, :, 0]  # (K, p(n+1))
    T0 = F[:, :p]
    Gk = F[:, p:].reshape(len(grid), n, p).transpose(0, 2, 1)  # (K, p, n)
    q = cp.Variable(n)
    t = cp.Variable() if minimise_gamma else gamma2
    Gstack = np.concatenate([np.real(Gk), np.imag(Gk)], axis=1)  # (K, 2p, n)
    Tstack = np.concatenate([np.real(T0), np.imag(T0)], axis=1)  # (K, 2p)
    K = len(grid)
    expr = cp.reshape(Gstack.reshape(K * 2 * p, n) @ q, (K, 2 * p), order="C") + Tstack
    cons = [cp.norm(expr, 2, axis=1) <= t]
    obj = cp.Minimize(t) if minimise_gamma else cp.Minimize(cp.sum_squares(R @ q) + 2 * b @ q + c0)
    prob = cp.Problem(obj, cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None
    if q.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return None
    return np.asarray(q.value)


def _grid(plant, K1, L):
    poles = np.abs(np.concatenate([np.linalg.eigvals(plant.A + plant.B @ K1),
                                   np.linalg.eigvals(plant.A - L @ plant.C3)]))
    return np.concatenate([[0.0], np.logspace(np.log10(poles.min()) - 2, np.log10(poles.max()) + 2.5, 300)])


def smallest_gamma2(plant, weights, K1, L, n: int = 12, a: float = 100.0) -> float:
    """An achievable ‖T_z1w1‖∞ close to the smallest one: the certified norm of the Q (n Laguerre
    terms) that minimises the peak on the grid."""
    grid = _grid(plant, K1, L)
    S, p, Al, Bl, quad = _youla_problem(plant, weights, K1, L, n, a)
    q = _solve_youla(S, p, n, quad, grid, None, minimise_gamma=True)
    if q is None:
        return float("nan")
    return evaluate(plant, weights, K1, L, Al, Bl, q.reshape(1, -1))[1]


def youla_regulator(
    plant, weights, K1, L, gamma2: float = 1.2, n: int = 12, a: float = 100.0, margin: float = 1e-3,
    max_rounds: int = 10,
) -> RegulatorDesign:
    """Convex mixed H2/H∞ design over Q = Σ qᵢ φᵢ (Laguerre, pole a, n terms)."""
    t0 = time.perf_counter()
    grid = _grid(plant, K1, L)
    S, p, Al, Bl, quad = _youla_problem(plant, weights, K1, L, n, a)
    target = gamma2 * (1 - margin)
    for _ in range(max_rounds):
        q = _solve_youla(S, p, n, quad, grid, target)
        if q is None:
            best = smallest_gamma2(plant, weights, K1, L, n, a)
            raise ArmcosimError(
                f"gamma2 = {gamma2} is infeasible: the smallest achievable ‖T_z1w1‖∞ is about {best:.4f} "
                f"(Youla, {n} Laguerre terms); choose gamma2 above it"
            )
        Cf = q.reshape(1, -1)
        mu2, h = _loop_norms(fig7_loop(plant, weights, K1, L, Al, Bl, Cf))
        if h.gamma < gamma2:
            return RegulatorDesign(Al, Bl, Cf, mu2, h.gamma, "youla", time.perf_counter() - t0,
                                   {"laguerre_pole": a, "terms": n, "grid_points": int(grid.size)})
        grid = np.unique(np.concatenate([grid, [h.omega], h.omega * np.array([0.98, 1.02])]))
    raise ArmcosimError(f"the Youla design did not certify ‖T_z1w1‖∞ < gamma2 = {gamma2} in {max_rounds} rounds")


def _params_to_ss(theta: np.ndarray, nf: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stable nf-th order strictly proper Q: den = Π (s² + e^a s + e^b) [· (s + e^c)], num free."""
    den = np.array([1.0])
    k = 0
    for _ in range(nf // 2):
        den = np.polymul(den, [1.0, np.exp(np.clip(theta[k], -20, 20)), np.exp(np.clip(theta[k + 1], -20, 40))])
        k += 2
    if nf % 2:
        den = np.polymul(den, [1.0, np.exp(np.clip(theta[k], -20, 20))])
        k += 1
    num = theta[k:k + nf]
    # controllable canonical form
    Af = np.zeros((nf, nf))
    Af[0, :] = -den[1:]
    Af[1:, :-1] = np.eye(nf - 1)
    Bf = np.zeros((nf, 1))
    Bf[0, 0] = 1.0
    Cf = num.reshape(1, nf)
    return Af, Bf, Cf


def _ss_to_params(Af, Bf, Cf, nf: int) -> np.ndarray:
    """Inverse of :func:`_params_to_ss` for a stable Q: pair the poles into quadratics."""
    tf = ct.ss2tf(ct.ss(Af, Bf, Cf, 0))
    num = np.asarray(tf.num[0][0], dtype=float)
    den = np.asarray(tf.den[0][0], dtype=float)
    num = num / den[0]
    num = np.concatenate([np.zeros(nf - num.size), num])
    poles = np.roots(den)
    poles = poles[np.argsort(-np.abs(poles.imag))]
    theta = []
    reals = [p for p in poles if abs(p.imag) < 1e-9]
    cplx = [p for p in poles if p.imag > 1e-9]
    pairs = [(p, np.conj(p)) for p in cplx]
    reals = sorted(reals, key=lambda r: r.real)
    while len(pairs) < nf // 2 and len(reals) >= 2:
        pairs.append((reals.pop(0), reals.pop(0)))
    for p1, p2 in pairs:
        s, pr = -(p1 + p2).real, (p1 * p2).real
        theta += [np.log(max(s, 1e-3)), np.log(max(pr, 1e-3))]
    if nf % 2:
        theta.append(np.log(max(-reals[0].real, 1e-3)))
    return np.concatenate([theta, num])


class _OutOfTime(Exception):
    """Raised inside the optimiser's cost function when the synthesis' time budget is spent."""


def synthesize_regulator(
    plant, weights, K1, L, nf: int = 3, gamma2: float = 1.2, seed: int = 0, max_rounds: int = 8,
    starts: int = 4, timeout: float = 120.0,
) -> RegulatorDesign:
    """Reduced-order nf regulator: Youla → balanced truncation → SLSQP polish with H∞ cutting planes.

    ``timeout`` (s) bounds the whole search: the optimiser's cost function checks the clock, so a
    hard order stops with one line instead of running for many minutes."""
    if not (isinstance(nf, int) and 1 <= nf <= 12):
        raise ArmcosimError(f"nf = {nf!r} is not allowed: the regulator order must be an integer 1..12")
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise ArmcosimError(f"timeout = {timeout!r}: must be a number of seconds > 0")
    t0 = time.perf_counter()
    deadline = t0 + timeout
    rng = np.random.default_rng(seed)
    youla = youla_regulator(plant, weights, K1, L, gamma2)
    qsys = ct.ss(youla.Af, youla.Bf, youla.Cf, 0)
    red = ct.balred(qsys, nf, method="truncate")
    theta0 = _ss_to_params(red.A, red.B, red.C, nf)
    grid = _grid(plant, K1, L)
    target = gamma2 * (1 - 2e-4)

    # optimise x = theta / scale so that log-poles and numerator coefficients are of order one
    scale = np.where(np.arange(theta0.size) < nf, 1.0, np.maximum(np.abs(theta0), 1.0))
    theta0 = theta0 / scale

    def loop(x):
        return fig7_loop(plant, weights, K1, L, *_params_to_ss(x * scale, nf))

    def cost(x):
        if time.perf_counter() > deadline:
            raise _OutOfTime
        h2 = _mu2(loop(x))
        return h2**2 if np.isfinite(h2) else 1e6

    best = None
    starts_tried = 0
    for start in range(starts):
        theta = theta0 if start == 0 else theta0 * (1 + 0.1 * rng.standard_normal(theta0.size))
        starts_tried += 1
        g = grid.copy()
        for _ in range(max_rounds):
            cons = [
                {"type": "ineq", "fun": lambda th, g=g: target - sigma_max(_w1_channel(loop(th)), g)},
                {"type": "ineq", "fun": lambda th: -np.linalg.eigvals(loop(th).A).real - 1e-3},
            ]
            with warnings.catch_warnings():  # trial points near instability warn; they are rejected anyway
                warnings.simplefilter("ignore", RuntimeWarning)
                try:
                    res = minimize(cost, theta, method="SLSQP", constraints=cons,
                                   options={"maxiter": 200, "ftol": 1e-10})
                except _OutOfTime:
                    raise ArmcosimError(
                        f"regulator synthesis of order {nf} stopped at its time budget ({timeout:g} s, --timeout) "
                        f"after {starts_tried} start(s); raise --timeout, or try a lower --nf or --regulator youla"
                    ) from None
            theta = res.x
            Af, Bf, Cf = _params_to_ss(theta * scale, nf)
            mu2, peak = _loop_norms(loop(theta))
            if peak.gamma < gamma2 and np.all(np.linalg.eigvals(Af).real < 0):
                if best is None or mu2 < best[0]:
                    best = (mu2, peak.gamma, Af, Bf, Cf)
                break
            g = np.unique(np.concatenate([g, [peak.omega], peak.omega * np.array([0.97, 1.03])]))
        if best is not None and best[0] <= 0.2:
            break
    if best is None:
        raise ArmcosimError(
            f"no stable order-{nf} regulator with ‖T_z1w1‖∞ < gamma2 = {gamma2} was found "
            f"({starts_tried} starts); raise gamma2 or nf"
        )
    mu2, hinf, Af, Bf, Cf = best
    bal = ct.balred(ct.ss(Af, Bf, Cf, 0), nf, method="truncate")  # balanced realisation, same Q
    mu2_b, hinf_b = evaluate(plant, weights, K1, L, bal.A, bal.B, bal.C)
    return RegulatorDesign(
        np.asarray(bal.A), np.asarray(bal.B), np.asarray(bal.C), mu2_b, hinf_b, "synthesize",
        time.perf_counter() - t0,
        {"nf": nf, "seed": seed, "starts": starts_tried, "youla_mu2": youla.mu2, "youla_terms": youla.details["terms"]},
    )
