"""Every law as the discrete-time state-space system that runs at the sample rate.

The matrices come from the very objects the FMU steps (``laws``), so what is analysed here is what
runs there. Improper parts are explicit states: the backward difference of NAC and TDA is the state
θ[k−1] (u gets c/h·(θ[k] − θ[k−1])), and TDA's shared 1/s is one integrator state.
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..runtime.design_file import law_parameters
from ..runtime.laws import LAW_NAMES, make_law
from ..runtime.numerics import zoh
from .model import Plant


def discrete_law(name: str, values: dict, h: float = 1e-3) -> ct.StateSpace:
    """Inputs [θ, τ], output u, sample time h (no torque limit)."""
    A, B, C, D = make_law(name, values, h).matrices()
    return ct.ss(A, B, C, D, h)


def discrete_laws(design: dict, h: float = 1e-3) -> dict[str, ct.StateSpace]:
    """Every law of the design, discretised at h as one LTI system each (for the stability and passivity analysis)."""
    values = law_parameters(design)
    return {name: discrete_law(name, values, h) for name in LAW_NAMES}


def closed_loop_admittance(law: ct.StateSpace, plant: Plant) -> ct.StateSpace:
    """Discrete τ → θ̇ of the law on the ZOH-discretised model (4) (τ held over the step)."""
    h = law.dt
    Phi_p, Gam_p = zoh(plant.A, plant.B, h)
    Ac, Bc, Cc, Dc = (np.asarray(x) for x in (law.A, law.B, law.C, law.D))
    n = Ac.shape[0]
    c3 = np.array([[1.0, 0.0]])
    A = np.zeros((2 + n, 2 + n))
    A[:2, :2] = Phi_p + Gam_p @ Dc[:, :1] @ c3
    A[:2, 2:] = Gam_p @ Cc
    A[2:, :2] = Bc[:, :1] @ c3
    A[2:, 2:] = Ac
    B = np.vstack([Gam_p * (1 + Dc[0, 1]), Bc[:, 1:2]])
    return ct.ss(A, B, np.hstack([[[0.0, 1.0]], np.zeros((1, n))]), 0, h)


def as_json(sys: ct.StateSpace) -> dict:
    """A discrete law as JSON: its matrices, sample time, inputs and output."""
    return {"A": np.asarray(sys.A).tolist(), "B": np.asarray(sys.B).tolist(), "C": np.asarray(sys.C).tolist(),
            "D": np.asarray(sys.D).tolist(), "dt": sys.dt, "inputs": ["theta_meas", "tau_meas"], "outputs": ["u"]}
