"""What a log says: per-phase metrics, the checks CI gates on, the passivity observer, frequency
identification, the workload of Fig. 13, and the reports. Works from a log alone: it imports no
co-simulation."""
