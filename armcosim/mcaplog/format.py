"""What a run log is, written and read alike: the file's magic, the fields' metadata (FieldInfo),
the selection of what a file keeps (LogSelection), the reserved step-time channel and the schema
text every channel carries."""

from __future__ import annotations

import json
from typing import NamedTuple

MAGIC = b"\x89MCAP0\r\n"
CDR_HEADER = b"\x00\x01\x00\x00"  # little-endian plain CDR


class FieldInfo(NamedTuple):
    """What a logged field is: its causality ('output', 'input', 'injected' for a signal the
    master injects, or 'measured' for a wall-clock time of ``/step_time``), the unit its FMU
    declares ('' when none; an injected signal takes its target's) and the variable it logs
    ('fmu.variable' for an injected one)."""

    causality: str
    unit: str
    variable: str


FIELDS_KEY = "armcosim.fields"  # the channel metadata key that describes the channel's fields


class LogSelection(NamedTuple):
    """What a log file keeps (a scenario's ``[log]``): the channels or fields matching one of
    ``patterns`` ('topic', 'topic.field', '*' patterns; None: all, (): no time series) at every
    ``every``-th step. The run itself, its checks in a campaign and a live view see everything."""

    patterns: tuple[str, ...] | None = None
    every: int = 1

    def kept(self, topic: str, fields: list[str]) -> list[str]:
        """The names of the ``fields`` of ``topic`` the file keeps."""
        cols = self.columns(topic, fields)
        return list(fields) if cols is None else [fields[i] for i in cols]

    def columns(self, topic: str, fields: list[str]) -> list[int] | None:
        """The indices of ``fields`` kept on ``topic`` (None: all of them)."""
        if self.patterns is None:
            return None
        import fnmatch

        if any(fnmatch.fnmatchcase(topic, p) for p in self.patterns):
            return None
        return [i for i, f in enumerate(fields) if any(fnmatch.fnmatchcase(f"{topic}.{f}", p) for p in self.patterns)]
STEP_TIME_TOPIC = "/step_time"  # the master's wall-clock times per step (cosim.timing); no FMU takes the name
DO_STEP_SUFFIX = "_do_step"  # its field of one participant's fmi2DoStep: <participant>_do_step


def field_metadata(fields: dict[str, FieldInfo]) -> dict[str, str]:
    """A channel's metadata describing its fields: one JSON object, field -> FieldInfo as an object."""
    return {FIELDS_KEY: json.dumps({name: info._asdict() for name, info in fields.items()})}


def schema_text(fields: list[str], described: str | None = None) -> str:
    """The ros2msg text of a channel: one ``float64`` per field, with the field's unit and
    causality as a ros2msg comment (``float64 theta  # rad, output``), so a viewer that shows the
    schema (Foxglove, ``mcap info``) shows the units too (a message's time is its log time)."""
    try:
        infos = json.loads(described) if described else {}
    except ValueError:
        infos = {}
    lines = []
    for name in fields:
        info = infos.get(name) if isinstance(infos, dict) else None
        if isinstance(info, dict):
            note = ", ".join(str(info[k]) for k in ("unit", "causality") if info.get(k))
        else:
            note = ""
        lines.append(f"float64 {name}  # {note}" if note else f"float64 {name}")
    return "\n".join(lines)

