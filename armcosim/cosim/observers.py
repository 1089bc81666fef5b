"""Observers, in libcosim's sense: what watches a run without changing it. The master hands every
observer the run's description (channels, metadata, attachments) and each flushed block of rows;
the MCAP logger (``mcaplog.McapLogWriter``) is one. Another one (a live plot, a CSV writer, a
check that stops a campaign early) is passed to ``master.run(observers=[...])``; the stepping
loop does not change.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Observer(Protocol):
    """What the master tells each observer of a run: channels, metadata, attachments, blocks of rows, and how the run
    ended."""
    def add_channel(self, topic: str, fields: list[str], schema_name: str,
                    metadata: dict[str, str] | None = None) -> object:
        """A log channel: ``topic`` ('/plant'), its fields in column order, a schema name, and
        what its fields are (``mcaplog.field_metadata``: causality, unit, variable)."""

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A named record of strings ('run' before the first step, 'result' after the last)."""

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        """A file that travels with the run (the scenario, its bases, the designs)."""

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """Rows of every channel for the log times ``times_ns`` (ns), one array per topic."""

    def close(self) -> None:
        """The run is over (completed or not): finish."""

    def abandon(self) -> None:
        """Closing failed (a full disk): give up without raising."""


class Observers:
    """Several observers as one: each call goes to each, in order (the MCAP logger first, so a
    full disk stops the run before anything else sees the block)."""

    def __init__(self, observers: list[Observer]):
        self.observers = list(observers)

    def add_channel(self, topic: str, fields: list[str], schema_name: str,
                    metadata: dict[str, str] | None = None) -> None:
        """Announce a channel to every observer."""
        for o in self.observers:
            o.add_channel(topic, fields, schema_name, metadata)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Hand a metadata record to every observer."""
        for o in self.observers:
            o.add_metadata(name, data)

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        """Hand an attachment to every observer."""
        for o in self.observers:
            o.add_attachment(name, data, media_type, log_time)

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """Hand a flushed block of rows to every observer."""
        for o in self.observers:
            o.write_block(times_ns, blocks)

    def close(self) -> None:
        """The run ended: every observer closes (the log writes its summary)."""
        for o in self.observers:
            o.close()

    def abandon(self) -> None:
        """The run did not start: every observer drops what it holds."""
        for o in self.observers:
            o.abandon()


class FoxgloveLayout:
    """An observer that writes the run's Foxglove layout (``scenario.layout``) beside its log when
    the run is over: the panels of the channels it was given, importable in Foxglove."""

    def __init__(self, scenario, path, keep=None):
        self.scenario, self.path, self.keep = scenario, path, keep  # keep: the log's mcaplog.LogSelection
        self.channels: dict[str, list[str]] = {}

    def add_channel(self, topic: str, fields: list[str], schema_name: str,
                    metadata: dict[str, str] | None = None) -> None:
        """Note the channel and its fields, for the layout's panels."""
        kept = self.keep.kept(topic.lstrip("/"), fields) if self.keep is not None else list(fields)
        if kept:  # the panels name only what the log file holds
            self.channels[topic.lstrip("/")] = kept

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Not in a layout."""

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        """Not in a layout."""

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """Not in a layout."""

    def close(self) -> None:
        """Write the Foxglove layout beside the log once the run is whole."""
        import json

        from ..filesystem.writes import write_text
        from ..scenario.layout import foxglove_layout

        if not self.channels:  # a log of no time series ([log] channels = []): nothing to lay out
            return
        write_text(self.path, json.dumps(foxglove_layout(self.scenario, self.channels), indent=1) + "\n")

    def abandon(self) -> None:
        """The log could not be closed: no layout for it."""
