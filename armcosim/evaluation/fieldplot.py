"""Any fields of a log against time: ``armcosim plot LOG FIELD... -o FILE.png``.

Fields are chosen as for ``export`` (``plant.theta``, ``plant.*``, ``controller``). One panel per
unit, so radians and newton-metres never share an axis; the scenario's phases are shaded and
named where the log carries its scenario.
"""

from __future__ import annotations

from pathlib import Path

from ..display.plotting import save, subplots
from ..errors import ArmcosimError
from ..mcaplog import RunLog
from .export import columns, unit
from .metrics import log_scenario, phases
from .report import SHADES

MAX_PANELS = 8  # one per unit; more is a figure no one can read


def plot_fields(log: RunLog, patterns: list[str], path: str | Path, every: int = 1) -> Path:
    """The PNG at ``path`` (its folder made if missing)."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ArmcosimError(f"-o {path}: the figure must end in .png")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ArmcosimError(f"--every {every!r}: must be an integer >= 1 (1 keeps every sample)")
    selected = columns(log, patterns)
    if not selected:
        raise ArmcosimError(f"{log.path.name}: no field to plot")
    groups: dict[str, list[str]] = {}
    for column in selected:
        groups.setdefault(unit(log, column), []).append(column)
    if len(groups) > MAX_PANELS:
        raise ArmcosimError(f"{len(groups)} units among the fields chosen: at most {MAX_PANELS} panels (one per "
                            "unit); choose fewer fields")
    fig, axes = subplots(len(groups), 1, sharex=True, figsize=(9, 2.2 + 2.0 * len(groups)), squeeze=False)
    axes = [row[0] for row in axes]
    shaded = log_scenario(log) is not None
    for ax, (name, group) in zip(axes, groups.items(), strict=True):
        if shaded:
            for i, p in enumerate(phases(log)):
                ax.axvspan(p["start"], p["end"], color=SHADES[i % len(SHADES)], zorder=0)
        for column in group:
            ax.plot(log.time(column.split(".", 1)[0])[::every], log.signal(column)[::every], lw=0.9, label=column)
        ax.set_ylabel(f"({name})" if name else "(no unit)")
        ax.legend(loc="upper right", fontsize=7)
    if shaded and len(phases(log)) > 1:
        for p in phases(log):
            axes[0].annotate(p["name"], (p["start"], 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                             va="bottom", ha="left")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{log.info.get('scenario', log.path.stem)}: {', '.join(selected)}"[:110], fontsize=9,
                      pad=14 if shaded and len(phases(log)) > 1 else 6)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save(fig, path, axes)
