"""Reports: figures shaped like the paper's and tables of simulated values beside the paper's.

``write_run_report`` makes the Fig. 10-style PNG (θd and θ, e, u over time, phases shaded) and the
per-phase table for one log; ``write_report`` does that for many logs and adds the comparison with
the paper's numbers that each scenario's [report] table names, as Markdown and HTML.
"""

from __future__ import annotations

import html
import json
import math
import re
import urllib.parse
from pathlib import Path

import numpy as np

from ..display.plotting import legend_beside, save, subplots
from ..filesystem.writes import write_text
from ..mcaplog import RunLog, read_log
from .metrics import error_signal, log_scenario, phase_stats, phases, report_table

SHADES = ["#f2f2f2", "#e0ecf8", "#fbeee0", "#e6f4e6", "#f4e6f4", "#eeeeee"]


def time_figure(log: RunLog, path: Path, title: str) -> Path:
    """θd and θ, e and the torques over time, the phases shaded (Fig. 10's layout). With several
    joints each joint has one colour (desired dashed, actual solid), the curves are named in
    words (``[report] labels``, else 'joint i desired') and the legends stand beside the axes."""
    spec = report_table(log)
    pairs = spec.get("angles", [["controller.theta_d", "plant.theta"]])
    torques = spec.get("torques", ["controller.u"])
    labels = spec.get("labels", {})
    several = len(pairs) > 1
    fig, axes = subplots(3, 1, sharex=True, figsize=(11, 7) if several else (9, 7))
    for ax in axes:
        for i, p in enumerate(phases(log)):
            ax.axvspan(p["start"], p["end"], color=SHADES[i % len(SHADES)], zorder=0)
    for j, (desired, actual) in enumerate(pairs, 1):
        t = log.time(desired.split(".")[0])
        colour = f"C{j - 1}"
        named = (labels.get(desired, f"joint {j} desired"), labels.get(actual, f"joint {j} actual")) if several else (
            labels.get(desired, f"{desired} (desired)"), labels.get(actual, f"{actual} (actual)"))
        axes[0].plot(t, log.signal(desired), "--", color=colour if several else "k", lw=1, label=named[0])
        axes[0].plot(log.time(actual.split(".")[0]), log.signal(actual), color=colour, lw=1, alpha=0.8 if several
                     else 1.0, label=named[1])
        axes[1].plot(t, log.signal(desired) - log.signal(actual), color=colour, lw=0.8,
                     label=f"joint {j} error" if several else f"e = {desired} − {actual}")
    axes[0].set_ylabel("angle (rad)")
    axes[1].set_ylabel("error (rad)")
    for ref in torques:
        axes[2].plot(log.time(ref.split(".")[0]), log.signal(ref), lw=0.6, label=labels.get(ref, ref))
    axes[2].set_ylabel("torque (N·m)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        if several or len(torques) > 1:  # beside the data, never over it
            legend_beside(ax)
        else:
            ax.legend(loc="upper right", fontsize=7)
    for p in phases(log):  # above the frame, clear of the curves and the legend
        axes[0].text(p["start"], 1.01, " " + p["name"], fontsize=7, va="bottom",
                     transform=axes[0].get_xaxis_transform())
    fig.suptitle(title)
    return save(fig, path)


def phase_table(log: RunLog) -> list[list[str]]:
    """The report's table of each phase: its span, max and RMS error, and peak torque."""
    rows = [["phase", "from (s)", "to (s)", "max |e| (rad)", "RMS e (rad)", "peak |u| (N·m)"]]
    for st in phase_stats(log):
        rows.append([st.name, f"{st.start:g}", f"{st.end:g}", f"{st.max_error:.4g}", f"{st.rms_error:.3g}",
                     f"{st.peak_u:.4g}"])
    return rows


def paper_rows(log: RunLog) -> list[list[str]]:
    """Rows 'quantity | simulated | paper | note' for the numbers a scenario's [report] names."""
    spec = report_table(log)
    rows = []
    stats = phase_stats(log)
    for item in spec.get("compare", []):
        kind = item.get("kind", "max_error")
        if kind == "max_error":
            phase = item.get("phase")
            chosen = [s for s in stats if phase is None or s.name == phase]
            sim = max(s.max_error for s in chosen) if chosen else math.nan
        elif kind == "ratio":
            a = next(s for s in stats if s.name == item["numerator"])
            b = next(s for s in stats if s.name == item["denominator"])
            sim = a.max_error / b.max_error
        elif kind == "max_abs":
            sim = float(np.max(np.abs(log.signal(item["signal"]))))
        elif kind == "max_abs_diff":
            t = log.time(item["a"].split(".")[0])
            m = t >= float(item.get("from", 0.0))
            sim = float(np.max(np.abs(log.signal(item["a"])[m] - log.signal(item["b"])[m])))
        elif kind == "work":
            from .workload import workload

            sim = workload(log)[item["quantity"]]
        else:
            continue
        paper = item.get("paper")
        rows.append([item.get("label", kind), f"{sim:.4g}", "—" if paper is None else f"{paper:g}",
                     item.get("note", "")])
    return rows


def _md(text) -> str:
    """Text from a log (its file name, a diagnosis, a check's message) as Markdown shows it, never as
    markup: HTML's special characters and the backtick escaped."""
    return html.escape(str(text), quote=False).replace("`", "&#96;")


def _md_image(alt: str, file: str) -> str:
    return f"![{_md(alt).replace(']', '&#93;')}]({urllib.parse.quote(file)})"


def _md_table(rows: list[list[str]], links: list[str] | None = None) -> str:
    """A Markdown table; with ``links``, each body row's first cell links to that anchor."""
    if not rows:
        return ""
    def cells(r, link=None):
        texts = [_md(c).replace("|", "\\|") for c in r]
        if link:
            texts[0] = f"[{texts[0]}](#{link})"
        return "| " + " | ".join(texts) + " |"

    out = [cells(rows[0]), "|" + "---|" * len(rows[0])]
    out += [cells(r, link) for r, link in zip(rows[1:], links or [None] * (len(rows) - 1), strict=True)]
    return "\n".join(out)


def _cell(text: str, link: str | None = None) -> str:
    """A cell, a verdict marked (PASS green; FAIL or STOPPED, with or without its reasons, red)."""
    mark = " class='pass'" if text == "PASS" else " class='fail'" if text.startswith(("FAIL", "STOPPED")) else ""
    inner = f"<a href='#{link}'>{html.escape(text)}</a>" if link else html.escape(text)
    return f"<td{mark}>{inner}</td>"


def _html_table(rows: list[list[str]], links: list[str] | None = None) -> str:
    """An HTML table; with ``links``, each body row's first cell links to that anchor."""
    if not rows:
        return ""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(_cell(c, link if i == 0 else None) for i, c in enumerate(r)) + "</tr>"
                   for r, link in zip(rows[1:], links or [None] * (len(rows) - 1), strict=True))
    return f"<table><tr>{head}</tr>{body}</table>"


