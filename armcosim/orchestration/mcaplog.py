"""Run logs in MCAP: one channel per source, one message per step, ROS 2 ``cdr`` encoding.

Each source (plant, controller, human, disturbance, ...) is a channel whose schema is a
``ros2msg`` text of float64 fields, so standard MCAP viewers decode and plot every field over log
time (= simulation time in ns). Messages are written in bulk: the master hands over blocks of
samples and the writer lays out a whole chunk's message records and message indexes with numpy,
then writes the chunk with the mcap library's record classes. Writing per message through
``mcap.Writer.add_message`` costs ≈ 3.5 µs, which alone would exceed the co-simulation's own cost.

Each flushed block is a complete, lz4-compressed chunk followed by its message indexes, so a run
killed half-way leaves a file that streaming readers read up to its last chunk; the summary and
footer are written on close. Metadata and attachments (scenario, design) come first for the same
reason.
"""

from __future__ import annotations

import json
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
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader

from ..errors import ArmcosimError

MAGIC = b"\x89MCAP0\r\n"
CDR_HEADER = b"\x00\x01\x00\x00"  # little-endian plain CDR


@dataclass
class _Chan:
    id: int
    topic: str
    fields: tuple[str, ...]
    schema_id: int


class McapLogWriter:
    """Bulk writer; ``add_channel`` first, then ``write_block`` per flush, then ``close``."""

    def __init__(self, path: str | Path, library: str = "armcosim"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._fh.write(MAGIC)
        self._write_record(Header(profile="", library=library))
        self._schemas: list[Schema] = []
        self._channels: dict[str, _Chan] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._start: int | None = None
        self._end = 0
        self.closed = False

    def _write_record(self, record) -> tuple[int, int]:
        b = RecordBuilder()
        record.write(b)
        data = b.end()
        offset = self._fh.tell()
        self._fh.write(data)
        return offset, len(data)

    def add_channel(self, topic: str, fields: list[str], schema_name: str) -> str:
        schema = Schema(id=len(self._schemas) + 1, name=schema_name, encoding="ros2msg",
                        data="\n".join(f"float64 {f}" for f in fields).encode())
        self._schemas.append(schema)
        self._write_record(schema)
        chan = _Chan(len(self._channels) + 1, topic, tuple(fields), schema.id)
        self._channels[topic] = chan
        self._counts[chan.id] = 0
        self._write_record(Channel(id=chan.id, topic=topic, message_encoding="cdr", schema_id=schema.id,
                                   metadata={}))
        return topic

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, length = self._write_record(Metadata(name=name, metadata={k: str(v) for k, v in data.items()}))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        now = time.time_ns()
        rec = Attachment(log_time=log_time, create_time=now, name=name, media_type=media_type, data=data)
        offset, length = self._write_record(rec)
        self._attachment_indexes.append(AttachmentIndex(offset=offset, length=length, log_time=log_time,
                                                        create_time=now, data_size=len(data), name=name,
                                                        media_type=media_type))

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        """One chunk: for each channel, rows of ``blocks[topic]`` (n x fields) at ``times_ns``."""
        n = int(times_ns.size)
        if n == 0:
            return
        times = np.ascontiguousarray(times_ns, dtype="<u8")
        parts, indexes = [], []
        offset = 0
        for topic, values in blocks.items():
            chan = self._channels[topic]
            values = np.ascontiguousarray(values, dtype="<f8").reshape(n, len(chan.fields))
            payload = 4 + 8 * len(chan.fields)
            rec_len = 2 + 4 + 8 + 8 + payload
            dt = np.dtype([("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("seq", "<u4"), ("log", "<u8"),
                           ("pub", "<u8"), ("hdr", "V4"), ("val", "<f8", (len(chan.fields),))])
            rec = np.zeros(n, dtype=dt)
            rec["op"] = int(Opcode.MESSAGE)
            rec["len"] = rec_len
            rec["chan"] = chan.id
            rec["log"] = times
            rec["pub"] = times
            rec["hdr"] = np.frombuffer(CDR_HEADER * n, dtype="V4")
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
        self._fh.write(chunk)
        index_start = self._fh.tell()
        index_offsets = {}
        for chan_id, idx in indexes:
            index_offsets[chan_id] = self._fh.tell()
            body = idx.tobytes()
            head = np.zeros(1, dtype=[("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("rl", "<u4")])
            head["op"], head["len"] = int(Opcode.MESSAGE_INDEX), 6 + len(body)
            head["chan"], head["rl"] = chan_id, len(body)
            self._fh.write(head.tobytes())
            self._fh.write(body)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=len(chunk), message_index_offsets=index_offsets,
            message_index_length=self._fh.tell() - index_start, compression="lz4",
            compressed_size=len(compressed), uncompressed_size=len(records)))
        self._fh.flush()

    def close(self) -> None:
        if self.closed:
            return
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._fh.tell()
        for s in self._schemas:
            self._write_record(s)
        for c in self._channels.values():
            self._write_record(Channel(id=c.id, topic=c.topic, message_encoding="cdr", schema_id=c.schema_id,
                                       metadata={}))
        self._write_record(Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start or 0, message_end_time=self._end,
            channel_message_counts=dict(self._counts)))
        for rec in [*self._chunk_indexes, *self._attachment_indexes, *self._metadata_indexes]:
            self._write_record(rec)
        self._write_record(Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0))
        self._fh.write(MAGIC)
        self._fh.close()
        self.closed = True


@dataclass
class RunLog:
    """A log read back: per topic a dict of field -> array, plus times (s), metadata, attachments."""

    path: Path
    topics: dict[str, dict[str, np.ndarray]]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    complete: bool  # False: the file ends before its footer (run killed); data up to the last chunk

    def signal(self, ref: str) -> np.ndarray:
        """``topic.field`` (topic without the leading slash)."""
        topic, field = ref.split(".", 1)
        try:
            return self.topics[topic][field]
        except KeyError:
            raise KeyError(f"{ref!r} is not in {self.path} (topics: {', '.join(self.topics)})") from None

    def time(self, topic: str) -> np.ndarray:
        return self.topics[topic]["time"]

    @property
    def scenario_text(self) -> str | None:
        raw = self.attachments.get("scenario.toml")
        return raw.decode() if raw else None

    @property
    def info(self) -> dict[str, str]:
        return self.metadata.get("run", {})

    @property
    def design(self) -> dict:
        out = {}
        for name, raw in self.attachments.items():
            if name.startswith("design") and name.endswith(".json"):
                out[name[:-5]] = json.loads(raw)
        return out


def read_log(path: str | Path) -> RunLog:
    """Read every message; a file cut short is read up to its last complete chunk."""
    path = Path(path)
    schemas: dict[int, tuple[str, ...]] = {}
    chan_fields: dict[int, tuple[str, tuple[str, ...]]] = {}
    data: dict[int, list[bytes]] = {}
    times: dict[int, list[np.ndarray]] = {}
    metadata, attachments = {}, {}
    complete = False
    records_read = 0
    with open(path, "rb") as fh:
        reader = StreamReader(fh, skip_magic=False, emit_chunks=True)
        try:
            for rec in reader.records:
                records_read += 1
                if isinstance(rec, Schema):
                    fields = tuple(line.split()[1] for line in rec.data.decode().splitlines() if line.strip())
                    schemas[rec.id] = fields
                elif isinstance(rec, Channel):
                    chan_fields[rec.id] = (rec.topic.lstrip("/"), schemas.get(rec.schema_id, ()))
                elif isinstance(rec, Chunk):
                    _decode_chunk(rec, chan_fields, data, times)
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Attachment):
                    attachments[rec.name] = bytes(rec.data)
                elif isinstance(rec, Footer):
                    complete = True
        except Exception as exc:  # a file cut short ends in a partial record: keep what came before it
            if records_read == 0:
                raise ArmcosimError(f"{path} is not an MCAP file: {exc}") from None
    topics = {}
    for chan_id, (topic, fields) in chan_fields.items():
        if chan_id not in data:
            topics[topic] = {"time": np.zeros(0), **{f: np.zeros(0) for f in fields}}
            continue
        raw = b"".join(data[chan_id])
        arr = np.frombuffer(raw, dtype="<f8").reshape(-1, len(fields)) if fields else np.zeros((0, 0))
        t = np.concatenate(times[chan_id]) * 1e-9
        topics[topic] = {"time": t, **{f: arr[:, i].copy() for i, f in enumerate(fields)}}
    return RunLog(path, topics, metadata, attachments, complete)


