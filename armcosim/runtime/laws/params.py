"""What every law is told: the plant model, the desired admittance and a torque limit (Table I and
case 1 by default), with the checks that name a bad parameter and its range."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import paper


def positive(params, names) -> list[str]:
    """A problem for each of ``names`` that is not a finite positive number."""
    out = []
    for name in names:
        v = getattr(params, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            out.append(f"{name} = {v!r}: must be finite and > 0")
    return out


@dataclass
class LawParams:
    """What every law is told: the plant (m, b, k), the desired admittance (md, bd, kd) and the torque limit."""
    m: float = paper.M
    b: float = paper.B
    k: float = paper.K
    md: float = paper.MD
    bd: float = paper.BD
    kd: float = paper.KD
    torque_limit: float = 0.0  # N·m at the joint; 0: no limit

    def problems(self) -> list[str]:
        """Every parameter out of its range, each naming the parameter and the range."""
        out = positive(self, ("m", "b", "k", "md", "bd", "kd"))
        if not (isinstance(self.torque_limit, (int, float)) and math.isfinite(self.torque_limit)
                and self.torque_limit >= 0):
            out.append(f"torque_limit = {self.torque_limit!r}: must be finite and >= 0")
        return out
