"""The one exception type users see (the CLI turns it into a one-line message and exit code 2), and
how a bad value is spelt in its messages."""


class ArmcosimError(ValueError):
    """Bad input or an infeasible request, with a message that names the parameter and its range."""


def describe(value) -> str:
    """A value as the user wrote it (TOML spelling for booleans), short: for error messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
