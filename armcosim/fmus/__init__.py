"""One folder per FMU, the Reference-FMUs way: its slave (``slave.py``), a README of its variables
and equations, and the reference output of a short standard run (``reference.csv``)."""

KINDS = ("python", "native")  # pythonfmu (the reference) and C
NATIVE_MODELS = ("ArmController", "ArmPlant", "ArmPlant2Dof")  # the models with a native kind
