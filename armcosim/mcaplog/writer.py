"""Writing a run log: the bulk MCAP writer (McapLogWriter) and what keeps a log whole on a full disk
(the reserve) and in a long run (the chunk-index spill file)."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import struct
import tempfile
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import lz4.frame
import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from .format import CDR_HEADER, FIELDS_KEY, MAGIC, LogSelection, schema_text


@dataclass
class _Chan:
    id: int
    topic: str
    fields: tuple[str, ...]
    schema_id: int
    metadata: dict[str, str]



SPILL_AFTER = 1 << 20  # bytes of chunk indexes kept in memory before they go to the spill file
RESERVE_BASE = 64 << 10  # bytes held for the records a full disk must still take (metadata, summary, footer)
RESERVE_PER_CHUNK = 256  # and per chunk written: its index in the summary (about 150 bytes for 5 channels)


def partial_name(path: Path) -> str:
    """The glob of the names a log at ``path`` has while it is written (``.NAME.PID-TOKEN.part``)."""
    return f".{Path(path).name}.*.part"


class McapLogWriter:
    """Bulk writer; ``add_channel`` first, then ``write_block`` per flush, then ``close``.

    The log is written like every other artefact: under a name of its own beside ``path``
    (``.NAME.PID-TOKEN.part``, created exclusively, so no link is followed and no other run's file
    is shared), renamed to ``path`` when closed (a link at ``path`` is replaced, never written
    through). Two runs into one name each write a whole log: the one that ends last owns the name.
    A process killed mid-run leaves its ``.part`` file, readable up to its last chunk."""

    def __init__(self, path: str | Path, library: str = "armcosim", keep: LogSelection | None = None):
        self.path = Path(path)
        self.keep = keep or LogSelection()
        self._kept_cols: dict[str, list[int] | None] = {}  # topic -> the columns written (None: all)
        self._rows_seen = 0  # rows handed to write_block so far (what ``keep.every`` counts)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(f".{self.path.name}.{os.getpid()}-{secrets.token_hex(4)}.part")
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
        # unbuffered: a full disk shows at the write itself
        self._fh = os.fdopen(os.open(self.partial, flags, 0o644), "wb", buffering=0)
        try:
            self._begin(library)
        except BaseException:  # not even begun (a full disk): no torso is left
            self._fh.close()
            self.partial.unlink(missing_ok=True)
            raise

    def _begin(self, library: str) -> None:
        self._crc = 0  # CRC-32 of the data section so far (MCAP DataEnd.data_section_crc)
        self._schemas: list[Schema] = []
        self._channels: dict[str, _Chan] = {}
        # the chunk indexes, serialised as they come, wait for the summary: in memory up to a
        # megabyte (about 8000 chunks: two hours simulated), then in a spill file beside the log
        # (unlinked at once): a long run's memory does not grow with its duration
        self._chunk_spill = tempfile.SpooledTemporaryFile(max_size=SPILL_AFTER, dir=self.path.parent)
        # room held on the log's file system for what a full disk must still let through: the
        # result record, the summary and the footer. It grows with the chunk indexes the summary
        # will hold and is given back when a block does not fit, and at close
        self._reserve = tempfile.TemporaryFile(dir=self.path.parent)
        self._reserved = 0
        self._chunk_count = 0
        self._last_index: tuple[int, int] | None = None  # (spill position, chunk offset) of the last
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._templates: dict[tuple[int, int], tuple[np.ndarray, int]] = {}
        self._start: int | None = None
        self._end = 0
        self.closed = self.discarded = False
        self._out(MAGIC)
        self._write_record(Header(profile="", library=library))

    def _out(self, data: bytes) -> None:
        self._crc = zlib.crc32(data, self._crc)
        _write_all(self._fh, data)

    def _write_record(self, record) -> tuple[int, int]:
        b = RecordBuilder()
        record.write(b)
        data = b.end()
        offset = self._fh.tell()
        self._out(data)
        return offset, len(data)

    def add_channel(self, topic: str, fields: list[str], schema_name: str,
                    metadata: dict[str, str] | None = None) -> str:
        """A channel; ``metadata`` describes its fields (see :func:`field_metadata`). Only the
        fields ``keep`` selects are written; a channel with none is not written at all."""
        cols = self.keep.columns(topic.lstrip("/"), fields)
        self._kept_cols[topic] = None if cols is None else cols
        if cols is not None:
            if not cols:
                return topic
            fields = [fields[i] for i in cols]
            if metadata and FIELDS_KEY in metadata:
                described = json.loads(metadata[FIELDS_KEY])
                metadata = {**metadata, FIELDS_KEY: json.dumps({f: described[f] for f in fields if f in described})}
        schema = Schema(id=len(self._schemas) + 1, name=schema_name, encoding="ros2msg",
                        data=schema_text(fields, (metadata or {}).get(FIELDS_KEY)).encode())
        self._schemas.append(schema)
        self._write_record(schema)
        chan = _Chan(len(self._channels) + 1, topic, tuple(fields), schema.id, dict(metadata or {}))
        self._channels[topic] = chan
        self._counts[chan.id] = 0
        self._write_record(Channel(id=chan.id, topic=topic, message_encoding="cdr", schema_id=schema.id,
                                   metadata=chan.metadata))
        return topic

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record, written at once (before the data, so a cut log keeps it)."""
        offset, length = self._write_record(Metadata(name=name, metadata={k: str(v) for k, v in data.items()}))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        """An attachment (scenario, design), written at once for the same reason."""
        now = time.time_ns()
        rec = Attachment(log_time=log_time, create_time=now, name=name, media_type=media_type, data=data)
        offset, length = self._write_record(rec)
        self._attachment_indexes.append(AttachmentIndex(offset=offset, length=length, log_time=log_time,
                                                        create_time=now, data_size=len(data), name=name,
                                                        media_type=media_type))

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """One chunk: for each channel, rows of ``blocks[topic]`` (n x fields) at ``times_ns``.

        All or nothing: when the disk refuses it (full, read-only), the file is cut back to the end
        of the previous chunk, so that ``close`` can still write a valid summary and footer."""
        times_ns, blocks = self._selected(times_ns, blocks)
        if not times_ns.size or not blocks:  # nothing kept ([log] channels = []): no chunk, not an empty one
            return
        good, crc, counts = self._fh.tell(), self._crc, dict(self._counts)
        span = (self._start, self._end)
        try:
            self._write_block(times_ns, blocks)
            self._hold_reserve()
        except OSError:
            self._release_reserve()
            self._fh.truncate(good)
            self._fh.seek(good)
            self._crc, self._counts, (self._start, self._end) = crc, counts, span
            if self._last_index and self._last_index[1] >= good:  # its chunk is gone: so is its index
                self._chunk_spill.seek(self._last_index[0])
                self._chunk_spill.truncate()
                self._chunk_count -= 1
                self._last_index = None
            raise

    def _selected(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]):
        """The rows (every ``keep.every``-th step, counted from the first) and columns ``keep`` selects."""
        n = int(times_ns.size)
        rows = slice(None)
        if self.keep.every > 1:
            rows = np.flatnonzero((self._rows_seen + np.arange(n)) % self.keep.every == 0)
        self._rows_seen += n
        out = {}
        for topic, values in blocks.items():
            cols = self._kept_cols.get(topic)
            if cols is None:
                out[topic] = values[rows]
            elif cols:
                out[topic] = np.asarray(values)[rows][:, cols]
        return times_ns[rows], out

    def _hold_reserve(self) -> None:
        """Keep room for the summary: the bytes its indexes will take so far, and some to spare."""
        if self._reserve is None:
            return
        need = RESERVE_BASE + RESERVE_PER_CHUNK * self._chunk_count
        if need <= self._reserved:
            return
        grow = max(need - self._reserved, RESERVE_BASE)
        try:
            self._reserve.seek(self._reserved)
            _write_all(self._reserve, bytes(grow))
            self._reserve.flush()
            self._reserved += grow
        except OSError:  # no room even for that: what is held stays held, and the block will not fit
            self._reserve.truncate(self._reserved)

    def _release_reserve(self) -> None:
        if self._reserve is not None:
            self._reserve.close()
            self._reserve = None

    def _records(self, chan: _Chan, n: int) -> tuple[np.ndarray, int]:
        """The Message records of ``n`` messages on ``chan`` as one structured array, its constant
        fields (opcode, length, channel, CDR header) filled once and the array kept for the next
        block of the same size: a block then only writes its times and values."""
        key = (chan.id, n)
        if key not in self._templates:
            payload = 4 + 8 * len(chan.fields)
            rec_len = 2 + 4 + 8 + 8 + payload
            dt = np.dtype([("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("seq", "<u4"), ("log", "<u8"),
                           ("pub", "<u8"), ("hdr", "V4"), ("val", "<f8", (len(chan.fields),))])
            rec = np.zeros(n, dtype=dt)
            rec["op"] = int(Opcode.MESSAGE)
            rec["len"] = rec_len
            rec["chan"] = chan.id
            rec["hdr"] = np.frombuffer(CDR_HEADER * n, dtype="V4")
            self._templates = {k: v for k, v in self._templates.items() if k[1] == n}  # one block size kept
            self._templates[key] = (rec, rec_len)
        return self._templates[key]

    def _write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        n = int(times_ns.size)
        if n == 0:
            return
        times = np.ascontiguousarray(times_ns, dtype="<u8")
        parts, indexes = [], []
        offset = 0
        for topic, values in blocks.items():
            chan = self._channels[topic]
            values = np.ascontiguousarray(values, dtype="<f8").reshape(n, len(chan.fields))
            rec, rec_len = self._records(chan, n)
            rec["log"] = times
            rec["pub"] = times
            rec["val"] = values
            parts.append(rec.tobytes())
            idx = np.empty((n, 2), dtype="<u8")
            idx[:, 0] = times
            idx[:, 1] = offset + np.arange(n, dtype=np.uint64) * (9 + rec_len)
            indexes.append((chan.id, idx))
            offset += n * (9 + rec_len)
            self._counts[chan.id] += n
        records = b"".join(parts)
        compressed = lz4.frame.compress(records)
        start, end = int(times[0]), int(times[-1])
        self._start = start if self._start is None else min(self._start, start)
        self._end = max(self._end, end)
        chunk_offset = self._fh.tell()
        b = RecordBuilder()
        b.start_record(Opcode.CHUNK)
        b.write8(start)
        b.write8(end)
        b.write8(len(records))
        b.write4(zlib.crc32(records))
        b.write_prefixed_string("lz4")
        b.write8(len(compressed))
        b.write(compressed)
        b.finish_record()
        chunk = b.end()
        self._out(chunk)
        index_start = self._fh.tell()
        index_offsets = {}
        for chan_id, idx in indexes:
            index_offsets[chan_id] = self._fh.tell()
            body = idx.tobytes()
            head = np.zeros(1, dtype=[("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("rl", "<u4")])
            head["op"], head["len"] = int(Opcode.MESSAGE_INDEX), 6 + len(body)
            head["chan"], head["rl"] = chan_id, len(body)
            self._out(head.tobytes())
            self._out(body)
        index = RecordBuilder()
        ChunkIndex(message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
                   chunk_length=len(chunk), message_index_offsets=index_offsets,
                   message_index_length=self._fh.tell() - index_start, compression="lz4",
                   compressed_size=len(compressed), uncompressed_size=len(records)).write(index)
        self._last_index = (self._chunk_spill.tell(), chunk_offset)
        self._chunk_spill.write(index.end())
        self._chunk_count += 1

    def close(self) -> None:
        """DataEnd with the data section's CRC, the summary, and a footer with the summary's CRC:
        a reader can then tell any changed byte from a good log."""
        if self.closed:
            return
        self._release_reserve()
        data_end = self._fh.tell()
        try:
            self._close_at(data_end)
        except OSError:
            self._fh.truncate(data_end)  # no half summary: a file that says it is truncated
            self.abandon()
            raise
        os.replace(self.partial, self.path)  # whole: under its name

    def _close_at(self, data_end: int) -> None:
        self._write_record(DataEnd(data_section_crc=self._crc))
        summary_start = self._fh.tell()
        summary = RecordBuilder()
        for s in self._schemas:
            s.write(summary)
        for c in self._channels.values():
            Channel(id=c.id, topic=c.topic, message_encoding="cdr", schema_id=c.schema_id,
                    metadata=c.metadata).write(summary)
        Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=self._chunk_count,
            message_start_time=self._start or 0, message_end_time=self._end,
            channel_message_counts=dict(self._counts)).write(summary)
        crc = 0
        for part in self._summary_parts(summary.end()):
            crc = zlib.crc32(part, crc)
            _write_all(self._fh, part)
        footer = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, 0)
        _write_all(self._fh, footer + struct.pack("<I", zlib.crc32(footer, crc)) + MAGIC)
        self._fh.close()
        self._chunk_spill.close()
        self.closed = True

    def _summary_parts(self, head: bytes):
        """The summary section piece by piece: schemas, channels and statistics, the chunk indexes
        from the spill file a megabyte at a time, then the attachment and metadata indexes."""
        yield head
        self._chunk_spill.seek(0)
        while piece := self._chunk_spill.read(1 << 20):
            yield piece
        tail = RecordBuilder()
        for rec in [*self._attachment_indexes, *self._metadata_indexes]:
            rec.write(tail)
        yield tail.end()

    def abandon(self) -> None:
        """Close without a summary (when even that cannot be written): the file, under its name,
        stays readable up to its last complete chunk, and readers report it as truncated."""
        if self._close_files():
            with contextlib.suppress(OSError):
                os.replace(self.partial, self.path)

    def discard(self) -> None:
        """Close and remove what was written (a run that never started): ``path`` is not touched."""
        self._close_files()
        with contextlib.suppress(OSError):
            self.partial.unlink()
        self.discarded = True

    def _close_files(self) -> bool:
        """Close the log, its spill file and its reserve without a summary; False if already closed."""
        self._release_reserve()
        if self.closed:
            return False
        self._fh.close()
        self._chunk_spill.close()
        self.closed = True
        return True


def _write_all(fh, data: bytes) -> None:
    """An unbuffered write may write less than asked; the rest, or an OSError, follows."""
    view = memoryview(data)
    while view:
        n = fh.write(view)
        if n is None or n <= 0:
            raise OSError(28, "No space left on device")
        view = view[n:]

