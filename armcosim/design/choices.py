"""The design options by name, in a module of their own so that the scenario loader can check a
``design`` table without importing the synthesis (python-control, scipy, cvxpy)."""

LQG = ("paper", "optimal")
FEEDFORWARD = ("pac", "optimal")
REGULATORS = ("paper", "synthesize", "youla", "none")
NF_RANGE = (1, 12)  # regulator orders the controller FMU holds (its Af is at most 12 x 12)
