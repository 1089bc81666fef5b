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

    def __init__(self, path: str | Path, rows: int = 1024):
        """``rows``: the rows the run will log (its steps), so that each channel's table is made
        once at its full size; a run that logs more grows it."""
        self.path = Path(path)
        self._fields: dict[str, list[str]] = {}
        self._channels: dict[str, dict[str, str]] = {}
        self._capacity = max(1, int(rows))
        self._filled = 0  # rows kept so far
        self._times = np.zeros(self._capacity, dtype="<u8")
        self._columns: dict[str, np.ndarray] = {}  # topic -> fields x capacity, C order: a field's row is contiguous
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
        start, end = self._filled, self._filled + n
        if end > self._capacity:
            self._grow(max(end, 2 * self._capacity))
        self._times[start:end] = times_ns
        for topic, values in blocks.items():
            name = topic.lstrip("/")
            # kept field by field (transposed) into the run's table: the block's one copy is also
            # the layout run_log hands out, which then copies nothing
            table = self._columns.get(name)
            if table is None:
                table = self._columns[name] = np.zeros((len(self._fields[name]), self._capacity))
            table[:, start:end] = np.asarray(values, dtype="<f8").reshape(n, len(self._fields[name])).T
        self._filled = end

    def _grow(self, capacity: int) -> None:
        """Room for ``capacity`` rows (a run that logs more rows than it said)."""
        times = np.zeros(capacity, dtype="<u8")
        times[:self._filled] = self._times[:self._filled]
        self._times = times
        for name, table in self._columns.items():
            wider = np.zeros((table.shape[0], capacity))
            wider[:, :self._filled] = table[:, :self._filled]
            self._columns[name] = wider
        self._capacity = capacity

    def close(self) -> None:
        """The run ended: the log is whole."""
        self.closed = True

    def abandon(self) -> None:
        """The log could not be closed: nothing of it is judged from here."""

    def run_log(self) -> RunLog:
        """What was logged, as a RunLog (complete when the run closed its log)."""
        n = self._filled
        t = self._times[:n].astype(np.float64) * 1e-9
        topics = {}
        for topic, fields in self._fields.items():
            table = self._columns.get(topic)
            if table is None:  # a channel no block wrote to
                topics[topic] = {"time": np.zeros(0), **{f: np.zeros(0) for f in fields}}
                continue
            # each field's array contiguous, as read_log gives it (a view of the run's table)
            topics[topic] = {"time": t, **{f: table[i, :n] for i, f in enumerate(fields)}}
        return RunLog(self.path, topics, self._metadata, self._attachments, self.closed, [],
                      channels=self._channels, read_back=False)

