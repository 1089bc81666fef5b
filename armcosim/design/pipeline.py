"""One call that synthesises every gain and analyses the result: what ``armcosim design`` runs."""

from __future__ import annotations

import math
import time

import numpy as np

from .. import __version__
from ..errors import ArmcosimError
from ..runtime import paper
from ..runtime.design_file import law_parameters
from .analysis import analyse
from .choices import FEEDFORWARD, REGULATORS
from .comparison_laws import PAPER_ESO_LW, PAPER_ESO_LX, eso_gains
from .discretize import as_json, discrete_laws
from .feedforward import design_optimal, design_pac
from .loops import Gains
from .lqg import design_lqg
from .model import DesiredAdmittance, Plant, Weights
from .regulator import paper_regulator, synthesize_regulator, youla_regulator


def _check_desired(plant: Plant, desired: DesiredAdmittance) -> list[str]:
    """md = m (or bd = b, kd = k) is allowed: eq. (13) then needs no feedforward on that term
    (k5 = 0 for md = m); the paper assumes they differ only to make the problem non-trivial."""
    notes = []
    for name, pv, dv in (("m", plant.m, desired.md), ("b", plant.b, desired.bd), ("k", plant.k, desired.kd)):
        if math.isclose(pv, dv, rel_tol=1e-12):
            notes.append(f"{name}d = {name}: that term of the admittance is left as it is")
    return notes


