"""A campaign's results as a picture: per phase, the max |e| of every run against its sweep point
(every seed one dot, the spread of a point at a glance), runs that failed or failed their checks
in red. Written beside results.csv as results.png."""

from __future__ import annotations

import math
from pathlib import Path

from ..plotting import save, subplots

METRICS = ("max_error[", "rms_error[", "check[")  # the columns that are results, not sweep parameters


def _label(row: dict, keys: list[str]) -> str:
    return ", ".join(f"{k.split('.', 1)[-1]}={row[k]:g}" if isinstance(row[k], (int, float)) and not
                     isinstance(row[k], bool) else f"{k.split('.', 1)[-1]}={row[k]}" for k in keys) or "all runs"


def distribution_figure(rows: list[dict], path: Path, title: str) -> Path | None:
    """The figure, or None when no run has a metric to show (every run refused, say)."""
    metrics = list(dict.fromkeys(k for r in rows for k in r if k.startswith("max_error[")))  # phase order
    if not metrics:
        return None
    keys = [k for k in dict.fromkeys(k for r in rows for k in r)  # the swept "fmu.parameter" columns
            if "." in k and not k.startswith(METRICS)]
    points = sorted({r["point"] for r in rows})
    labels = {p: _label(next(r for r in rows if r["point"] == p), keys) for p in points}
    fig, axes = subplots(len(metrics), 1, figsize=(max(6.0, 1.2 * len(points) + 3), 2.6 * len(metrics) + 1),
                         sharex=True, squeeze=False)
    for ax, metric in zip(axes[:, 0], metrics, strict=True):
        for ok, colour, name in ((True, "tab:blue", "passed"), (False, "tab:red", "failed or failing checks")):
            xs, ys = [], []
            for r in rows:
                value = r.get(metric)
                good = bool(r.get("completed")) and bool(r.get("checks_passed", True))
                if good == ok and isinstance(value, (int, float)) and math.isfinite(value):
                    xs.append(points.index(r["point"]))
                    ys.append(value)
            if xs:
                ax.plot(xs, ys, "o", color=colour, alpha=0.7, label=f"{name} ({len(xs)})")
        ax.set_ylabel(metric.replace("max_error", "max |e|") + " (rad)")
        ax.legend(loc="upper right", fontsize=7)
    bottom = axes[-1, 0]
    bottom.set_xticks(range(len(points)), [labels[p] for p in points], rotation=20, ha="right", fontsize=8)
    bottom.set_xlim(-0.5, len(points) - 0.5)
    fig.suptitle(title)
    return save(fig, path, axes[:, 0])
