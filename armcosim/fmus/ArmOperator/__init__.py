"""The ArmOperator FMU: the human-operator model (see README.md)."""
