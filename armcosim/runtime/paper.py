"""The paper's numbers, written once: Table I, the desired admittance of case 1, the published
gains (eq. 24 and section V) and the comparison laws' gains.

The FMUs' defaults, the design library and the scenarios all read them from here. Plain Python
numbers (this module is bundled into the FMUs, which carry nothing but numpy).
"""

from __future__ import annotations

import math

# Table I: one joint, m θ̈ + b θ̇ + k θ = u + τ + d (eq. 4)
M, B, K = 1.2, 7.232, 10.0
TABLE_I = {"m": M, "b": B, "k": K}

# case 1: md, bd, kd = 0.2 (m, b, k), as printed
DESIRED_RATIOS = (0.2, 0.2, 0.2)
MD, BD, KD = 0.24, 1.4464, 2.0

# the published LQG gains (u1 = K1 x̂) and the observer gain L
K1 = (-966.6743, -42.4026)
L = (39.3831, 778.6601)

# the published robust regulator of eq. (24), nf = 3
AF = ((-348.7, 47.6, 119.6), (-151.9, 12.1, 259.8), (-532.0, 32.9, 65.0))
BF = ((-4643.4,), (-3204.9,), (-6373.7,))
CF = ((394.3, 77.6, 215.1),)

# comparison laws (section V.C): NAC velocity gain, TDA bandwidth, ESO error poles and its gains
NAC_GV = 70.0
TDA_GV = 70.0
ESO_POLE = -40.0 * math.pi
ESO_LX = (370.96, 4.51e4)
ESO_LW = 2.38e6


def pac_feedforward(m: float, b: float, k: float, md: float, bd: float, kd: float,
                    k1: tuple[float, float]) -> tuple[tuple[float, float], float]:
    """Eq. (13), the PAC condition: k5 = (m − md)/md, k4 = b − k2 − (k5+1) bd, k3 = k − k1 − (k5+1) kd.
    Returns (K2, K3) = ((k3, k4), k5)."""
    k5 = (m - md) / md
    return (k - k1[0] - (k5 + 1.0) * kd, b - k1[1] - (k5 + 1.0) * bd), k5


# the case-1 feedforward, as the controller FMU's defaults
K2, K3 = pac_feedforward(M, B, K, MD, BD, KD, K1)
