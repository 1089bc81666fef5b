"""Discrete-time control laws that run at the sampling rate (numpy only).

This package is bundled into the controller FMU under a unique name, so it imports nothing but numpy
and uses relative imports only.
"""

from .complementary import ComplementaryLaw, ComplementaryParams
from .eso import EsoLaw, EsoParams
from .factory import LAW_NAMES, make_law
from .transfer import NacParams, TdaParams, TransferLaw

__all__ = [
    "LAW_NAMES",
    "ComplementaryLaw",
    "ComplementaryParams",
    "EsoLaw",
    "EsoParams",
    "NacParams",
    "TdaParams",
    "TransferLaw",
    "make_law",
]
