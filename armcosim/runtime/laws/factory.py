"""One name per law, so a scenario (or the FMU's ``law`` parameter) swaps controllers by one word."""

from __future__ import annotations

from dataclasses import fields

from .complementary import ComplementaryLaw, ComplementaryParams
from .eso import EsoLaw, EsoParams
from .transfer import NacParams, TdaParams, TransferLaw

LAW_NAMES = ("complementary", "pd", "nac", "tda", "eso")


def _pick(cls, values: dict):
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in values.items() if k in names})


def make_law(name: str, values: dict, h: float = 1e-3):
    """Build a law from a flat dict of parameters (extra keys are ignored: the FMU holds all).

    Parameters
    ----------
    name : {'complementary', 'pd', 'nac', 'tda', 'eso'}
        The law; 'pd' is the PD-like law of Remark 4 (K2 = −K1, K3 = 0, no regulator).
    values : dict
        Parameters by name (m, b, k, md, bd, kd, K1, L, K2, K3, Af, Bf, Cf, Gv, gv, ...).
    h : float
        Sample period (s).

    Returns
    -------
    SampledLaw
        Its ``step(theta, tau, regulator_on)`` returns the torque of one sample.
    """
    if name == "complementary":
        return ComplementaryLaw(_pick(ComplementaryParams, values), h)
    if name == "pd":
        # Remark 4: K2 = −K1, K3 = 0, nominal part only
        params = _pick(ComplementaryParams, values)
        params.K2 = [-float(v) for v in params.K1]
        params.K3 = 0.0
        params.Cf = [[0.0] * len(params.Cf[0] if isinstance(params.Cf[0], list) else params.Cf)]
        return ComplementaryLaw(params, h)
    if name == "nac":
        return TransferLaw(_pick(NacParams, values), h)
    if name == "tda":
        return TransferLaw(_pick(TdaParams, values), h)
    if name == "eso":
        return EsoLaw(_pick(EsoParams, values), h)
    raise ValueError(f"law = {name!r}: allowed values are {', '.join(LAW_NAMES)}")
