"""The ArmSignal FMU: a scenario's injected signal, connection noise or event switch (see README.md)."""
