"""The figures a scenario's report adds beside its time response, as the paper draws them.

* Fig. 13 (``[report] workload``): θ and θd with the paper's points A and B, the human torque τh,
  the robot's torque, and the works W_h(t) and W_r(t) from A, each with its value at B beside the
  paper's 1.8376 J and 113.7887 J.
* The passivity observer (``[checks] passivity_tolerance``): the dissipated energy W(t) − E_d(t)
  with the zero line and the tolerance, the watched phases shaded.
* Step times (a log with ``/step_time``): each FMU's doStep time as a distribution against the
  sample period.
* The run's Foxglove layout (``scenario.layout``), its panels drawn from the log.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from ..display.plotting import legend_beside, save, subplots
from ..mcaplog import RunLog
from .metrics import check_setting, cumulative_work, phases, report_table, workload_setting

PAPER_WORK = {"W_h": 1.8376, "W_r": 113.7887}  # J, section V.C (Fig. 13)


def sample_at(t: np.ndarray, when: float) -> int:
    """The last sample at or before ``when`` (the one metrics.work integrates up to)."""
    return int(np.searchsorted(t, when, side="right")) - 1


def workload_figure(log: RunLog, path: Path, title: str) -> Path:
    """Fig. 13: the lift from A to B and the two works, each against the paper's."""
    from .workload import workload

    w = workload(log)
    angle, velocity = workload_setting(log, "angle"), workload_setting(log, "velocity")
    human, robot = workload_setting(log, "human"), workload_setting(log, "robot")
    t = log.time(angle.split(".")[0])
    fig, axes = subplots(4, 1, sharex=True, figsize=(9, 9))
    desired = (report_table(log).get("angles") or [["controller.theta_d", angle]])[0][0]
    axes[0].plot(log.time(desired.split(".")[0]), log.signal(desired), "k--", lw=1, label=f"θd, desired ({desired})")
    axes[0].plot(t, log.signal(angle), lw=1, label=f"θ, actual ({angle})")
    for name in ("A", "B"):
        at, level = w[f"t_{name}"], float(workload_setting(log, f"theta_{name}"))
        axes[0].plot([at], [level], "o", color="tab:red")
        axes[0].annotate(f" {name} ({at:.2f} s, {level:g} rad)", (at, level), fontsize=8, va="bottom")
    axes[0].set_ylabel("angle (rad)")
    axes[1].plot(t, log.signal(human), color="tab:green", lw=1, label=f"τh, the human's torque ({human})")
    axes[1].set_ylabel("τh (N·m)")
    axes[2].plot(t, log.signal(robot), color="tab:purple", lw=0.8, label=f"the robot's torque ({robot})")
    axes[2].set_ylabel("torque (N·m)")
    omega = log.signal(velocity)
    handles = []  # W_h on the left axis, W_r (60 times larger) on the right one: one legend for both
    for ax, key, torque, colour in ((axes[3], "W_h", human, "tab:green"), (axes[3].twinx(), "W_r", robot,
                                                                          "tab:purple")):
        cumulative = cumulative_work(t, log.signal(torque), omega, w["t_A"])
        handles += ax.plot(t, cumulative, color=colour, lw=1,
                           label=f"{key}(t) from A: {w[key]:.4g} J at B (paper {PAPER_WORK[key]} J)")
        at_b = sample_at(t, w["t_B"])
        ax.plot([t[at_b]], [cumulative[at_b]], "o", color=colour)
        ax.set_ylabel(f"{key} (J)", color=colour)
    axes[3].set_xlabel("time (s)")
    for ax in axes:
        for name in ("A", "B"):
            ax.axvline(w[f"t_{name}"], color="tab:red", lw=0.6, ls=":")
    for ax in axes[:3]:
        legend_beside(ax)
    legend_beside(axes[3], handles, x=1.13)  # clear of the twin axis's labels
    fig.suptitle(textwrap.fill(title, 90))
    return save(fig, path, axes)


