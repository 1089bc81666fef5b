"""Workload of Fig. 13 from the logged signals: the human's and the robot's work between the
paper's points A and B, and the load's potential-energy change — as the paper computes it and as
the physics of eq. (1) has it.

The paper: W_q = m̃2 g l2 [sin|θB| − sin|θA|]. In eq. (1) the gravity torque is m̃ g l sin θ about
θ = 0, i.e. the potential is m̃ g l (1 − cos θ), so the load's potential rises by
m̃2 g l2 (cos θA − cos θB); the link's own potential k (cos θA − cos θB) adds to it. Note that the
paper's formula with its own θA = 0.0911 and θB = −1.2293 rad gives 66.83 J, not the printed
82.9307 J.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import RunLog
from .metrics import work, workload_setting

G = 9.8


def crossing_time(t: np.ndarray, theta: np.ndarray, level: float, start: float = 0.0) -> float:
    """First time after ``start`` at which θ reaches ``level`` coming from the side it started on."""
    m = t >= start
    tt, th = t[m], theta[m]
    side = np.sign(th[0] - level) or 1.0
    idx = np.nonzero(np.sign(th - level) != side)[0]
    if idx.size == 0:
        raise ArmcosimError(f"θ never reaches {level} rad after t = {start} s: the lift did not get there")
    i = int(idx[0])
    if i == 0:
        return float(tt[0])
    # linear interpolation between the two samples around the crossing
    return float(tt[i - 1] + (level - th[i - 1]) * (tt[i] - tt[i - 1]) / (th[i] - th[i - 1]))


def workload(log: RunLog) -> dict[str, float]:
    """The works of Fig. 13 between the points A and B of the log's scenario (report.workload)."""
    def w(key):
        return workload_setting(log, key)

    theta_a, theta_b = float(w("theta_A")), float(w("theta_B"))
    angle, torque_h, torque_r, velocity = w("angle"), w("human"), w("robot"), w("velocity")
    t = log.time(angle.split(".")[0])
    theta = log.signal(angle)
    t_a = crossing_time(t, theta, theta_a)
    t_b = crossing_time(t, theta, theta_b, start=t_a)
    load_mass, load_arm = float(w("load_mass")), float(w("load_arm"))
    link_k = float(w("k"))
    mgl = load_mass * G * load_arm
    return {
        "t_A": t_a,
        "t_B": t_b,
        "W_h": work(log, torque_h, velocity, t_a, t_b),
        "W_r": work(log, torque_r, velocity, t_a, t_b),
        "W_q_paper_formula": mgl * (math.sin(abs(theta_b)) - math.sin(abs(theta_a))),
        "W_q_load_physics": mgl * (math.cos(theta_a) - math.cos(theta_b)),
        "W_q_link_physics": link_k * (math.cos(theta_a) - math.cos(theta_b)),
        "max_abs_tau": float(np.max(np.abs(log.signal(torque_h)[(t >= t_a) & (t <= t_b)]))),
    }


def workload_rows(log: RunLog) -> list[list[str]]:
    """The report's table of Fig. 13's work quantities, beside the paper's numbers."""
    w = workload(log)
    paper = {"W_h": 1.8376, "W_r": 113.7887, "W_q_paper_formula": 82.9307}
    rows = [["quantity", "simulated", "paper", "note"]]
    notes = {
        "W_h": "∫ τ θ̇ dt from A to B",
        "W_r": "∫ u θ̇ dt from A to B (applied torque)",
        "W_q_paper_formula": "m̃2 g l2 [sin|θB| − sin|θA|]; with the paper's own θA, θB this is 66.83 J",
        "W_q_load_physics": "m̃2 g l2 (cos θA − cos θB): the potential of eq. (1)",
        "W_q_link_physics": "k (cos θA − cos θB): the link's own potential",
        "max_abs_tau": "peak human torque between A and B (paper: about 1–2 N·m)",
    }
    for key in ("W_h", "W_r", "W_q_paper_formula", "W_q_load_physics", "W_q_link_physics", "max_abs_tau"):
        rows.append([key, f"{w[key]:.4g}", f"{paper[key]:g}" if key in paper else "—", notes[key]])
    rows.append(["W_h / W_r", f"{w['W_h'] / w['W_r']:.3%}", f"{1.8376 / 113.7887:.3%}", "share of the human"])
    return rows