def _img(file: str, alt: str) -> str:
    """An <img> whose file name is URL-quoted and whose attributes are escaped: a log or scenario
    name is user text and must not become markup."""
    src = html.escape(urllib.parse.quote(file), quote=True)
    return f'<img src="{src}" alt="{html.escape(alt, quote=True)}" style="max-width:100%">'


def draw_time_figure(log_path: Path, path: Path, title: str) -> Path:
    """``time_figure`` of the log at ``log_path`` (what a figure helper process is given)."""
    return time_figure(read_log(log_path), path, title)


def write_run_report(log: RunLog, out_dir: Path, figures=None) -> dict:
    """PNG + tables for one log; returns the pieces for a combined report. ``figures`` (a
    ``plotting.FigureHelper``) draws the time figure in its helper process."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sc = log_scenario(log)
    name = sc.name if sc else log.path.stem
    spec = report_table(log)
    title = spec.get("title", (sc.description if sc else "") or name)
    if not any(fields["time"].size for fields in log.topics.values()):
        from .check import kept_nothing

        diagnosis = log.metadata.get("result", {}).get("diagnosis", "") or "no samples"
        if kept_nothing(log):
            diagnosis = "the log keeps no time series ([log] channels = [])"
        md = (f"## {html.escape(title)}\n\nLog: <code>{_md(log.path.name)}</code> — STOPPED before the first step: "
              f"{_md(diagnosis)}\n")
        return {"name": name, "title": title, "png": None, "table": [], "compare": [], "extra": [], "bode": None,
                "more": [],
                "notes": "", "status": f"STOPPED: {diagnosis}", "md": md, "log": log.path.name,
                "seed": log.info.get("seed", "?"), "checks": check_rows(log), "overrides": _overrides(log)}
    overrides = _overrides(log)
    if overrides:  # a variant of the scenario (a probe its [report] asks for): say which in its titles
        title = f"{title} ({overrides.removeprefix(', ')})"
    png_path = out_dir / f"{log.path.stem}.png"
    png = figures.draw(draw_time_figure, log.path, png_path, title) if figures else time_figure(log, png_path, title)
    table = phase_table(log)
    compare = paper_rows(log)
    result = log.metadata.get("result", {})
    status = "completed" if result.get("completed") == "true" else f"STOPPED: {result.get('diagnosis', '?')}"
    extra = []
    bode = None
    if spec.get("identify"):
        from .identify import bode_figure, identify

        data = identify(log)
        bode = bode_figure(data, out_dir / f"{log.path.stem}_bode.png", title)
        extra = [["frequency (Hz)", "|identified| (dB)", "gap to Z̄2 (dB)", "gap to Z̄2 (deg)", "gap to Z2d (dB)"]]
        for i, f in enumerate(data["frequency_hz"]):
            extra.append([f"{f:g}", f"{20 * np.log10(abs(data['identified'][i])):.3f}", f"{data['gap_db'][i]:+.3f}",
                          f"{data['gap_deg'][i]:+.2f}", f"{data['gap_to_desired_db'][i]:+.3f}"])
    if spec.get("workload"):
        from .workload import workload_rows

        extra = workload_rows(log)
    checks = check_rows(log)
    from .extra_figures import layout_figure, passivity_figure, step_time_figure, workload_figure

    more = []  # (file, what it shows): the figures the paper has beside the time response
    if spec.get("workload"):
        more.append((workload_figure(log, out_dir / f"{log.path.stem}_workload.png", title).name,
                     "workload: θ with A and B, τh, the robot's torque, W_h and W_r"))
    if (passivity := passivity_figure(log, out_dir / f"{log.path.stem}_passivity.png",
                                      f"{title}: dissipated energy W − E_d")) is not None:
        more.append((passivity.name, "passivity observer: W − E_d against 0 and the tolerance"))
    if (timing := step_time_figure(log, out_dir / f"{log.path.stem}_step_time.png",
                                   f"{title}: wall time per step")) is not None:
        more.append((timing.name, "step times: each FMU's doStep against the sample period"))
    if (panels := layout_figure(log, out_dir / f"{log.path.stem}_layout.png",
                                f"{title}: the Foxglove layout's panels ({log.path.stem}.layout.json), from the log")):
        more.append((panels.name, "the panels of the run's Foxglove layout, drawn from the log"))
    timing_rows = step_time_rows(log)
    md = [f"## {html.escape(title)}", "",
          f"Log: <code>{_md(log.path.name)}</code> — seed {_md(log.info.get('seed', '?'))}{_md(overrides)} — "
          f"{_md(status)}", "", _md_image(name, png.name), "", _md_table(table), ""]
    if compare:
        md += ["Beside the paper:", "", _md_table([["quantity", "simulated", "paper", "note"]] + compare), ""]
    if bode is not None:
        md += [_md_image("identified admittance", bode.name), ""]
    for file, what in more:
        md += [_md_image(what, file), ""]
    if extra:
        md += ["Workload between the paper's points A and B:" if spec.get("workload") else
               "Identified admittance at the excited frequencies:", "", _md_table(extra), ""]
    if timing_rows:
        md += [STEP_TIMES_TITLE + ":", "", _md_table(timing_rows), ""]
    md += [f"Checks ({sum(r[1] == 'PASS' for r in checks[1:])} of {len(checks) - 1} passed):", "",
           _md_table(checks), ""]
    if spec.get("notes"):
        md += [spec["notes"].strip(), ""]
    write_text(out_dir / f"{log.path.stem}.md", "\n".join(md))
    return {"name": name, "title": title, "png": png.name, "table": table, "compare": compare, "extra": extra,
            "bode": bode.name if bode is not None else None, "more": more,
            "notes": spec.get("notes", ""), "status": status, "md": "\n".join(md), "log": log.path.name,
            "seed": log.info.get("seed", "?"), "checks": checks, "overrides": overrides, "timing": timing_rows}


STEP_TIMES_TITLE = "Wall time per step (this machine, this run; the budget is the sample period)"


def step_time_rows(log: RunLog) -> list[list[str]]:
    """p50/p99/max of every timed field against the sample period, and a paced run's summary."""
    from .step_time import NAME, spreads

    found = spreads(log)
    if not found:
        return []
    t = log.topics[NAME]["time"]
    period = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    rows = [["timed", "p50 (µs)", "p99 (µs)", "max (µs)", "p99 / period"]]
    rows += [[s.field, f"{s.p50 * 1e6:.3g}", f"{s.p99 * 1e6:.3g}", f"{s.max * 1e6:.3g}", f"{s.p99 / period:.2%}"]
             for s in found]
    if rt := log.metadata.get("realtime"):
        rows.append([f"paced at {rt['speed']}x", f"{rt['overruns']} of {rt['steps']} steps overran", "",
                     f"wall {float(rt['wall_seconds']):.3f} s", f"for {float(rt['sim_seconds']):g} s simulated"])
    return rows