def _decode_chunk(chunk, chan_fields, data, times) -> None:
    """Decode a chunk's message records; runs of same-channel records are sliced with numpy."""
    if chunk.compression == "lz4":
        raw = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        raw = chunk.data
    else:
        import zstandard

        raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    buf = np.frombuffer(raw, dtype=np.uint8)
    pos, n = 0, len(raw)
    while pos + 9 <= n:
        op = raw[pos]
        length = int.from_bytes(raw[pos + 1:pos + 9], "little")
        if op != Opcode.MESSAGE:
            pos += 9 + length
            continue
        chan_id = int.from_bytes(raw[pos + 9:pos + 11], "little")
        fields = chan_fields.get(chan_id, ("", ()))[1]
        stride = 9 + length
        if length != 26 + 8 * len(fields):  # not one of ours: skip it
            pos += stride
            continue
        rows = (n - pos) // stride
        block = buf[pos:pos + rows * stride].reshape(rows, stride)
        same = (block[:, 0] == op) & np.all(block[:, 1:11] == block[0, 1:11], axis=1)
        k = rows if same.all() else int(np.argmin(same))
        block = block[:k]
        times.setdefault(chan_id, []).append(block[:, 15:23].copy().view("<u8").ravel().astype(np.float64))
        data.setdefault(chan_id, []).append(block[:, 35:].tobytes())
        pos += k * stride
