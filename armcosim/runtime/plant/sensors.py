"""Deterministic sensor effects kept in the plant: encoder quantisation and torque-sensor offset.

Random sensor noise is injected by the master on the connections (seeded), so that the plant FMU
stays deterministic and reusable in other tools.
"""

from __future__ import annotations

import math


def quantise(theta: float, resolution: float) -> float:
    """Encoder reading: θ rounded to the resolution (rad per count; 0 = ideal encoder)."""
    if resolution <= 0:
        return theta
    return resolution * math.floor(theta / resolution + 0.5)


def encoder_resolution(counts_per_rev: float) -> float:
    """Joint-side resolution (rad) of an encoder with this many counts per joint revolution."""
    return 2.0 * math.pi / counts_per_rev if counts_per_rev > 0 else 0.0