def _overrides(log: RunLog) -> str:
    """', with controller.K2[2] = 0' for a run whose FMU parameters were overridden (a variant)."""
    try:
        given = json.loads(log.info.get("parameters", "{}") or "{}")
    except ValueError:
        return ""
    return (", with " + ", ".join(f"{k} = {v!r}" for k, v in given.items())) if given else ""


# the paper's order of its figures (section V), then the probes the README adds
PAPER_ORDER = ("fig10", "admittance_id", "fig12_nac", "fig12_tda", "fig12_eso", "fig12_proposed", "fig13_workload",
               "fig14_2dof", "passivity_probe")


def paper_order(parts: list[dict]) -> list[dict]:
    """Sections in the paper's order; a scenario the paper does not have keeps its place after them."""
    def key(item):
        i, part = item
        rank = PAPER_ORDER.index(part["name"]) if part["name"] in PAPER_ORDER else len(PAPER_ORDER)
        return rank, i
    return [part for _, part in sorted(enumerate(parts), key=key)]


def check_rows(log: RunLog) -> list[list[str]]:
    """The log's checks as ``armcosim check`` judges them: a header, then one row per check."""
    from .check import run_checks

    rows = [["check", "result", "measured", "limit", "how it was judged"]]
    for c in run_checks(log):
        value = "" if c.value != c.value else f"{c.value:.4g} {c.unit}".strip()
        limit = "" if c.limit != c.limit else f"{c.limit:.4g} {c.unit}".strip()
        rows.append([c.name, "PASS" if c.passed else "FAIL", value, limit, c.message])
    return rows


