"""Reading a run log back (read_log -> RunLog), every CRC and the summary checked, a log cut short
read up to its last whole chunk with its problems listed."""

from __future__ import annotations

import io
import json
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Metadata,
    Schema,
    Statistics,
)

from ..errors import ArmcosimError
from .format import FIELDS_KEY, MAGIC, FieldInfo

TOPIC_NAME = re.compile(r"^/[^./]+$")  # what a channel of an armcosim log is named: /plant, /controller, ...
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
        """A topic's sample times, in s."""
        try:
            return self.topics[topic]["time"]
        except KeyError:
            raise KeyError(f"channel /{topic} is not in {self.path} (topics: {', '.join(self.topics)})") from None

    @property
    def scenario_text(self) -> str | None:
        """The scenario TOML the run was made from (its attachment), or None."""
        raw = self.attachments.get("scenario.toml")
        return raw.decode() if raw else None

    @property
    def scenario_bases(self) -> dict[str, str]:
        """The texts of the base scenarios the run's scenario builds on (name -> TOML)."""
        return {name[len(BASE_ATTACHMENT):]: raw.decode() for name, raw in self.attachments.items()
                if name.startswith(BASE_ATTACHMENT)}

    @property
    def info(self) -> dict[str, str]:
        """The run's own metadata record (versions, seed, kinds)."""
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
        """The controller design the run used (its attachment), or {} when none is carried."""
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
    damaged: set[int] = set()  # channels whose record names no topic armcosim writes
    try:
        for rec in _records(buf):
            if isinstance(rec, Schema):
                fields = tuple(line.split()[1] for line in rec.data.decode().splitlines() if line.strip())
                schemas.setdefault(rec.id, fields)
            elif isinstance(rec, Channel):
                if rec.id not in chan_fields and not TOPIC_NAME.match(rec.topic):
                    # a damaged record (a flipped bit made '/controller' '.controller'): the
                    # channel's messages are read past, not taken for a topic of that name
                    problems.append(f"channel {rec.id}: topic {rec.topic!r} is not one armcosim writes (/name, "
                                    "no dot); its messages are left out")
                    damaged.add(rec.id)
                chan_fields.setdefault(rec.id, (rec.topic.lstrip("/"), schemas.get(rec.schema_id, ())))
                if rec.id not in damaged:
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
        if chan_id in damaged:
            continue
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
