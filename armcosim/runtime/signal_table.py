"""The signal table an ArmSignal FMU plays: the master's own tabulation of a scenario's injected
signals, noise and event switching, one column per signal, one row per communication step.

A little-endian binary file (``resources/signals.bin`` in the FMU): the 8-byte magic ``ACSTAB1``
and a NUL, the row and column counts as uint64, the row spacing as float64, then the rows of float64
values. The C twin reads the same layout (``fmus/ArmSignal/native/model.c``).
"""

from __future__ import annotations

import struct

import numpy as np

MAGIC = b"ACSTAB1\0"
HEADER = struct.Struct("<8sQQd")
FILE_NAME = "signals.bin"


def encode(values: np.ndarray, step: float) -> bytes:
    """The file's bytes for a (rows, columns) array sampled every ``step`` seconds."""
    values = np.ascontiguousarray(values, dtype="<f8")
    if values.ndim != 2:
        raise ValueError(f"a signal table has rows and columns, not shape {values.shape}")
    return HEADER.pack(MAGIC, values.shape[0], values.shape[1], float(step)) + values.tobytes()


def decode(data: bytes) -> tuple[np.ndarray, float]:
    """(values, step) of a file's bytes; a clear ValueError for anything else."""
    if len(data) < HEADER.size:
        raise ValueError(f"a signal table has a {HEADER.size}-byte header; this file has {len(data)} bytes")
    magic, rows, cols, step = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError("not an armcosim signal table (no ACSTAB1 header)")
    if len(data) != HEADER.size + 8 * rows * cols:
        raise ValueError(f"the header says {rows} x {cols} values; the file holds {len(data) - HEADER.size} bytes")
    if not step > 0:
        raise ValueError(f"row spacing {step}: must be > 0")
    return np.frombuffer(data, dtype="<f8", offset=HEADER.size).reshape(rows, cols), step


def row_index(t: float, step: float) -> int:
    """The row whose interval [k·step, (k+1)·step) holds t (a millionth of a row early counts)."""
    return int(np.floor(t / step + 1e-6))
