"""A run served live over Foxglove's WebSocket protocol (``foxglove.websocket.v1``, which
foxglove-sdk's server names ``foxglove.sdk.v1``: the same messages), through the ``foxglove-sdk``
package: the same channels, schemas (ros2msg) and CDR messages as the MCAP log,
with the simulated time as each message's log time, so a Foxglove layout made for the log shows
the live run too.

The stepping loop hands over the rows it has just computed every few milliseconds of a paced run;
every ``every``-th step is sent (``LIVE_RATE`` Hz by default: what a plot panel redraws smoothly,
and 6 channels of it are a few hundred kB/s). The SDK's server runs in its own (Rust) threads and
queues a bounded backlog per client, dropping the oldest messages of a slow one, so a client that
connects late, lags or drops out never stalls the run.
"""

from __future__ import annotations

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import CDR_HEADER, FIELDS_KEY, schema_text

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765  # Foxglove's default port; localhost unless a host is named
LIVE_RATE = 100.0  # Hz: messages per second per channel sent to the viewer


def address(text: str) -> tuple[str, int]:
    """'[HOST:]PORT' -> (host, port); a bare port binds to localhost only."""
    host, sep, port = str(text).rpartition(":")
    host = host.strip("[]") if sep else DEFAULT_HOST
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 < number < 65536 or (sep and not host):
        raise ArmcosimError(f"--live {text!r}: use [HOST:]PORT with a port in 1..65535 (default "
                            f"{DEFAULT_HOST}:{DEFAULT_PORT}; a bare port binds to {DEFAULT_HOST} only)")
    return host, number


class LiveView:
    """An observer (``cosim.observers``) that mirrors the log's channels on a Foxglove WebSocket
    server and sends the rows the loop hands to :meth:`publish`."""

    def __init__(self, where: str, step: float, rate: float = LIVE_RATE):
        try:
            import foxglove
        except ImportError:
            raise ArmcosimError("--live needs the foxglove-sdk package: pip install 'armcosim[live]'") from None
        self.host, self.port = address(where)
        self._foxglove = foxglove
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name="armcosim", host=self.host, port=self.port,
                                                 context=self._context)
        except Exception as exc:  # the SDK raises its own error types: a port in use, a host not here
            raise ArmcosimError(f"--live {self.host}:{self.port}: cannot serve there "
                                f"({' '.join(str(exc).split())[:200]})") from None
        self.port = self._server.port  # the one bound (port 0 asks the system for a free one)
        self.every = max(1, round(1.0 / (rate * step)))
        self._channels: dict[str, object] = {}

    def add_channel(self, topic: str, fields: list[str], schema_name: str,
                    metadata: dict[str, str] | None = None) -> None:
        """Announce the channel to the live viewer (Foxglove), with its fields."""
        fg = self._foxglove
        schema = fg.Schema(name=schema_name, encoding="ros2msg",
                           data=schema_text(fields, (metadata or {}).get(FIELDS_KEY)).encode())
        self._channels[topic] = fg.Channel(topic, schema=schema, message_encoding="cdr", context=self._context,
                                           metadata=dict(metadata or {}))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Not sent: the live protocol has no metadata (the log keeps it)."""

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        """Not sent: the live protocol has no attachments (the log keeps them)."""

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """Nothing: the rows went out as they were computed (:meth:`publish`)."""

    def publish(self, first_step: int, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """Rows just computed, from step ``first_step``: every ``every``-th step is sent."""
        keep = np.flatnonzero((first_step + np.arange(times_ns.size)) % self.every == 0)
        if not keep.size:
            return
        for topic, values in blocks.items():
            channel = self._channels.get(topic)
            if channel is None:
                continue
            rows = np.ascontiguousarray(values[keep], dtype="<f8")
            for t, row in zip(times_ns[keep], rows, strict=True):
                channel.log(CDR_HEADER + row.tobytes(), log_time=int(t))

    def close(self) -> None:
        """The run ended: stop serving."""
        for channel in self._channels.values():
            channel.close()
        self._server.stop()

    def abandon(self) -> None:
        """The run did not start: stop serving."""
        self.close()
