"""One folder per FMU, the Reference-FMUs way: its slave (``slave.py``), a README of its variables
and equations, and the reference output of a short standard run (``reference.csv``)."""
