"""Closed loops of the paper as python-control state-space systems (Fig. 5, 6, 7 and eq. 21–22).

Conventions (eq. 22): u = u1 + u2 + u3 with u1 = K1 x̂, u2 = Cf xf, u3 = K2 xd + K3 τ; the residual
is f = y − C3 x̂; the observer x̂' = A x̂ + B2 τ + B3 u + L f sees the full applied u and the
measured τ, so its error e_x = x − x̂ obeys e_x' = (A − L C3) e_x + (B0 − L D30) w0 + B1 w1 and f
does not depend on the regulator. z1 = C11 x + C12 xd + D13 u with C12 = −C11; z2 = θ̇.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .model import DesiredAdmittance, Plant, Weights


@dataclass(frozen=True)
class Gains:
    """All controller gains, shapes as in the paper (K1 1x2, L 2x1, K2 1x2, Af nf x nf, ...)."""

    K1: np.ndarray
    L: np.ndarray
    K2: np.ndarray
    K3: float
    Af: np.ndarray
    Bf: np.ndarray
    Cf: np.ndarray


def fig6_loop(plant: Plant, weights: Weights, K1: np.ndarray, L: np.ndarray) -> ct.StateSpace:
    """LQG loop of Fig. 6, w0 → z1; states [x, x̂]."""
    A, B, C3 = plant.A, plant.B, plant.C3
    B0, D30, C11, D13 = weights.b0, weights.d30, weights.c11, weights.d13
    Acl = np.block([[A, B @ K1], [L @ C3, A + B @ K1 - L @ C3]])
    Bcl = np.vstack([B0, L @ D30])
    Ccl = np.hstack([C11, D13 @ K1])
    return ct.ss(Acl, Bcl, Ccl, np.zeros((C11.shape[0], 2)))


def fi_loop(
    plant: Plant, weights: Weights, desired: DesiredAdmittance, K1: np.ndarray, K2: np.ndarray, K3: float
) -> ct.StateSpace:
    """Nominal full-information loop of Fig. 5, w2 = τ → [z1; z2 = θ̇; u; e = θd − θ]; states [x, xd]."""
    A, B = plant.A, plant.B
    C11, D13 = weights.c11, weights.d13
    K1 = np.atleast_2d(K1)
    K2 = np.atleast_2d(K2)
    Ad, Bd = desired.Ad, desired.Bd
    Acl = np.block([[A + B @ K1, B @ K2], [np.zeros((2, 2)), Ad]])
    Bcl = np.vstack([B * (1.0 + K3), Bd])
    Cz1 = np.hstack([C11 + D13 @ K1, -C11 + D13 @ K2])
    Dz1 = D13 * K3
    Cz2 = np.array([[0.0, 1.0, 0.0, 0.0]])
    Cu = np.hstack([K1, K2])
    Ce = np.array([[-1.0, 0.0, 1.0, 0.0]])
    C = np.vstack([Cz1, Cz2, Cu, Ce])
    D = np.vstack([Dz1, [[0.0]], [[K3]], [[0.0]]])
    return ct.ss(Acl, Bcl, C, D)


def fi_channels(sys: ct.StateSpace, nz1: int) -> dict[str, ct.StateSpace]:
    """Split :func:`fi_loop` into its named channels."""
    idx = {"z1w2": slice(0, nz1), "z2w2": slice(nz1, nz1 + 1), "uw2": slice(nz1 + 1, nz1 + 2),
           "ew2": slice(nz1 + 2, nz1 + 3)}
    return {k: ct.ss(sys.A, sys.B, sys.C[v], sys.D[v]) for k, v in idx.items()}


def full_loop(
    plant: Plant, weights: Weights, desired: DesiredAdmittance, g: Gains, regulator_on: bool = True
) -> ct.StateSpace:
    """Closed loop of Fig. 4 / eq. (21–22): states [x, xd, xf, e_x]; inputs [w0 (2), w1, w2];
    outputs [z1 (p), z2, u, e, f]."""
    A, B, C3 = plant.A, plant.B, plant.C3
    B0, D30, C11, D13 = weights.b0, weights.d30, weights.c11, weights.d13
    K1, L, K2 = np.atleast_2d(g.K1), np.atleast_2d(g.L).reshape(2, 1), np.atleast_2d(g.K2)
    Af, Bf, Cf = np.atleast_2d(g.Af), np.atleast_2d(g.Bf), np.atleast_2d(g.Cf)
    nf = Af.shape[0]
    if not regulator_on:
        Cf = np.zeros_like(Cf)
    Ad, Bd = desired.Ad, desired.Bd
    z = np.zeros
    Abar = np.block(
        [
            [A + B @ K1, B @ K2, B @ Cf, -B @ K1],
            [z((2, 2)), Ad, z((2, nf)), z((2, 2))],
            [z((nf, 2)), z((nf, 2)), Af, Bf @ C3],
            [z((2, 2)), z((2, 2)), z((2, nf)), A - L @ C3],
        ]
    )
    # inputs w0 (2), w1, w2
    Bbar = np.block(
        [
            [B0, B, B * (1.0 + g.K3)],
            [z((2, 2)), z((2, 1)), Bd],
            [Bf @ D30, z((nf, 1)), z((nf, 1))],
            [B0 - L @ D30, B, z((2, 1))],
        ]
    )
    Cu = np.hstack([K1, K2, Cf, -K1])
    Du = np.hstack([z((1, 2)), z((1, 1)), [[g.K3]]])
    Cz1 = np.hstack([C11, -C11, z((C11.shape[0], nf)), z((C11.shape[0], 2))]) + D13 @ Cu
    Dz1 = D13 @ Du
    Cz2 = np.hstack([[[0.0, 1.0]], z((1, 2)), z((1, nf)), z((1, 2))])
    Ce = np.hstack([[[-1.0, 0.0]], [[1.0, 0.0]], z((1, nf)), z((1, 2))])
    Cfres = np.hstack([z((1, 2)), z((1, 2)), z((1, nf)), C3])
    Dfres = np.hstack([D30, z((1, 2))])
    C = np.vstack([Cz1, Cz2, Cu, Ce, Cfres])
    D = np.vstack([Dz1, z((1, 4)), Du, z((1, 4)), Dfres])
    return ct.ss(Abar, Bbar, C, D)


def channel(sys: ct.StateSpace, outputs: slice | list[int], inputs: slice | list[int]) -> ct.StateSpace:
    """Sub-system of selected outputs and inputs (same states)."""
    return ct.ss(sys.A, sys.B[:, inputs], sys.C[outputs, :], sys.D[outputs][:, inputs])


def full_loop_channels(sys: ct.StateSpace, nz1: int) -> dict[str, ct.StateSpace]:
    """Named channels of :func:`full_loop`."""
    z1 = slice(0, nz1)
    z2, u, e, f = nz1, nz1 + 1, nz1 + 2, nz1 + 3
    return {
        "z1w0": channel(sys, z1, slice(0, 2)),
        "z1w1": channel(sys, z1, [2]),
        "z1w2": channel(sys, z1, [3]),
        "z2w2": channel(sys, [z2], [3]),
        "uw2": channel(sys, [u], [3]),
        "ew1": channel(sys, [e], [2]),
        "fw1": channel(sys, [f], [2]),
        "fw2": channel(sys, [f], [3]),
    }


def open_loop_z1w1(plant: Plant, weights: Weights) -> ct.StateSpace:
    """The plant without any controller, w1 → z1 (Fig. 11's 'open loop', 40 dB at DC)."""
    return ct.ss(plant.A, plant.B, weights.c11, np.zeros((weights.c11.shape[0], 1)))
