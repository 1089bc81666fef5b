"""A run log kept in memory (MemoryLog): the writer's interface, with a RunLog at the end and no
file, for a campaign's summary runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reader import RunLog


class MemoryLog:
    """An observer (``cosim.observers``) that keeps what the run logs, as ``read_log`` would give
    it back: a campaign judges its runs from this instead of reading each log back (which took as
    long as the run's stepping). The same arrays bit for bit; only the file's own integrity (its
    CRCs, read back) is not checked here, and the log says so (``read_back``)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fields: dict[str, list[str]] = {}
        self._channels: dict[str, dict[str, str]] = {}
        self._blocks: dict[str, list[np.ndarray]] = {}
        self._times: list[np.ndarray] = []
        self._metadata: dict[str, dict[str, str]] = {}
        self._attachments: dict[str, bytes] = {}
        self.closed = False

    def add_channel(self, topic: str, fields: list[str], schema_name: str,
                    metadata: dict[str, str] | None = None) -> None:
        """Note a channel and its fields, as the file writer would."""
        self._fields[topic.lstrip("/")] = list(fields)
        self._channels[topic.lstrip("/")] = dict(metadata or {})

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Keep a metadata record."""
        self._metadata[name] = {k: str(v) for k, v in data.items()}

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        """Keep an attachment."""
        self._attachments[name] = bytes(data)

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """Keep a block of rows (the times and each channel's samples)."""
        n = int(times_ns.size)
        if not n:
            return
        self._times.append(np.ascontiguousarray(times_ns, dtype="<u8").copy())
        for topic, values in blocks.items():
            name = topic.lstrip("/")
            # kept field by field (transposed, C order): the block's one copy is also the layout
            # run_log hands out, so the end of the run joins the blocks and copies nothing more
            rows = np.asarray(values, dtype="<f8").reshape(n, len(self._fields[name]))
            self._blocks.setdefault(name, []).append(np.array(rows.T, order="C"))

    def close(self) -> None:
        """The run ended: the log is whole."""
        self.closed = True

    def abandon(self) -> None:
        """The log could not be closed: nothing of it is judged from here."""

    def run_log(self) -> RunLog:
        """What was logged, as a RunLog (complete when the run closed its log)."""
        t = np.concatenate(self._times).astype(np.float64) * 1e-9 if self._times else np.zeros(0)
        topics = {}
        for topic, fields in self._fields.items():
            parts = self._blocks.get(topic)
            # one copy: each field's array contiguous, as read_log gives it
            cols = np.concatenate(parts, axis=1) if parts else np.zeros((len(fields), 0))
            times = t if parts else np.zeros(0)
            topics[topic] = {"time": times, **{f: cols[i] for i, f in enumerate(fields)}}
        return RunLog(self.path, topics, self._metadata, self._attachments, self.closed, [],
                      channels=self._channels, read_back=False)

