"""A campaign's results as a picture: per phase, the max |e| of every run against its sweep point
(every seed one dot, the spread of a point at a glance), a run in red in a phase where it failed
that phase's error check (or did not complete), the check's limit as a line. Written beside
results.csv as results.png."""

from __future__ import annotations

import math
from pathlib import Path

from ..display.plotting import legend_beside, save, subplots

METRICS = ("max_error[", "rms_error[", "check[")  # the columns that are results, not sweep parameters


def _label(row: dict, keys: list[str]) -> str:
    return ", ".join(f"{k.split('.', 1)[-1]}={row[k]:g}" if isinstance(row[k], (int, float)) and not
                     isinstance(row[k], bool) else f"{k.split('.', 1)[-1]}={row[k]}" for k in keys) or "all runs"


def phase_of(column: str) -> str:
    """'nominal' of 'max_error[nominal] (rad)'."""
    return column[column.index("[") + 1:column.rindex("]")]


def phase_passed(row: dict, phase: str) -> bool:
    """Whether a run passed its error check in ``phase`` (its other checks apart); a run that did
    not complete did not. A row without that check falls back on all of its checks."""
    if not row.get("completed"):
        return False
    own = row.get(f"check[error: {phase}]")
    return bool(own) if isinstance(own, bool) else bool(row.get("checks_passed", True))


def phase_limit(rows: list[dict], phase: str) -> float | None:
    """The error check's limit in ``phase``, where every run that has one agrees on it."""
    limits = {r[key] for r in rows for key in (f"check[error: {phase}] limit (rad)",)
              if isinstance(r.get(key), (int, float)) and math.isfinite(r[key])}
    return limits.pop() if len(limits) == 1 else None


def distribution_figure(rows: list[dict], path: Path, title: str) -> Path | None:
    """The figure, or None when no run has a metric to show (every run refused, say)."""
    metrics = list(dict.fromkeys(k for r in rows for k in r if k.startswith("max_error[")))  # phase order
    if not metrics:
        return None
    keys = [k for k in dict.fromkeys(k for r in rows for k in r)  # the swept "fmu.parameter" columns
            if "." in k and not k.startswith(METRICS)]
    points = sorted({r["point"] for r in rows})
    labels = {p: _label(next(r for r in rows if r["point"] == p), keys) for p in points}
    fig, axes = subplots(len(metrics), 1, figsize=(max(6.0, 1.2 * len(points) + 3) + 2.2, 2.6 * len(metrics) + 1),
                         sharex=True, squeeze=False)
    for ax, metric in zip(axes[:, 0], metrics, strict=True):
        phase = phase_of(metric)
        for ok, colour, name in ((True, "tab:blue", "passed its check"), (False, "tab:red", "failed it")):
            xs, ys = [], []
            for r in rows:
                value = r.get(metric)
                if phase_passed(r, phase) == ok and isinstance(value, (int, float)) and math.isfinite(value):
                    xs.append(points.index(r["point"]))
                    ys.append(value)
            if xs:
                ax.plot(xs, ys, "o", color=colour, alpha=0.7, label=f"{name} ({len(xs)})")
        if (limit := phase_limit(rows, phase)) is not None:
            ax.axhline(limit, color="k", ls="--", lw=0.9, label=f"limit {limit:g} rad")
        ax.set_ylabel(f"max |e|, {phase} (rad)", fontsize=8)
        legend_beside(ax)
    bottom = axes[-1, 0]
    bottom.set_xticks(range(len(points)), [labels[p] for p in points], rotation=20, ha="right", fontsize=8)
    bottom.set_xlim(-0.5, len(points) - 0.5)
    fig.suptitle(title)
    return save(fig, path, axes[:, 0])
