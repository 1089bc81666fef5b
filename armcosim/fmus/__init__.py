"""One folder per FMU, the Reference-FMUs way: its slave (``slave.py``), a README of its variables
and equations, and the reference output of a short standard run (``reference.csv``)."""

KINDS = ("python", "native")  # pythonfmu (the reference) and C
NATIVE_MODELS = ("ArmPlant", "ArmPlant2Dof")  # the models that have a native kind so far
