"""The one exception type users see: the CLI turns it into a one-line message and exit code 2."""


class ArmcosimError(ValueError):
    """Bad input or an infeasible request, with a message that names the parameter and its range."""
