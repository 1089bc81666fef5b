"""Logs altered on purpose: a real run's log written again with some samples changed, so that a
test can put one violation where only one check can see it (the rest of the log stays what the
run wrote: its channels' descriptions, metadata, scenario and design)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armcosim.mcaplog import McapLogWriter, RunLog


def rewrite(log: RunLog, path: Path, changes: dict[str, dict[str, np.ndarray]] | None = None,
            channel_metadata: dict[str, dict[str, str]] | None = None) -> Path:
    """``log`` written to ``path`` with ``changes`` ({topic: {field: values}}) in place of its
    values, and ``channel_metadata`` ({topic: metadata}) in place of its channels' metadata."""
    changes = changes or {}
    channel_metadata = channel_metadata if channel_metadata is not None else log.channels
    writer = McapLogWriter(path)
    for name, data in log.attachments.items():
        writer.add_attachment(name, data)
    for name in ("run",):
        if name in log.metadata:
            writer.add_metadata(name, log.metadata[name])
    columns = {}
    for topic, fields in log.topics.items():
        names = [f for f in fields if f != "time"]
        writer.add_channel(f"/{topic}", names, f"armcosim/{topic}", channel_metadata.get(topic, {}))
        values = np.column_stack([changes.get(topic, {}).get(f, fields[f]) for f in names])
        columns[f"/{topic}"] = values
    times = np.round(next(iter(log.topics.values()))["time"] * 1e9).astype(np.uint64)
    writer.write_block(times, columns)
    for name in ("final", "result"):
        if name in log.metadata:
            writer.add_metadata(name, log.metadata[name])
    writer.close()
    return path


def edited(log: RunLog, topic: str, field: str, at: float | tuple[float, float], value: float) -> np.ndarray:
    """A copy of ``topic.field`` with ``value`` at the sample nearest ``at`` (or over [t0, t1))."""
    t = log.time(topic)
    out = log.topics[topic][field].copy()
    if isinstance(at, tuple):
        out[(t >= at[0]) & (t < at[1])] = value
    else:
        out[int(np.argmin(np.abs(t - at)))] = value
    return out
