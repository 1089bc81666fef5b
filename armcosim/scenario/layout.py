"""What a run's viewer shows, defined once: panels of the log's channels, written as a Foxglove
layout beside each log (``Import layout`` in Foxglove) and drawn from the log in the HTML report,
so the two show the same curves.

The panels: θ and θd of each joint; the tracking error (the scenario's ``[checks] error``, a sum
or difference of logged fields, which Foxglove computes in a user script); u and its parts u1,
u2, u3; the regulator switch and the scenario's phases (a state-transitions panel; the phase by
time comes from a user script too); each FMU's doStep time. Only fields the log has are named.
"""

from __future__ import annotations

import json
import re
from typing import NamedTuple

SCRIPT_TOPIC = "/studio_script/"  # where Foxglove publishes a user script's output


class Series(NamedTuple):
    """One curve: a logged field ``topic.field``, or a sum/difference of them (``expression``)."""

    label: str
    refs: tuple[str, ...]  # 'topic.field' each
    signs: tuple[int, ...]  # +1 / -1 per ref

    @property
    def is_field(self) -> bool:
        return len(self.refs) == 1 and self.signs == (1,)


class Panel(NamedTuple):
    """A plot (kind 'plot') or a state-transitions panel (kind 'states')."""

    title: str
    unit: str
    series: list[Series]
    kind: str = "plot"


def parse_expression(expr: str, label: str | None = None) -> Series:
    """'a.b - c.d + e.f' -> its refs and signs."""
    parts = re.split(r"\s*([+-])\s*", expr.strip())
    refs, signs = [parts[0]], [1]
    for op, ref in zip(parts[1::2], parts[2::2], strict=True):
        refs.append(ref)
        signs.append(-1 if op == "-" else 1)
    return Series(label or expr, tuple(refs), tuple(signs))


def panels(sc, channels: dict[str, list[str]]) -> list[Panel]:
    """The panels of a run of ``sc`` whose log has ``channels`` (topic without '/' -> fields)."""
    have = {f"{t}.{f}" for t, fields in channels.items() for f in fields}
    labels = sc.report.get("labels", {})
    out = []
    pairs = [p for p in sc.report.get("angles", [["controller.theta_d", "plant.theta"]]) if set(p) <= have]
    several = len(pairs) > 1
    angle = []
    for j, (desired, actual) in enumerate(pairs, 1):
        angle.append(Series(labels.get(desired, f"joint {j} desired" if several else "θd, desired"), (desired,), (1,)))
        angle.append(Series(labels.get(actual, f"joint {j} actual" if several else "θ, actual"), (actual,), (1,)))
    if angle:
        out.append(Panel("θ and θd", "rad", angle))
    errors = sc.check_setting("error")
    errors = list(errors) if isinstance(errors, (list, tuple)) else [errors]
    error = [parse_expression(e, f"joint {j} error: {e}" if len(errors) > 1 else f"e = {e}")
             for j, e in enumerate(errors, 1)]
    error = [s for s in error if set(s.refs) <= have]
    if error:
        out.append(Panel("tracking error", "rad", error))
    torques = list(sc.report.get("torques", [sc.check_setting("torque")]))
    parts = []
    for ref in torques:
        topic, field = ref.split(".", 1)
        parts.append(ref)
        if field == "u":  # the law's three parts beside its output
            parts += [f"{topic}.u{i}" for i in (1, 2, 3) if f"{topic}.u{i}" in have]
    torque = [Series(labels.get(r, r), (r,), (1,)) for r in parts if r in have]
    if torque:
        out.append(Panel("u and its parts", "N·m", torque))
    switches = sorted(r for r in have if r.endswith(".regulator_on"))
    out.append(Panel("regulator switch and phases", "", [Series(r, (r,), (1,)) for r in switches] +
                     [Series("phase", ("phase",), (1,))], kind="states"))
    timed = sorted(r for r in have if r.startswith("step_time.") and r.endswith("_do_step"))
    if timed:
        out.append(Panel("doStep wall time", "s", [Series(r.split(".", 1)[1], (r,), (1,)) for r in timed]))
    return out


def _script_name(i: int) -> str:
    return f"armcosim_expression_{i}"


