"""Feedforward K2, K3: the PAC condition (13) or the passivity-constrained H∞ problem (19).

Eq. (19) is solved in epigraph form with SLSQP — minimise t subject to σ(T_z1w2(jω_i)) ≤ t and
cos∠Z̄2(jω_i) ≥ 0 on a frequency grid — and every candidate is then checked with the certified H∞
norm and the exact positive-realness test; grid points are added where the certificate finds a
larger peak, and the solve repeats. γ1 reported is therefore a true norm, never a grid artefact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ..errors import ArmcosimError
from .loops import fi_channels, fi_loop
from .model import DesiredAdmittance, Plant, Weights
from .norms import hinf_norm, sigma_max
from .passivity import phase_margin_grid, positive_real


@dataclass(frozen=True)
class FeedforwardDesign:
    K2: np.ndarray
    K3: float
    gamma1: float  # certified ‖T_z1w2‖∞ of Fig. 5
    passive: bool
    method: str


def pac_gains(plant: Plant, desired: DesiredAdmittance, K1: np.ndarray) -> tuple[np.ndarray, float]:
    """Eq. (13): k5 = (m − md)/md, k4 = b − k2 − (k5+1) bd, k3 = k − k1 − (k5+1) kd."""
    desired.validate()
    k1, k2 = float(K1[0, 0]), float(K1[0, 1])
    if not (plant.b - k2 > 0 and plant.k - k1 > 0):
        raise ArmcosimError("PAC needs b − K1[1] > 0 and k − K1[0] > 0 (eq. 13); this K1 violates it")
    k5 = (plant.m - desired.md) / desired.md
    k4 = plant.b - k2 - (k5 + 1.0) * desired.bd
    k3 = plant.k - k1 - (k5 + 1.0) * desired.kd
    return np.array([[k3, k4]]), k5


def evaluate(plant, weights, desired, K1, K2, K3) -> tuple[float, bool]:
    """Certified γ1 and exact passivity of the nominal loop for given K2, K3."""
    ch = fi_channels(fi_loop(plant, weights, desired, K1, K2, K3), weights.c11.shape[0])
    return hinf_norm(ch["z1w2"]).gamma, positive_real(ch["z2w2"]).passive


def design_pac(plant: Plant, weights: Weights, desired: DesiredAdmittance, K1: np.ndarray) -> FeedforwardDesign:
    K2, K3 = pac_gains(plant, desired, K1)
    gamma1, passive = evaluate(plant, weights, desired, K1, K2, K3)
    return FeedforwardDesign(K2, K3, gamma1, passive, "pac")


def design_optimal(
    plant: Plant, weights: Weights, desired: DesiredAdmittance, K1: np.ndarray, max_rounds: int = 6
) -> FeedforwardDesign:
    """Solve eq. (19) from the PAC point (which is feasible: Z̄2 = Z2d is passive)."""
    K2_0, K3_0 = pac_gains(plant, desired, K1)
    nz = weights.c11.shape[0]
    scale = np.array([abs(K2_0[0, 0]) + 1.0, abs(K2_0[0, 1]) + 1.0, abs(K3_0) + 1.0])
    poles = np.abs(np.concatenate([np.linalg.eigvals(plant.A + plant.B @ K1), np.linalg.eigvals(desired.Ad)]))
    grid = np.concatenate([[0.0], np.logspace(np.log10(poles.min()) - 3, np.log10(poles.max()) + 3, 160)])

    def loops(v):
        K2 = (v[:2] * scale[:2]).reshape(1, 2)
        return fi_channels(fi_loop(plant, weights, desired, K1, K2, float(v[2] * scale[2])), nz)

    gamma_pac, passive_pac = evaluate(plant, weights, desired, K1, K2_0, K3_0)
    best = (gamma_pac, K2_0, K3_0, passive_pac)  # certified γ1 and exact passivity of the best point
    x0 = np.concatenate([K2_0.ravel() / scale[:2], [K3_0 / scale[2]], [gamma_pac]])
    for _ in range(max_rounds):
        cons = [
            {"type": "ineq", "fun": lambda x, g=grid: x[3] - sigma_max(loops(x)["z1w2"], g)},
            {"type": "ineq", "fun": lambda x, g=grid[1:]: phase_margin_grid(loops(x)["z2w2"], g) + 1e-12},
            {"type": "ineq", "fun": lambda x: -np.linalg.eigvals(loops(x)["z1w2"].A).real - 1e-6},
        ]
        res = minimize(lambda x: x[3], x0, method="SLSQP", constraints=cons, options={"maxiter": 300, "ftol": 1e-12})
        x = res.x
        K2 = (x[:2] * scale[:2]).reshape(1, 2)
        K3 = float(x[2] * scale[2])
        ch = loops(x)
        h = hinf_norm(ch["z1w2"])
        passive = positive_real(ch["z2w2"]).passive
        if passive and h.gamma < best[0]:
            best = (h.gamma, K2, K3, True)
        if h.gamma <= x[3] * (1 + 1e-6) and passive:
            break
        # the grid missed a peak (or a non-passive band): add it and resolve from the best point
        grid = np.unique(np.concatenate([grid, [h.omega] if np.isfinite(h.omega) else []]))
        x0 = np.concatenate([best[1].ravel() / scale[:2], [best[2] / scale[2]], [best[0]]])
    gamma1, K2, K3, passive = best
    return FeedforwardDesign(K2, K3, gamma1, passive, "optimal")
