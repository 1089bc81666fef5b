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

import contextlib
import io
import json
import os
import secrets
import struct
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import lz4.frame
import numpy as np
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from .errors import ArmcosimError

MAGIC = b"\x89MCAP0\r\n"
CDR_HEADER = b"\x00\x01\x00\x00"  # little-endian plain CDR


@dataclass
class _Chan:
    id: int
    topic: str
    fields: tuple[str, ...]
    schema_id: int
    metadata: dict[str, str]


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


BASE_ATTACHMENT = "base:"  # attachment name prefix of the base scenarios a run's scenario builds on


@dataclass
class RunLog:
    """A log read back: per topic a dict of field -> array, plus times (s), metadata, attachments."""

    path: Path
    topics: dict[str, dict[str, np.ndarray]]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    complete: bool  # False: the file ends before its footer (run killed); data up to the last chunk
    problems: list[str] = field(default_factory=list)  # integrity: CRCs, truncation, summary mismatches
    derived: dict = field(default_factory=dict, repr=False, compare=False)  # what readers computed once
    channels: dict[str, dict[str, str]] = field(default_factory=dict)  # topic -> the channel's metadata
    read_back: bool = True  # False: kept in memory as the run wrote it (MemoryLog), the file not read

    def fields(self, topic: str) -> dict[str, FieldInfo]:
        """What each field of a channel is ({} when its channel does not describe its fields: a log
        written before channels carried ``armcosim.fields``, or one another tool wrote)."""
        raw = self.channels.get(topic, {}).get(FIELDS_KEY)
        if not raw:
            return {}
        try:
            return {name: FieldInfo(str(d["causality"]), str(d["unit"]), str(d["variable"]))
                    for name, d in json.loads(raw).items()}
        except (ValueError, TypeError, KeyError, AttributeError):
            return {}

    def outputs_in(self, unit: str) -> list[str] | None:
        """Every logged FMU output of this unit, as 'topic.field'; None when the log does not say
        what its fields are (then no check may assume it has none)."""
        described = {topic: self.fields(topic) for topic in self.topics}
        if not any(described.values()):
            return None
        return [f"{topic}.{name}" for topic, fields in described.items() for name, info in fields.items()
                if info.causality == "output" and info.unit == unit and name in self.topics[topic]]

    def signal(self, ref: str) -> np.ndarray:
        """``topic.field`` (topic without the leading slash)."""
        topic, field = ref.split(".", 1)
        try:
            return self.topics[topic][field]
        except KeyError:
            raise KeyError(f"{ref!r} is not in {self.path} (topics: {', '.join(self.topics)})") from None

    def time(self, topic: str) -> np.ndarray:
        try:
            return self.topics[topic]["time"]
        except KeyError:
            raise KeyError(f"channel /{topic} is not in {self.path} (topics: {', '.join(self.topics)})") from None

    @property
    def scenario_text(self) -> str | None:
        raw = self.attachments.get("scenario.toml")
        return raw.decode() if raw else None

    @property
    def scenario_bases(self) -> dict[str, str]:
        """The texts of the base scenarios the run's scenario builds on (name -> TOML)."""
        return {name[len(BASE_ATTACHMENT):]: raw.decode() for name, raw in self.attachments.items()
                if name.startswith(BASE_ATTACHMENT)}

    @property
    def info(self) -> dict[str, str]:
        return self.metadata.get("run", {})

    def __repr__(self) -> str:  # the dataclass's would print every array (8 kB in a notebook)
        n = max((d["time"].size for d in self.topics.values()), default=0)
        state = "complete" if self.complete and not self.problems else (
            f"{len(self.problems)} problems" if self.problems else "incomplete")
        return (f"RunLog({str(self.path)!r}, scenario={self.info.get('scenario', '?')!r}, topics={list(self.topics)}, "
                f"samples={n}, {state})")

    def to_pandas(self):
        """A pandas DataFrame: index ``time`` (s), one column per field named ``topic.field``;
        channels on other time bases are joined on time (NaN where one has no sample). The units,
        from the FMUs' modelDescriptions, are in ``df.attrs["units"]``."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("RunLog.to_pandas needs pandas: pip install 'armcosim[data]'") from None
        frames = [pd.DataFrame({f"{topic}.{name}": values for name, values in data.items() if name != "time"},
                               index=pd.Index(data["time"], name="time"))
                  for topic, data in self.topics.items()]
        same = all(f.index.equals(frames[0].index) for f in frames[1:])
        df = pd.concat(frames, axis=1, join="outer") if frames and not same else (
            pd.concat(frames, axis=1) if frames else pd.DataFrame(index=pd.Index([], name="time")))
        df.attrs["units"] = {f"{topic}.{name}": info.unit for topic in self.topics
                             for name, info in self.fields(topic).items() if name in self.topics[topic]}
        return df

    @property
    def design(self) -> dict:
        out = {}
        for name, raw in self.attachments.items():
            if name.startswith("design") and name.endswith(".json"):
                out[name[:-5]] = json.loads(raw)
        return out


FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc
DATA_END_SIZE = 1 + 8 + 4


def _end_problems(buf: bytes) -> tuple[bool, list[str]]:
    """(complete, problems) from the file's end: footer, closing magic and both section CRCs.

    The data-section CRC covers every byte before DataEnd (magic, header, metadata, attachments,
    chunks, indexes) and the summary CRC the rest, so any changed byte is found."""
    if len(buf) < 2 * len(MAGIC) + FOOTER_SIZE or not buf.endswith(MAGIC):
        return False, ["the file ends before its footer and closing magic (truncated: the run was killed, "
                       "the disk filled or the copy is incomplete)"]
    op, length, summary_start, _, summary_crc = struct.unpack_from("<BQQQI", buf, len(buf) - len(MAGIC) - FOOTER_SIZE)
    if op != Opcode.FOOTER or length != FOOTER_SIZE - 9:
        return False, ["the footer record is damaged"]
    end = len(buf) - len(MAGIC) - 4  # the summary CRC covers the summary and the footer up to the CRC
    if not len(MAGIC) + DATA_END_SIZE <= summary_start <= end:
        return False, [f"the footer's summary offset {summary_start} lies outside the file"]
    problems = []
    # MCAP lets a writer leave a CRC at 0 ("not computed"); armcosim computes every one, so a zero
    # means the log cannot be verified (an altered chunk whose CRC was zeroed would pass otherwise)
    if not summary_crc:
        problems.append("the summary section's CRC is 0 (not computed): the index and statistics cannot be verified")
    elif zlib.crc32(buf[summary_start:end]) != summary_crc:
        problems.append("the summary section's CRC does not match (the index or statistics were changed)")
    data_end = summary_start - DATA_END_SIZE
    if buf[data_end] != Opcode.DATA_END:
        problems.append("no DataEnd record where the footer says the data section ends")
    else:
        (data_crc,) = struct.unpack_from("<I", buf, data_end + 9)
        if not data_crc:
            problems.append("the data section's CRC is 0 (not computed): the log cannot be verified")
        elif zlib.crc32(buf[:data_end]) != data_crc:
            problems.append("the data section's CRC does not match: a byte of the log was changed")
    return True, problems


_READ = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.CHUNK: Chunk, Opcode.METADATA: Metadata,
         Opcode.ATTACHMENT: Attachment, Opcode.STATISTICS: Statistics}


def _records(buf: bytes):
    """The top-level records a reader needs, parsed by mcap's record classes; the rest (message
    indexes, chunk and attachment indexes) are stepped over by their length: every chunk is read
    whole anyway, and parsing the 40 000 index entries of a Fig. 10 log took longer than the data."""
    pos, n = len(MAGIC), len(buf)
    view = memoryview(buf)
    while pos + 9 <= n:
        op = buf[pos]
        end = pos + 9 + int.from_bytes(view[pos + 1:pos + 9], "little")
        if end > n:
            raise ValueError(f"the record at byte {pos} runs past the end of the file")
        if op in _READ:
            yield _READ[op].read(ReadDataStream(io.BytesIO(view[pos + 9:end])))
        if op == Opcode.FOOTER:
            return
        pos = end
    raise ValueError("the file ends inside its records")


def check_magic(path: Path, head: bytes | None = None) -> None:
    """An ArmcosimError naming ``path`` unless it begins as an MCAP file does (``head``: its first
    bytes, else read here): what every reader refuses before any other work."""
    if head is None:
        with open(path, "rb") as fh:
            head = fh.read(len(MAGIC))
    if head != MAGIC:
        raise ArmcosimError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")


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
        self._fields[topic.lstrip("/")] = list(fields)
        self._channels[topic.lstrip("/")] = dict(metadata or {})

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._metadata[name] = {k: str(v) for k, v in data.items()}

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain", log_time: int = 0) -> None:
        self._attachments[name] = bytes(data)

    def write_block(self, times_ns: np.ndarray, blocks: dict[str, np.ndarray]) -> None:
        n = int(times_ns.size)
        if not n:
            return
        self._times.append(np.ascontiguousarray(times_ns, dtype="<u8").copy())
        for topic, values in blocks.items():
            name = topic.lstrip("/")
            self._blocks.setdefault(name, []).append(
                np.array(values, dtype="<f8", copy=True).reshape(n, len(self._fields[name])))

    def close(self) -> None:
        self.closed = True

    def abandon(self) -> None:
        """The log could not be closed: nothing of it is judged from here."""

    def run_log(self) -> RunLog:
        """What was logged, as a RunLog (complete when the run closed its log)."""
        t = np.concatenate(self._times).astype(np.float64) * 1e-9 if self._times else np.zeros(0)
        topics = {}
        for topic, fields in self._fields.items():
            parts = self._blocks.get(topic)
            # one copy, field by field (each field's array contiguous, as read_log gives it)
            cols = np.concatenate(parts).T.copy() if parts else np.zeros((len(fields), 0))
            times = t if parts else np.zeros(0)
            topics[topic] = {"time": times, **{f: cols[i] for i, f in enumerate(fields)}}
        return RunLog(self.path, topics, self._metadata, self._attachments, self.closed, [],
                      channels=self._channels, read_back=False)


def read_log(path: str | Path) -> RunLog:
    """Read every message and check the file: CRCs of every chunk and of both sections, summary
    statistics against what was read. What is wrong goes to ``RunLog.problems``; a chunk whose CRC
    fails is left out (its values are not trusted); a file cut short is read up to its last
    complete chunk.

    Parameters
    ----------
    path : str or Path
        An MCAP log written by armcosim.

    Returns
    -------
    RunLog
        Signals by topic and field, metadata, attachments, completeness and the problems found.

    Raises
    ------
    ArmcosimError
        The file cannot be read or is not MCAP at all.
    """
    path = Path(path)
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise ArmcosimError(f"cannot read log {str(path)!r}: {exc.strerror}") from None
    check_magic(path, buf[:len(MAGIC)])
    complete, problems = _end_problems(buf)
    schemas: dict[int, tuple[str, ...]] = {}
    chan_fields: dict[int, tuple[str, tuple[str, ...]]] = {}
    chan_meta: dict[str, dict[str, str]] = {}
    data: dict[int, list[bytes]] = {}
    times: dict[int, list[np.ndarray]] = {}
    metadata, attachments = {}, {}
    statistics = None
    chunks = 0
    try:
        for rec in _records(buf):
            if isinstance(rec, Schema):
                fields = tuple(line.split()[1] for line in rec.data.decode().splitlines() if line.strip())
                schemas.setdefault(rec.id, fields)
            elif isinstance(rec, Channel):
                chan_fields.setdefault(rec.id, (rec.topic.lstrip("/"), schemas.get(rec.schema_id, ())))
                chan_meta.setdefault(rec.topic.lstrip("/"), dict(rec.metadata))
            elif isinstance(rec, Chunk):
                chunks += 1
                problem = _decode_chunk(rec, chan_fields, data, times)
                if problem:
                    problems.append(f"chunk {chunks} ({rec.message_start_time * 1e-9:.3f}–"
                                    f"{rec.message_end_time * 1e-9:.3f} s): {problem}; its messages are left out")
            elif isinstance(rec, Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                attachments[rec.name] = bytes(rec.data)
            elif isinstance(rec, Statistics):
                statistics = rec
    except Exception as exc:  # a file cut short or damaged ends in a bad record: keep what came before it
        if complete:
            problems.append(f"a record could not be read ({type(exc).__name__}: {exc})")
    topics = {}
    counts = {}
    for chan_id, (topic, fields) in chan_fields.items():
        if chan_id not in data:
            topics[topic] = {"time": np.zeros(0), **{f: np.zeros(0) for f in fields}}
            counts[chan_id] = 0
            continue
        raw = b"".join(data[chan_id])
        arr = np.frombuffer(raw, dtype="<f8").reshape(-1, len(fields)) if fields else np.zeros((0, 0))
        t = np.concatenate(times[chan_id]) * 1e-9
        counts[chan_id] = t.size
        topics[topic] = {"time": t, **{f: arr[:, i].copy() for i, f in enumerate(fields)}}
    if complete and statistics is None:
        problems.append("the summary has no statistics record")
    elif statistics is not None:
        if statistics.chunk_count != chunks:
            problems.append(f"the summary lists {statistics.chunk_count} chunks; the file holds {chunks}")
        for chan_id, n in sorted(statistics.channel_message_counts.items()):
            if counts.get(chan_id, 0) != n:
                topic = chan_fields.get(chan_id, (f"channel {chan_id}",))[0]
                problems.append(f"/{topic}: the summary counts {n} messages; {counts.get(chan_id, 0)} were read")
    return RunLog(path, topics, metadata, attachments, complete, problems, channels=chan_meta)


def _decode_chunk(chunk, chan_fields, data, times) -> str | None:
    """Decode a chunk's message records (runs of same-channel records sliced with numpy), or say
    why not: nothing of a chunk that fails its CRC or does not parse is kept."""
    try:
        if chunk.compression == "lz4":
            raw = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            raw = chunk.data
        elif chunk.compression == "zstd":
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        else:
            return f"unknown compression {chunk.compression!r}"
    except Exception as exc:
        return f"cannot be decompressed ({type(exc).__name__})"
    if len(raw) != chunk.uncompressed_size:
        return f"{len(raw)} bytes after decompression, {chunk.uncompressed_size} declared"
    if not chunk.uncompressed_crc:
        return "its CRC is 0 (not computed): its messages cannot be verified"
    if zlib.crc32(raw) != chunk.uncompressed_crc:
        return "CRC mismatch (the chunk was changed)"
    buf = np.frombuffer(raw, dtype=np.uint8)
    pos, n = 0, len(raw)
    new_times, new_data = [], []
    while pos + 9 <= n:
        op = raw[pos]
        length = int.from_bytes(raw[pos + 1:pos + 9], "little")
        if pos + 9 + length > n:
            return f"a record at byte {pos} runs past the chunk's end"
        if op != Opcode.MESSAGE:
            pos += 9 + length
            continue
        chan_id = int.from_bytes(raw[pos + 9:pos + 11], "little")
        fields = chan_fields.get(chan_id, ("", ()))[1]
        stride = 9 + length
        if length != 26 + 8 * len(fields):  # not what its channel's schema says: nothing here is trusted
            return f"a message of channel {chan_id} has {length} bytes, its schema says {26 + 8 * len(fields)}"
        rows = (n - pos) // stride
        block = buf[pos:pos + rows * stride].reshape(rows, stride)
        same = (block[:, 0] == op) & np.all(block[:, 1:11] == block[0, 1:11], axis=1)
        k = rows if same.all() else int(np.argmin(same))
        block = block[:k]
        new_times.append((chan_id, block[:, 15:23].copy().view("<u8").ravel().astype(np.float64)))
        new_data.append((chan_id, block[:, 35:].tobytes()))
        pos += k * stride
    if pos != n:
        return f"{n - pos} bytes at its end are not a whole record"
    for (chan_id, t), (_, values) in zip(new_times, new_data, strict=True):
        times.setdefault(chan_id, []).append(t)
        data.setdefault(chan_id, []).append(values)
    return None
