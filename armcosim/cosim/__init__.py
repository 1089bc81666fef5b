"""The co-simulation: the master's fixed-step algorithm, the FMU instances it drives (fmpy or in
process, one interface), the wiring of a run's frame, the manipulators that inject signals and
the observers that log them."""
