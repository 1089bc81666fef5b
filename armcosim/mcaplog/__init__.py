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

The package keeps the writer and the reader apart: ``format`` (what both agree on), ``writer``,
``reader`` and ``memory`` (a log with no file); the names below are its public face.
"""

from .format import (
    CDR_HEADER,
    DO_STEP_SUFFIX,
    FIELDS_KEY,
    MAGIC,
    STEP_TIME_TOPIC,
    FieldInfo,
    LogSelection,
    field_metadata,
    schema_text,
)
from .memory import MemoryLog
from .reader import BASE_ATTACHMENT, RunLog, check_magic, read_log
from .writer import McapLogWriter, partial_name

__all__ = ["BASE_ATTACHMENT", "CDR_HEADER", "DO_STEP_SUFFIX", "FIELDS_KEY", "MAGIC", "STEP_TIME_TOPIC", "FieldInfo",
           "LogSelection", "McapLogWriter", "MemoryLog", "RunLog", "check_magic", "field_metadata", "partial_name",
           "read_log", "schema_text"]