def passivity_figure(log: RunLog, path: Path, title: str) -> Path | None:
    """W(t) − E_d(t), the dissipated energy, against 0 and −tolerance; None without a tolerance."""
    from .passivity import dissipation

    tolerance = check_setting(log, "passivity_tolerance")
    if tolerance is None or not math.isfinite(float(tolerance)):
        return None
    t, W, D = dissipation(log)
    fig, ax = subplots(1, 1, figsize=(9, 3.6))
    for p in phases(log):
        ax.axvspan(p["start"], p["end"], color="#f2f2f2", zorder=0)
    ax.plot(t, D, lw=0.9, label="W(t) − E_d(t): the energy the port dissipated")
    ax.axhline(0.0, color="k", lw=0.8, label="0: a passive port never goes below")
    ax.axhline(-float(tolerance), color="tab:red", ls="--", lw=0.9, label=f"−tolerance ({-float(tolerance):g} J)")
    i = int(np.argmin(D))
    ax.plot([t[i]], [D[i]], "o", color="tab:red", label=f"min {D[i]:.4g} J at t = {t[i]:.3f} s")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("energy (J)")
    legend_beside(ax)
    ax.set_title(textwrap.fill(title, 100), fontsize=9)  # a variant's title is long: wrapped, never cut
    return save(fig, path, [ax])


def step_time_figure(log: RunLog, path: Path, title: str) -> Path | None:
    """The distribution of each FMU's doStep time (and a paced run's lateness) on a log scale,
    against the sample period: the budget a 1 kHz target must keep. None without step times."""
    from .step_time import NAME

    fields = {f: v for f, v in log.topics.get(NAME, {}).items() if f != "time" and v.size and f != "step"}
    if not fields:
        return None
    period = float(np.median(np.diff(log.topics[NAME]["time"]))) if log.topics[NAME]["time"].size > 1 else 1e-3
    fig, ax = subplots(1, 1, figsize=(9, 3.6))
    low = max(min(float(np.min(v[v > 0])) for v in fields.values() if np.any(v > 0)), 1e-9)
    high = max(max(float(np.max(v)) for v in fields.values()), period) * 1.5
    bins = np.geomspace(low, high, 80)
    for name, v in fields.items():
        p50, p99 = np.quantile(v, [0.5, 0.99])
        ax.hist(np.clip(v, low, None), bins=bins, histtype="step", lw=1.1,
                label=f"{name}: p50 {p50 * 1e6:.3g} µs, p99 {p99 * 1e6:.3g} µs, max {v.max() * 1e6:.3g} µs")
    ax.axvline(period, color="tab:red", ls="--", lw=1, label=f"sample period {period * 1e3:g} ms: the budget")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per step (s)")
    ax.set_ylabel("steps")
    legend_beside(ax)
    ax.set_title(textwrap.fill(title, 70), fontsize=9)  # over axes narrowed by the legend beside them
    return save(fig, path, [ax])


def series_values(log: RunLog, series) -> tuple[np.ndarray, np.ndarray]:
    """(t, values) of a layout series (``scenario.layout.Series``): a field, or a sum/difference."""
    t = log.time(series.refs[0].split(".")[0])
    values = sum(sign * log.signal(ref) for ref, sign in zip(series.refs, series.signs, strict=True))
    return t, np.asarray(values, dtype=float)


def layout_figure(log: RunLog, path: Path, title: str) -> Path | None:
    """The panels of the run's Foxglove layout (``scenario.layout``), drawn from the log: what
    Foxglove shows of the same log, one axis per panel, the phases shaded."""
    from ..scenario.layout import panels
    from .metrics import log_scenario

    sc = log_scenario(log)
    if sc is None:
        return None
    shown = panels(sc, {topic: [f for f in fields if f != "time"] for topic, fields in log.topics.items()})
    fig, axes = subplots(len(shown), 1, sharex=True, figsize=(9, 2.0 * len(shown) + 1))
    axes = list(np.atleast_1d(axes))
    ph = phases(log)
    for ax, panel in zip(axes, shown, strict=True):
        for i, p in enumerate(ph):
            ax.axvspan(p["start"], p["end"], color="#f2f2f2" if i % 2 == 0 else "#e0ecf8", zorder=0)
        for s in panel.series:
            if s.refs == ("phase",):
                for p in ph:
                    ax.text(p["start"], 0.5, " " + p["name"], fontsize=7, va="center",
                            transform=ax.get_xaxis_transform())
                continue
            t, v = series_values(log, s)
            if panel.kind == "states":
                ax.step(t, v, where="post", lw=1, label=s.label)
            else:
                ax.plot(t, v, lw=0.8, label=s.label)
        if panel.unit == "s":
            ax.set_yscale("log")
        ax.set_ylabel(panel.unit or "state")
        ax.set_title(panel.title, fontsize=8, loc="left")
        if ax.get_legend_handles_labels()[0]:
            legend_beside(ax)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(textwrap.fill(title, 90))
    return save(fig, path, axes)
