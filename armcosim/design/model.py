"""Plant, weights and desired admittance of the paper (eq. 5, 6, 9, 10, 23; Table I), validated.

Every number a user can change lives in one of three dataclasses; their ``validate`` methods raise
:class:`ArmcosimError` naming the parameter and the allowed range, so bad input never reaches a
Riccati solver.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ArmcosimError
from ..runtime import paper


def _check_positive(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ArmcosimError(f"{name} = {value!r} is not allowed: it must be a finite number > 0")


def _as_matrix(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ArmcosimError(f"{name} must be a numeric {shape[0]}x{shape[1]} matrix") from None
    if arr.ndim == 1 and 1 in shape:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise ArmcosimError(f"{name} has shape {arr.shape}; it must be {shape[0]}x{shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise ArmcosimError(f"{name} contains NaN or Inf; all entries must be finite")
    return arr


@dataclass(frozen=True)
class Plant:
    """Linear model (4) of one joint: m θ̈ + b θ̇ + k θ = u + τ + d (Table I defaults)."""

    m: float = paper.M
    b: float = paper.B
    k: float = paper.K

    def validate(self) -> Plant:
        """The plant itself, once m, b and k are finite and positive; else an error naming the parameter."""
        for name in ("m", "b", "k"):
            _check_positive(f"plant {name}", getattr(self, name))
        return self

    @property
    def A(self) -> np.ndarray:
        """The state matrix of (4) for x = (θ, θ̇)."""
        return np.array([[0.0, 1.0], [-self.k / self.m, -self.b / self.m]])

    @property
    def B(self) -> np.ndarray:
        """B1 = B2 = B3 of eq. (6): every torque enters the same way."""
        return np.array([[0.0], [1.0 / self.m]])

    @property
    def C3(self) -> np.ndarray:
        """The encoder row of eq. (6): the angle is what is measured."""
        return np.array([[1.0, 0.0]])


@dataclass(frozen=True)
class Weights:
    """Noise and performance weights of eq. (23)."""

    B0: list = field(default_factory=lambda: [[0.0, 0.0], [0.0, 0.001]])
    D30: list = field(default_factory=lambda: [[1e-6, 0.0]])
    C11: list = field(default_factory=lambda: [[1000.0, 0.0], [0.0, 10.0], [0.0, 0.0]])
    D13: list = field(default_factory=lambda: [[0.0], [0.0], [1.0]])

    def validate(self) -> Weights:
        """The weights themselves, once shaped and finite, with the penalty on u and the sensor noise that LQR and
        Kalman filter need nonzero."""
        _ = self.b0, self.c11  # the properties check shape and finiteness
        if float((self.d13.T @ self.d13)[0, 0]) <= 0:
            raise ArmcosimError("D13 must be nonzero (D13ᵀD13 > 0): the LQR needs a penalty on u")
        if float((self.d30 @ self.d30.T)[0, 0]) <= 0:
            raise ArmcosimError("D30 must be nonzero (D30D30ᵀ > 0): the Kalman filter needs sensor noise")
        return self

    @property
    def b0(self) -> np.ndarray:
        """B0 of eq. (23), the process-noise input, as a checked 2 x 2 matrix."""
        return _as_matrix("B0", self.B0, (2, 2))

    @property
    def d30(self) -> np.ndarray:
        """D30 of eq. (23), the sensor noise, as a checked 1 x 2 matrix."""
        return _as_matrix("D30", self.D30, (1, 2))

    @property
    def c11(self) -> np.ndarray:
        """C11 of eq. (23), the state penalty, as a checked p x 2 matrix."""
        rows = len(self.C11) if isinstance(self.C11, (list, tuple, np.ndarray)) else 0
        if rows == 0:
            raise ArmcosimError("C11 must be a numeric p x 2 matrix with p >= 1")
        return _as_matrix("C11", self.C11, (rows, 2))

    @property
    def d13(self) -> np.ndarray:
        """D13 of eq. (23), the penalty on u, as a checked p x 1 matrix (p of C11)."""
        return _as_matrix("D13", self.D13, (self.c11.shape[0], 1))


@dataclass(frozen=True)
class DesiredAdmittance:
    """Z1d = 1 / (md s² + bd s + kd), eq. (8); passive iff md, bd, kd > 0."""

    md: float
    bd: float
    kd: float

    @classmethod
    def from_ratios(cls, plant: Plant, rm: float, rb: float, rk: float) -> DesiredAdmittance:
        """md, bd, kd as fractions of the plant's m, b, k (the paper's 0.2 each)."""
        return cls(rm * plant.m, rb * plant.b, rk * plant.k)

    def validate(self) -> DesiredAdmittance:
        """The admittance itself, once md, bd, kd are finite and positive: passive only then."""
        for name in ("md", "bd", "kd"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ArmcosimError(
                    f"{name} = {value!r} is not allowed: the desired admittance is passive only for "
                    "md, bd, kd > 0 (finite)"
                )
        return self

    @property
    def Ad(self) -> np.ndarray:
        """The state matrix of the desired dynamics (8)."""
        return np.array([[0.0, 1.0], [-self.kd / self.md, -self.bd / self.md]])

    @property
    def Bd(self) -> np.ndarray:
        """The input matrix of the desired dynamics (8): the human torque enters through 1/md."""
        return np.array([[0.0], [1.0 / self.md]])

    def as_dict(self) -> dict:
        """md, bd, kd by name, for the design JSON."""
        return asdict(self)