def verdict(part: dict) -> str:
    """A run's verdict in a few words: PASS, FAIL naming the checks that failed, or STOPPED."""
    failed = [row[0] for row in part["checks"][1:] if row[1] != "PASS"]
    if part["status"] != "completed":
        return f"STOPPED: {part['status'].removeprefix('STOPPED: ')}"[:160]
    return "PASS" if not failed else "FAIL: " + ", ".join(failed)


def _number(text: str) -> float:
    """A table cell as a number to rank by: -inf for one that is none or not finite (nan, a word)."""
    try:
        value = float(text)
    except ValueError:
        return -math.inf
    return value if math.isfinite(value) else -math.inf


def anchor(part: dict) -> str:
    """The section's id: its place and its log's stem as letters, digits and '-' (the place keeps
    two logs whose names differ only in other characters apart)."""
    return f"run-{part['place']}-" + re.sub(r"[^A-Za-z0-9]+", "-", Path(part["log"]).stem).strip("-")


def summary_rows(parts: list[dict]) -> list[list[str]]:
    """One row per run: its section, scenario, seed, verdict and its first numbers beside the paper's."""
    rows = [["run", "scenario", "seed", "verdict", "key numbers (beside the paper's)"]]
    for p in parts:
        key = "; ".join(f"{q}: {sim} (paper {paper})" for q, sim, paper, *_ in p["compare"][:2])
        if not key and len(p["table"]) > 1:  # no paper figure: the worst phase's tracking error
            worst = max(p["table"][1:], key=lambda r: _number(r[3]))
            key = f"max |e| {worst[3]} rad ({worst[0]})"
        rows.append([p["title"], p["name"], str(p["seed"]), verdict(p), key])
    return rows


def _summary_html(parts: list[dict], design: bool) -> str:
    """The verdict table, each run linked to its section, and the contents: what a reader scans first."""
    rows = summary_rows(parts)
    failed = sum(r[3] != "PASS" for r in rows[1:])
    contents = (["<li><a href='#design'>Design (Fig. 9, Fig. 11)</a></li>"] if design else []) + [
        f"<li><a href='#{anchor(p)}'>{html.escape(p['title'])}</a></li>" for p in parts]
    return (f"<h2 id='summary'>Summary: {len(rows) - 1 - failed} of {len(rows) - 1} runs passed their checks</h2>"
            f"{_html_table(rows, [anchor(p) for p in parts])}<h2>Contents</h2><ul>{''.join(contents)}</ul>")