def design_controller(plant: Plant, weights: Weights, desired: DesiredAdmittance, lqg: str = "paper",
                      feedforward: str = "pac", regulator: str = "paper", nf: int = 3, gamma2: float = 1.2,
                      seed: int = 0, timeout: float = 120.0) -> dict:
    """Synthesise every gain of the complementary controller and prove what they achieve.

    Parameters
    ----------
    plant : Plant
        Model (4) of the joint: m, b, k (Table I by default).
    weights : Weights
        The weights of eq. (23): B0, D30, C11, D13.
    desired : DesiredAdmittance
        The desired md, bd, kd, for example ``DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2)``.
    lqg : {'paper', 'optimal'}
        K1, L as published (Table I and eq. 23 only) or the exact Riccati gains of eq. (18).
    feedforward : {'pac', 'optimal'}
        K2, K3 by the PAC condition (13) or the passivity-constrained H∞ problem (19).
    regulator : {'paper', 'synthesize', 'youla', 'none'}
        The robust regulator Af, Bf, Cf: eq. (24) as published, the reduced-order synthesis of
        eq. (20), the convex Youla design, or none.
    nf : int
        Regulator order for ``regulator='synthesize'`` (1..12).
    gamma2 : float
        The H∞ bound on T_z1w1 of eq. (20).
    seed : int
        Seed of the synthesis' random restarts.
    timeout : float
        Seconds the regulator synthesis may take before it stops with an error naming the budget.

    Returns
    -------
    dict
        JSON-ready: ``gains`` (K1, L, K2, K3, Af, Bf, Cf, each once), ``plant``, ``desired``,
        ``weights``, ``inputs``, ``analysis`` (certified H2/H∞ norms, passivity, stability),
        the discretised laws and the timings of each step.

    Raises
    ------
    ArmcosimError
        A bad input (naming it and its range) or a numerical failure (naming the design step).
    """
    plant.validate()
    weights.validate()
    desired.validate()
    if feedforward not in FEEDFORWARD:
        raise ArmcosimError(f"feedforward = {feedforward!r}: allowed values are {', '.join(FEEDFORWARD)}")
    if regulator not in REGULATORS:
        raise ArmcosimError(f"regulator = {regulator!r}: allowed values are {', '.join(REGULATORS)}")
    if not (isinstance(gamma2, (int, float)) and math.isfinite(gamma2) and gamma2 > 0):
        raise ArmcosimError(f"gamma2 = {gamma2!r}: must be a finite number > 0")
    timings = {}
    where = f"m = {plant.m:g}, b = {plant.b:g}, k = {plant.k:g}"

    def step(name: str, fn, *args, **kwargs):
        """One design step, timed; a numerical failure becomes one line naming the step."""
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        except ArmcosimError:
            raise
        except Exception as exc:  # LinAlgError, slycot's errors, ...: say which step, for which plant
            text = " ".join(str(exc).split())[:200] or "no message"
            raise ArmcosimError(f"design step '{name}' failed for {where}: {type(exc).__name__}: {text}") from None
        finally:
            timings[name] = time.perf_counter() - t

    lq = step("lqg", design_lqg, plant, weights, lqg)
    ff = step("feedforward", design_pac if feedforward == "pac" else design_optimal, plant, weights, desired, lq.K1)
    if regulator == "paper":
        if lqg != "paper":
            raise ArmcosimError("--regulator paper goes with --lqg paper (eq. 24 was designed for those K1, L)")
        reg = step("regulator", paper_regulator, plant, weights, lq.K1, lq.L)
    elif regulator == "synthesize":
        reg = step("regulator", synthesize_regulator, plant, weights, lq.K1, lq.L, nf=nf, gamma2=gamma2, seed=seed,
                   timeout=timeout)
    elif regulator == "youla":
        reg = step("regulator", youla_regulator, plant, weights, lq.K1, lq.L, gamma2=gamma2)
    else:
        reg = None
        timings["regulator"] = 0.0
    if reg is None:
        Af, Bf, Cf = -np.eye(1), np.zeros((1, 1)), np.zeros((1, 1))
    else:
        Af, Bf, Cf = reg.Af, reg.Bf, reg.Cf
    g = Gains(lq.K1, lq.L, ff.K2, ff.K3, Af, Bf, Cf)
    result = step("analysis", analyse, plant, weights, desired, g)
    infinite = [key for key in ("mu1", "gamma1", "mu2", "hinf_z1w1") if not math.isfinite(result[key])]
    if infinite or not result["stable"]:
        raise ArmcosimError(f"design for {where} is not usable: "
                            + (f"{', '.join(infinite)} infinite" if infinite else "")
                            + ("; " if infinite and not result["stable"] else "")
                            + ("" if result["stable"] else "the closed loop of eq. (22) is not internally stable")
                            + " (the plant is numerically too stiff or too light for these weights)")
    Lx, Lw = eso_gains(plant)
    out = {
        "armcosim": __version__,
        "inputs": {"lqg": lqg, "feedforward": feedforward, "regulator": regulator, "nf": nf, "gamma2": gamma2,
                   "seed": seed},
        "plant": {"m": plant.m, "b": plant.b, "k": plant.k},
        "desired": desired.as_dict(),
        "weights": {"B0": weights.b0.tolist(), "D30": weights.d30.tolist(), "C11": weights.c11.tolist(),
                    "D13": weights.d13.tolist()},
        "gains": {"K1": g.K1.tolist(), "L": g.L.tolist(), "K2": g.K2.tolist(), "K3": float(g.K3),
                  "Af": np.asarray(Af).tolist(), "Bf": np.asarray(Bf).tolist(), "Cf": np.asarray(Cf).tolist()},
        "mu1": result["mu1"], "gamma1": result["gamma1"], "mu2": result["mu2"],
        "hinf_z1w1": result["hinf_z1w1"], "passive": result["passive"], "stable": result["stable"],
        "analysis": result,
        "regulator_synthesis": None if reg is None else {"method": reg.method, "seconds": reg.seconds,
                                                         **{k: v for k, v in reg.details.items()}},
        "comparison": {"eso_Lx": Lx.tolist(), "eso_Lw": Lw, "paper_eso_Lx": PAPER_ESO_LX.tolist(),
                       "paper_eso_Lw": PAPER_ESO_LW, "nac_Gv": paper.NAC_GV, "tda_gv": paper.TDA_GV},
        "notes": _check_desired(plant, desired),
        "seconds": timings,
    }
    t = time.perf_counter()
    out["discrete"] = {name: as_json(sys) for name, sys in discrete_laws(out).items()}
    timings["discretisation"] = time.perf_counter() - t
    return out


def gains_from_json(d: dict) -> Gains:
    """The gains of a design dict as matrices (read through ``runtime.design_file``, the one reader)."""
    try:
        g = law_parameters(d)
        return Gains(np.array(g["K1"]).reshape(1, 2), np.array(g["L"]).reshape(2, 1), np.array(g["K2"]).reshape(1, 2),
                     g["K3"], np.atleast_2d(np.array(g["Af"])), np.array(g["Bf"]).reshape(-1, 1),
                     np.array(g["Cf"]).reshape(1, -1))
    except (ValueError, TypeError) as exc:
        raise ArmcosimError(str(exc) if str(exc).startswith("design file") else
                            f"design file: gains malformed ({exc})") from None
