"""LQG part (eq. 18): K1 by LQR, L by the Kalman filter, and μ1 = ‖T_z1w0‖₂ of Fig. 6.

The H2 cost is very flat around the optimum: the paper's published K1, L differ from the exact
Riccati gains by 1–3 % yet give the same μ1 to four digits. Both are offered: ``paper`` (as
published, to reproduce the paper's downstream numbers) and ``optimal``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ..errors import ArmcosimError
from ..runtime import paper
from .loops import fig6_loop
from .model import Plant, Weights
from .norms import h2_norm

PAPER_K1 = np.array([paper.K1])
PAPER_L = np.array([paper.L]).T


@dataclass(frozen=True)
class LqgDesign:
    K1: np.ndarray  # u1 = K1 x̂ (note the sign: K1 = −K_lqr)
    L: np.ndarray
    mu1: float
    source: str


def _check_plant(plant: Plant) -> None:
    A, B, C = plant.A, plant.B, plant.C3
    if np.linalg.matrix_rank(ct.ctrb(A, B)) < 2:
        raise ArmcosimError("the plant (A, B3) is not stabilisable: check m, b, k")
    if np.linalg.matrix_rank(ct.obsv(A, C)) < 2:
        raise ArmcosimError("the plant (A, C3) is not detectable: check m, b, k")


def optimal_gains(plant: Plant, weights: Weights) -> tuple[np.ndarray, np.ndarray]:
    """Exact Riccati gains: LQR with Q = C11ᵀC11, R = D13ᵀD13, N = C11ᵀD13; Kalman with
    W = B0B0ᵀ, V = D30D30ᵀ, cross term B0D30ᵀ."""
    _check_plant(plant)
    C11, D13, B0, D30 = weights.c11, weights.d13, weights.b0, weights.d30
    try:
        K, _, _ = ct.lqr(plant.A, plant.B, C11.T @ C11, D13.T @ D13, C11.T @ D13)
        _, _, G = ct.care(plant.A.T, plant.C3.T, B0 @ B0.T, D30 @ D30.T, B0 @ D30.T)
    except (ValueError, np.linalg.LinAlgError, ct.ControlArgument) as exc:
        raise ArmcosimError(f"the LQG Riccati equations have no stabilising solution: {exc}") from None
    return -np.asarray(K), np.asarray(G).T


def design_lqg(plant: Plant, weights: Weights, gains: str = "paper") -> LqgDesign:
    """K1, L and μ1; ``gains`` is 'paper' (Table-I plant only) or 'optimal'."""
    if gains == "optimal":
        K1, L = optimal_gains(plant, weights)
    elif gains == "paper":
        if (plant.m, plant.b, plant.k) != (paper.M, paper.B, paper.K) or weights != Weights():
            raise ArmcosimError("--lqg paper holds only for Table I and eq. (23); use --lqg optimal")
        K1, L = PAPER_K1.copy(), PAPER_L.copy()
    else:
        raise ArmcosimError(f"lqg gains = {gains!r}: allowed values are 'paper' and 'optimal'")
    mu1 = h2_norm(fig6_loop(plant, weights, K1, L))
    return LqgDesign(K1, L, mu1, gains)
