"""Continuous designs of the comparison controllers (section V.C) and their closed loops.

NAC (eq. 26–27), TDA (eq. 29), ESO (eq. 30–31, error poles all at −40π) and the PD-like law of
Remark 4. The discrete laws that run in the FMU are in ``laws``; these are the references they are
tested against.
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..runtime import paper
from ..runtime.laws.eso import eso_matrices
from .model import DesiredAdmittance, Plant

PAPER_ESO_LX = np.array(paper.ESO_LX)
PAPER_ESO_LW = paper.ESO_LW


def eso_gains(plant: Plant, pole: float = paper.ESO_POLE) -> tuple[np.ndarray, float]:
    """Lx (2) and Lw with all three error poles of eq. (30) at ``pole`` (Ackermann on the dual)."""
    Ae, _, Ce = eso_matrices(plant.m, plant.b, plant.k)
    Le = np.asarray(ct.acker(Ae.T, Ce.T, [pole] * 3)).ravel()
    return Le[:2].copy(), float(Le[2])


def nac_tf(plant: Plant, desired: DesiredAdmittance, Gv: float = paper.NAC_GV) -> tuple[ct.TransferFunction, float]:
    """(G_f, G_v) of eq. (27): u = G_f τ − G_v s θ."""
    m, b, k = plant.m, plant.b, plant.k
    md, bd, kd = desired.md, desired.bd, desired.kd
    Gf = ct.tf([m - md, b - bd + Gv, k - kd], [md, bd, kd])
    return Gf, Gv


def tda_tf(plant: Plant, desired: DesiredAdmittance, gv: float = paper.TDA_GV) -> tuple[ct.TransferFunction, ...]:
    """(feedforward F(s), velocity gain G_v(s)) of eq. (29): u = F τ − G_v s θ."""
    s = ct.tf("s")
    Z2o = s / (plant.m * s**2 + plant.b * s + plant.k)
    Z2d = s / (desired.md * s**2 + desired.bd * s + desired.kd)
    Gf = ct.minreal(Z2d / Z2o - 1, verbose=False)
    Gv = ct.minreal(gv / (s * Z2o), verbose=False)
    F = ct.minreal((1 + gv / s) * Gf + gv / s, verbose=False)
    return F, Gv


def closed_loop_admittance_transfer(plant: Plant, F, Gv_s) -> ct.TransferFunction:
    """Z̄2 = θ̇/τ of m θ̈ + b θ̇ + k θ = F τ − Gv_s θ + τ (Gv_s includes the s), for any law u = Fτ − Gv_s θ."""
    s = ct.tf("s")
    P = 1 / (plant.m * s**2 + plant.b * s + plant.k)
    return ct.minreal(s * P * (1 + F) / (1 + P * Gv_s), verbose=False)
