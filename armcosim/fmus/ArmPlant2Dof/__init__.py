"""The ArmPlant2Dof FMU: its slave, README and reference output."""
