"""armcosim: FMI co-simulation components for complementary admittance control of a strength-augmenting arm."""

__version__ = "0.1.0"
