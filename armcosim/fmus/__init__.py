"""One folder per FMU, the Reference-FMUs way: what it is (``model.toml``, read by ``registry``), its
slave (``slave.py``), its C kind (``native/``), a README of its variables and equations, and the
reference output of a short standard run (``reference.csv``)."""

from .registry import models

KINDS = ("python", "native", "fmi3")  # pythonfmu (the reference), C (FMI 2.0), and the same C as FMI 3.0
# what a scenario runs unless it says otherwise: the native kind is self-contained (it runs in any FMI
# tool, with no Python in the host) and several times faster; the pythonfmu kind is the reference
# that the native one is tested against (equal to 1e-9 on every figure scenario)
DEFAULT_KIND = "native"
# the models with a native kind, and the sampled ones (their outputs hold over the step they were
# computed in), from their folders
NATIVE_MODELS = tuple(m.name for m in models() if m.native)
SAMPLED_MODELS = tuple(m.name for m in models() if m.sampled)
