"""The ArmPlant FMU: its slave, README and reference output."""
