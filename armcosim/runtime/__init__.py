"""Everything an FMU carries, and nothing else: the FMI slave base, the discrete control laws, the
arm and sensor models, the small numerics they share.

Only the standard library, numpy, pythonfmu and relative imports are allowed here (a test says so):
``armcosim build`` copies the modules a slave imports into its FMU under a package name of its own,
unchanged.
"""
