"""Numpy-only linear algebra for code that runs inside the FMUs (ZOH, Ackermann, realisations).

The FMU must run with numpy only (no scipy), so the zero-order-hold discretisation (a matrix
exponential) and the observer pole placement (Ackermann) are done here; tests compare both with
scipy and python-control.
"""

from __future__ import annotations

import numpy as np


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a degree-13 Padé approximant (Higham 2005)."""
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    b = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0)
    norm = np.linalg.norm(M, 1)
    s = max(0, int(np.ceil(np.log2(norm / 5.371920351148152))) if norm > 0 else 0)
    A = M / (2.0**s)
    ident = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * ident)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * ident
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of x' = Ax + Bu with u held over [t, t + h)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * h
    M[:n, n:] = B * h
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def acker_observer(Phi: np.ndarray, C: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Gain L with eig(Phi − L C) = poles (single output), by Ackermann's formula on the dual."""
    n = Phi.shape[0]
    C = np.asarray(C, dtype=float).reshape(1, n)
    obs = np.vstack([C @ np.linalg.matrix_power(Phi, i) for i in range(n)])
    coeffs = np.real(np.poly(poles))  # monic characteristic polynomial
    phi_of_Phi = sum(c * np.linalg.matrix_power(Phi, n - i) for i, c in enumerate(coeffs))
    en = np.zeros((n, 1))
    en[-1, 0] = 1.0
    return phi_of_Phi @ np.linalg.solve(obs, en)


def companion_row(num_rows: list[np.ndarray], den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observable canonical realisation of a 1 x m row of transfer functions over one denominator.

    ``num_rows[j]`` and ``den`` are coefficient arrays, highest power first, deg num ≤ deg den.
    """
    den = np.asarray(den, dtype=float)
    lead = den[0]
    den = den / lead
    n = den.size - 1
    m = len(num_rows)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    D = np.zeros((1, m))
    if n:
        A[:, 0] = -den[1:]
        A[:-1, 1:] = np.eye(n - 1)
    for j, num in enumerate(num_rows):
        num = np.atleast_1d(np.asarray(num, dtype=float)) / lead
        if num.size > n + 1:
            raise ValueError("improper transfer function: realise its polynomial part explicitly")
        num = np.concatenate([np.zeros(n + 1 - num.size), num])
        D[0, j] = num[0]
        B[:, j] = num[1:] - num[0] * den[1:]
    C = np.zeros((1, n))
    if n:
        C[0, 0] = 1.0
    return A, B, C, D