def _expression_script(series: Series, name: str) -> str:
    """A Foxglove user script computing ``series`` from the latest messages of the same time."""
    topics = sorted({"/" + r.split(".", 1)[0] for r in series.refs})
    terms = [f"latest[{json.dumps('/' + r.split('.', 1)[0])}].message.{r.split('.', 1)[1]}" for r in series.refs]
    value = terms[0] if series.signs[0] > 0 else f"-{terms[0]}"
    for term, sign in zip(terms[1:], series.signs[1:], strict=True):
        value += f" {'-' if sign < 0 else '+'} {term}"
    return "\n".join([
        f"// armcosim: {series.label} (generated with the layout; the run's [checks] error)",
        "import { Input } from \"./types\";",
        f"export const inputs = {json.dumps(topics)};",
        f"export const output = {json.dumps(SCRIPT_TOPIC + name)};",
        f"type Message = {' | '.join(f'Input<{json.dumps(t)}>' for t in topics)};",
        "const latest: Record<string, Message> = {};",
        "export default function script(event: Message): { value: number } | undefined {",
        "  latest[event.topic] = event;",
        "  const now = event.receiveTime;",
        "  const same = inputs.every((t) => latest[t] && latest[t].receiveTime.sec === now.sec &&",
        "    latest[t].receiveTime.nsec === now.nsec);",
        "  if (!same) return undefined;  // every input of this time step seen",
        f"  return {{ value: {value} }};",
        "}",
    ])


def _phase_script(phases: list[dict], topic: str) -> str:
    """A user script naming the scenario's phase at each message of ``topic``."""
    starts = [[float(p["start"]), str(p["name"])] for p in phases]
    return "\n".join([
        "// armcosim: the scenario's phases by time (generated with the layout)",
        "import { Input } from \"./types\";",
        f"export const inputs = {json.dumps([topic])};",
        f"export const output = {json.dumps(SCRIPT_TOPIC + 'armcosim_phase')};",
        f"const phases: [number, string][] = {json.dumps(starts)};",
        f"export default function script(event: Input<{json.dumps(topic)}>): {{ phase: string }} {{",
        "  const t = event.receiveTime.sec + event.receiveTime.nsec * 1e-9;",
        "  let phase = phases[0][1];",
        "  for (const [start, name] of phases) if (t >= start) phase = name;",
        "  return { phase };",
        "}",
    ])


def _mosaic(ids: list[str]):
    """Panels stacked in one column, each as tall as the others (Foxglove's mosaic tree)."""
    if len(ids) == 1:
        return ids[0]
    return {"first": ids[0], "second": _mosaic(ids[1:]), "direction": "column", "splitPercentage": 100 / len(ids)}


def foxglove_layout(sc, channels: dict[str, list[str]]) -> dict:
    """The run's panels as a Foxglove layout (configById, layout, userNodes): plots of the log's
    fields by their log time, the error and the phase computed by user scripts."""
    config, nodes, ids = {}, {}, []
    first_topic = "/" + next(iter(channels))
    for i, panel in enumerate(panels(sc, channels)):
        paths = []
        for s in panel.series:
            if s.refs == ("phase",):
                name = "armcosim_phase"
                nodes[name] = {"name": "armcosim phases", "sourceCode": _phase_script(sc.phases, first_topic)}
                value = f"{SCRIPT_TOPIC}{name}.phase"
            elif s.is_field:
                value = "/" + s.refs[0]
            else:
                name = _script_name(len(nodes))
                nodes[name] = {"name": f"armcosim {s.label}", "sourceCode": _expression_script(s, name)}
                value = f"{SCRIPT_TOPIC}{name}.value"
            paths.append({"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": s.label})
        if panel.kind == "states":
            key = f"StateTransitions!armcosim{i}"
            config[key] = {"title": panel.title, "paths": paths, "isSynced": True}
        else:
            key = f"Plot!armcosim{i}"
            config[key] = {"title": f"{panel.title} ({panel.unit})" if panel.unit else panel.title, "paths": paths,
                           "showLegend": True, "legendDisplay": "left", "showXAxisLabels": True,
                           "showYAxisLabels": True, "isSynced": True, "xAxisVal": "timestamp"}
        ids.append(key)
    return {"configById": config, "globalVariables": {}, "userNodes": nodes, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1.0}, "layout": _mosaic(ids)}
