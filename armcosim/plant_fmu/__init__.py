"""Plant side: the nonlinear arm with load (eq. 1), its sensors, and the plant FMU.

``arm`` and ``sensors`` import numpy only and use relative imports: they are bundled into the plant
FMU under a unique package name.
"""
