"""A campaign's report, from its folder alone (``results.json``): how its results are spread.

For each phase, a histogram of the max |e| of every run (each sweep point its own colour, so the
Monte Carlo spread of a point shows as its own distribution) and the max |e| against each swept
parameter; a table of the pass rate of each of the scenario's checks, and of each point. Written
as ``campaign.md`` and ``campaign.html`` beside PNGs in the output folder.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

from ..display.plotting import legend_beside, save, subplots
from ..errors import ArmcosimError
from ..filesystem.writes import write_text
from .campaign_figure import METRICS, phase_limit, phase_passed

PHASE_ERROR = "max_error["  # the per-phase max |e| columns: "max_error[PHASE] (rad)"


def read_rows(folder: Path) -> list[dict]:
    """The rows of a campaign folder's ``results.json``; one line naming the folder when absent."""
    path = Path(folder) / "results.json"
    try:
        rows = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArmcosimError(f"{folder}: not a campaign folder (no results.json; run 'armcosim campaign' "
                            "into it first)") from None
    except (OSError, ValueError) as exc:
        raise ArmcosimError(f"{path}: cannot be read as a campaign table ({exc})") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ArmcosimError(f"{path}: not a campaign table (a list of rows)")
    return rows


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _columns(rows: list[dict]) -> tuple[list[str], list[str], list[str]]:
    """(per-phase max-error columns, swept parameters, check verdict columns), in table order."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    errors = [k for k in keys if k.startswith(PHASE_ERROR)]
    swept = [k for k in keys if "." in k and not k.startswith(METRICS)]
    checks = [k for k in keys if k.startswith("check[") and k.endswith("]")]
    return errors, swept, checks


def _phase(column: str) -> str:
    return column[len(PHASE_ERROR):column.rindex("]")]


def _point_label(row: dict, swept: list[str]) -> str:
    return ", ".join(f"{k.split('.', 1)[-1]}={row.get(k)}" for k in swept) or "all runs"


def histograms(rows: list[dict], errors: list[str], swept: list[str], path: Path, title: str) -> Path | None:
    """Per phase, the histogram of max |e| over the runs, one colour per sweep point."""
    if not errors:
        return None
    points = sorted({r.get("point", 0) for r in rows})
    fig, axes = subplots(len(errors), 1, figsize=(10, 2.6 * len(errors) + 0.8), squeeze=False)
    for ax, column in zip(axes[:, 0], errors, strict=True):
        values = [r[column] for r in rows if _finite(r.get(column))]
        if not values:
            ax.text(0.5, 0.5, "no run reached this phase", ha="center", va="center", transform=ax.transAxes)
        else:
            lo, hi = min(values), max(values)
            bins = 20 if hi > lo else 1
            for p in points:
                mine = [r[column] for r in rows if r.get("point", 0) == p and _finite(r.get(column))]
                if mine:
                    label = _point_label(next(r for r in rows if r.get("point", 0) == p), swept)
                    # outlines, not filled bars: one point's bars never hide another's
                    ax.hist(mine, bins=bins, range=(lo, hi) if hi > lo else None, histtype="step", lw=1.6,
                            label=f"{label} ({len(mine)} runs)")
            if (limit := phase_limit(rows, _phase(column))) is not None:
                ax.axvline(limit, color="k", ls="--", lw=0.9, label=f"limit {limit:g} rad")
            legend_beside(ax)
        ax.set_xlabel(f"max |e| in phase '{_phase(column)}' (rad)")
        ax.set_ylabel("runs")
    axes[0, 0].set_title(title)
    return save(fig, path, axes[:, 0])


def against_parameters(rows: list[dict], errors: list[str], swept: list[str], path: Path,
                       title: str) -> Path | None:
    """Per phase (rows) and swept parameter (columns), max |e| of each run against the value."""
    numeric = [k for k in swept if any(_finite(r.get(k)) for r in rows)]
    if not errors or not numeric:
        return None
    fig, axes = subplots(len(errors), len(numeric), figsize=(4.2 * len(numeric) + 3, 2.6 * len(errors) + 0.8),
                         squeeze=False)
    for i, column in enumerate(errors):
        phase = _phase(column)
        limit = phase_limit(rows, phase)
        for j, key in enumerate(numeric):
            ax = axes[i, j]
            for good, colour, name in ((True, "tab:blue", "passed its check"), (False, "tab:red", "failed it")):
                mine = [r for r in rows if _finite(r.get(key)) and _finite(r.get(column))
                        and phase_passed(r, phase) == good]
                if mine:
                    ax.plot([r[key] for r in mine], [r[column] for r in mine], "o", color=colour, alpha=0.7,
                            label=name)
            if limit is not None:
                ax.axhline(limit, color="k", ls="--", lw=0.9, label=f"limit {limit:g} rad")
            ax.set_xlabel(key)
            ax.set_ylabel(f"max |e|, {phase} (rad)", fontsize=8)
            if j == len(numeric) - 1:  # one legend a row, beside its last panel
                legend_beside(ax)
    axes[0, 0].set_title(title)
    return save(fig, path, axes.ravel())


def pass_rates(rows: list[dict], checks: list[str], swept: list[str]) -> tuple[list[list[str]], list[list[str]]]:
    """(per check: runs judged, passed, rate; per sweep point: runs, completed, passed all checks)."""
    by_check = [["check", "runs judged", "passed", "pass rate"]]
    for column in checks:
        judged = [r[column] for r in rows if isinstance(r.get(column), bool)]
        if judged:
            by_check.append([column[len("check["):-1], str(len(judged)), str(sum(judged)),
                             f"{100 * sum(judged) / len(judged):.0f} %"])
    by_point = [["point", "runs", "completed", "passed all checks"]]
    for p in sorted({r.get("point", 0) for r in rows}):
        mine = [r for r in rows if r.get("point", 0) == p]
        by_point.append([_point_label(mine[0], swept), str(len(mine)), str(sum(bool(r.get("completed")) for r in mine)),
                         str(sum(bool(r.get("completed")) and bool(r.get("checks_passed")) for r in mine))])
    return by_check, by_point


def _md(rows: list[list[str]]) -> str:
    def line(r):
        return "| " + " | ".join(c.replace("|", "\\|") for c in r) + " |"

    return "\n".join([line(rows[0]), "|" + "---|" * len(rows[0]), *map(line, rows[1:])])


def _html(rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
    return f"<table><tr>{head}</tr>{body}</table>"


def write_campaign_report(folder: Path, out_dir: Path) -> Path:
    """The report of the campaign in ``folder``: ``campaign.md``, ``campaign.html`` and PNGs in
    ``out_dir``; returns the HTML page's path."""
    rows = read_rows(folder)
    if not rows:
        raise ArmcosimError(f"{folder}: the campaign table holds no runs")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    errors, swept, checks = _columns(rows)
    name = rows[0].get("scenario", Path(folder).name)
    failed = sum(not (r.get("completed") and r.get("checks_passed")) for r in rows)
    summary = (f"{len(rows)} runs of {name} at {len({r.get('point', 0) for r in rows})} sweep points "
               f"({', '.join(swept) or 'no sweep'}); {len(rows) - failed} completed and passed their checks, "
               f"{failed} did not; {sum(r.get('attempts', 1) > 1 for r in rows)} were retried after a lost worker.")
    figures = [f for f in (histograms(rows, errors, swept, out_dir / "campaign_histograms.png",
                                      f"{name}: max |e| per phase over the runs"),
                           against_parameters(rows, errors, swept, out_dir / "campaign_parameters.png",
                                              f"{name}: max |e| against the swept parameters")) if f]
    by_check, by_point = pass_rates(rows, checks, swept)
    md = [f"# Campaign {name}", "", summary, "", "## Checks", "", _md(by_check), "", "## Sweep points", "",
          _md(by_point), ""]
    md += [f"![{f.stem}]({f.name})" for f in figures]
    write_text(out_dir / "campaign.md", "\n".join(md) + "\n")
    images = "".join(f'<p><img src="{html.escape(f.name, quote=True)}" alt="{html.escape(f.stem, quote=True)}" '
                     'style="max-width:100%"></p>' for f in figures)
    style = ("<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
             "td,th{border:1px solid #ccc;padding:3px 8px}table{border-collapse:collapse;margin:8px 0}</style>")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>campaign {html.escape(name)}</title>{style}"
            f"</head><body><h1>Campaign {html.escape(name)}</h1><p>{html.escape(summary)}</p><h2>Checks</h2>"
            f"{_html(by_check)}<h2>Sweep points</h2>{_html(by_point)}{images}</body></html>")
    write_text(out_dir / "campaign.html", page)
    return out_dir / "campaign.html"
