"""The ArmController FMU: its slave, README and reference output."""
