"""Orchestration: scenarios, the fmpy master, injected signals, MCAP logs, checks, reports, campaigns."""
