"""Time-domain passivity observer on the interaction port (τ, θ̇).

W(t) = ∫₀ᵗ τ θ̇ dt is the energy the human has put into the port. A passive port starting at rest
satisfies W(t) ≥ −V(0) = 0; the rendered admittance additionally stores at most what the desired
one would on the same motion, E_d = ½ md θ̇² + ½ kd θ², and dissipates the rest. The observer tracks
the dissipated energy D(t) = W(t) − E_d(t): D ≥ 0 for the desired admittance itself (D = ∫ bd θ̇²),
and a port that returns energy it was never given drives D below zero. ``check`` gates on
min D ≥ −tolerance over the phases it is told to watch (disturbances inject energy of their own,
so by default only the phases without an enabled disturbance are watched).
"""

from __future__ import annotations

import math

import numpy as np

from ..mcaplog import RunLog
from .metrics import check_setting, cumulative_work, log_scenario, phases
from .results import CheckResult


def _desired(log: RunLog) -> tuple[float, float]:
    """md, kd of the design the log carries, else of its [checks] (the paper's case 1 by default)."""
    for design in log.design.values():
        d = design.get("desired", {})
        if "md" in d:
            return float(d["md"]), float(d["kd"])
    return float(check_setting(log, "md")), float(check_setting(log, "kd"))


def dissipation(log: RunLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, W, D) on the log's samples."""
    torque = check_setting(log, "port_torque")
    tau = log.signal(torque)
    omega = log.signal(check_setting(log, "port_velocity"))
    theta = log.signal(check_setting(log, "port_angle"))
    t = log.time(torque.split(".")[0])
    W = cumulative_work(t, tau, omega)
    md, kd = _desired(log)
    D = W - (0.5 * md * omega**2 + 0.5 * kd * theta**2)
    return t, W, D


def passivity_check(log: RunLog, tolerance: float) -> CheckResult:
    """The passivity check of a log: the dissipated energy D = W − E_d stays at or above
    −``tolerance`` J over the watched phases (a port that returns energy it was never given fails)."""
    t, W, D = dissipation(log)
    sc = log_scenario(log)
    watch = sc.checks.get("passivity_phases") if sc else None
    ph = phases(log)
    names = [p["name"] for p in ph] if watch is None else list(watch)
    mask = np.zeros_like(t, dtype=bool)
    for p in ph:
        if p["name"] in names:
            mask |= (t >= p["start"]) & (t < p["end"])
    if not mask.any():
        return CheckResult("passivity observer", False, math.nan, -tolerance, "no samples in the watched phases")
    i = int(np.argmin(np.where(mask, D, np.inf)))
    ok = D[i] >= -tolerance
    return CheckResult("passivity observer", bool(ok), float(D[i]), -tolerance,
                       f"min dissipated energy W − E_d = {D[i]:.4g} J at t = {t[i]:.3f} s "
                       f"(limit ≥ {-tolerance:g} J); W(end) = {W[-1]:.4g} J")