def _summary_md(parts: list[dict], design: bool) -> list[str]:
    rows = summary_rows(parts)
    failed = sum(r[3] != "PASS" for r in rows[1:])
    table = _md_table(rows, [anchor(p) for p in parts]).splitlines()
    contents = (["- [Design (Fig. 9, Fig. 11)](#design)"] if design else []) + [
        f"- [{_md(p['title'])}](#{anchor(p)})" for p in parts]
    return [f"## Summary: {len(rows) - 1 - failed} of {len(rows) - 1} runs passed their checks", "", *table, "",
            "## Contents", "", *contents, ""]


def write_report(logs: list[Path], out_dir: Path, progress=None, design: bool = True) -> Path:
    """A report over the logs; with ``design``, first the Fig. 9 / Fig. 11 figures and design table."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    design_md, design_html = [], []
    if design:
        from ..design.paper_figures import write_paper_figures

        if progress:
            progress("report: design figures (Fig. 9, Fig. 11)")
        files, rows = write_paper_figures(out_dir)
        design_md = ['<a id="design"></a>', "", "## Design (section V.A–B, Fig. 9, Fig. 11)", "", _md_table(rows), ""]
        design_md += [f"![{f.stem}]({f.name})" for f in files] + [""]
        design_html = ["<h2 id='design'>Design (section V.A–B, Fig. 9, Fig. 11)</h2>", _html_table(rows)]
        design_html += [_img(f.name, f.stem.replace("_", " ")) for f in files]
    parts = []
    for i, path in enumerate(logs):
        if progress:
            progress(f"report {i + 1}/{len(logs)}: {path}")
        parts.append(write_run_report(read_log(path), out_dir))
    parts = paper_order(parts)
    for place, part in enumerate(parts, 1):
        part["place"] = place
    md = ["# armcosim report", "", "Simulated results beside the paper's figures and numbers. A simulation is not "
          "the physical rig: see each section's note for what it lacks.", ""]
    md += _summary_md(parts, design) + design_md + [f'<a id="{anchor(p)}"></a>\n\n{p["md"]}' for p in parts]
    write_text(out_dir / "report.md", "\n".join(md))
    body = ["<h1>armcosim report</h1><p>Simulated results beside the paper's figures and numbers.</p>"]
    body.append(_summary_html(parts, design))
    body += design_html
    for p in parts:
        body.append(f"<h2 id='{anchor(p)}'>{html.escape(p['title'])}</h2><p>Log <code>{html.escape(p['log'])}</code>, "
                    f"seed {html.escape(str(p['seed']))}{html.escape(p['overrides'])}: {html.escape(p['status'])}</p>")
        if p["png"]:
            body.append(_img(p["png"], f"time response of {p['name']}"))
        body.append(_html_table(p["table"]))
        if p["compare"]:
            rows = [["quantity", "simulated", "paper", "note"]] + p["compare"]
            body.append("<h3>Beside the paper</h3>" + _html_table(rows))
        if p["bode"]:
            body.append(_img(p["bode"], f"identified admittance of {p['name']} against the design"))
        for file, what in p["more"]:
            body.append(_img(file, what))
        if p["extra"]:
            body.append("<h3>Details</h3>" + _html_table(p["extra"]))
        if p.get("timing"):
            body.append(f"<h3>{html.escape(STEP_TIMES_TITLE)}</h3>" + _html_table(p["timing"]))
        if p["checks"]:
            passed = sum(row[1] == "PASS" for row in p["checks"][1:])
            body.append(f"<h3>Checks: {passed} of {len(p['checks']) - 1} passed</h3>" + _html_table(p["checks"]))
        if p["notes"]:
            body.append(f"<p>{html.escape(p['notes'])}</p>")
    style = ("<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
             "td,th{border:1px solid #ccc;padding:3px 8px}table{border-collapse:collapse;margin:8px 0}"
             "td.pass{background:#dfd}td.fail{background:#fdd;font-weight:bold}</style>")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>armcosim report</title>{style}</head>"
            f"<body>{''.join(body)}</body></html>")
    write_text(out_dir / "index.html", page)
    return out_dir / "report.md"


__all__ = ["write_report", "write_run_report", "error_signal"]
