"""A log's data out as a table: CSV with a units row, Parquet with the units in its schema.

Columns are ``time`` and one per field, named ``topic.field`` as everywhere else in armcosim
(``check``, ``[report]``, ``plot``). Each field's unit is the FMU's, from the channel's
``armcosim.fields`` metadata (its modelDescription); a field a log does not describe has none.
Channels that share their time base (every channel armcosim writes) are side by side; others are
joined on time, with blanks where a channel has no sample.
"""

from __future__ import annotations

import contextlib
import csv
import fnmatch
import re
from pathlib import Path

import numpy as np

from ..errors import ArmcosimError
from ..filesystem.writes import replacing
from ..mcaplog import RunLog

FORMATS = (".csv", ".parquet")


def columns(log: RunLog, patterns: list[str] | None = None) -> list[str]:
    """The ``topic.field`` names selected: all, or those matching a pattern (``plant``,
    ``plant.*``, ``controller.u``); an error naming a pattern that matches nothing."""
    every = [f"{topic}.{name}" for topic, data in log.topics.items() for name in data if name != "time"]
    if not patterns:
        return every
    chosen: list[str] = []
    for pattern in patterns:
        if not pattern:
            raise ArmcosimError("--channels: an empty name selects nothing (give TOPIC or TOPIC.FIELD)")
        found = [c for c in every if fnmatch.fnmatchcase(c, pattern) or c.split(".", 1)[0] == pattern]
        if not found:
            raise ArmcosimError(f"--channels {pattern!r}: matches no field of {log.path.name} (topics: "
                                f"{', '.join(log.topics)})")
        chosen += [c for c in found if c not in chosen]
    return chosen


def unit(log: RunLog, column: str) -> str:
    """The unit of one ``topic.field`` column, as the log's field metadata records it."""
    topic, name = column.split(".", 1)
    info = log.fields(topic).get(name)
    return info.unit if info else ""


def table(log: RunLog, selected: list[str], every: int = 1) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(time, {column: values}) on the union of the selected channels' times, every ``every``-th row."""
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ArmcosimError(f"--every {every!r}: must be an integer >= 1 (1 keeps every sample)")
    topics = list(dict.fromkeys(c.split(".", 1)[0] for c in selected))
    times = [log.time(t) for t in topics]
    if all(np.array_equal(times[0], t) for t in times[1:]):
        time = times[0]
        values = {c: log.signal(c) for c in selected}
    else:
        time = np.unique(np.concatenate(times))
        values = {}
        for c in selected:
            own = log.time(c.split(".", 1)[0])
            column = np.full(time.shape, np.nan)
            column[np.searchsorted(time, own)] = log.signal(c)
            values[c] = column
    return time[::every], {c: v[::every] for c, v in values.items()}


def write_table(log: RunLog, path: str | Path, patterns: list[str] | None = None, every: int = 1) -> Path:
    """``path`` (``.csv`` or ``.parquet``) with the selected fields of ``log``; written whole or not at all."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ArmcosimError(f"-o {path}: the file must end in .csv or .parquet")
    selected = columns(log, patterns)
    time, values = table(log, selected, every)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".csv":
        _write_csv(log, path, selected, time, values)
    else:
        _write_parquet(log, path, selected, time, values)
    return path


def _write_csv(log: RunLog, path: Path, selected: list[str], time, values) -> None:
    """Row 1 the names, row 2 the units (``pandas.read_csv(path, header=[0, 1])`` reads both, or
    ``skiprows=[1]`` the names alone); numbers in ``repr`` form, so they read back to the bit."""
    data = np.column_stack([time, *(values[c] for c in selected)]) if selected else time[:, None]
    with replacing(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        out = csv.writer(fh)
        out.writerow(["time", *selected])
        out.writerow(["s", *(unit(log, c) for c in selected)])
        for row in data.tolist():
            out.writerow(["" if v != v else repr(v) for v in row])


def _write_parquet(log: RunLog, path: Path, selected: list[str], time, values) -> None:
    """One float64 column per field, its unit in the field's metadata (``unit``), the run's
    metadata (scenario, seed, versions) in the schema's."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ArmcosimError("Parquet export needs pyarrow: pip install 'armcosim[data]' (or write .csv)") from None
    fields = [pa.field("time", pa.float64(), metadata={"unit": "s"})]
    fields += [pa.field(c, pa.float64(), metadata={"unit": unit(log, c)}) for c in selected]
    schema = pa.schema(fields, metadata={f"armcosim.run.{k}": str(v) for k, v in log.info.items()})
    arrays = [_float_column(time), *(_float_column(values[c]) for c in selected)]
    with replacing(path) as tmp:
        pq.write_table(pa.Table.from_arrays(arrays, schema=schema), tmp)


UNIT_IN_NAME = re.compile(r"\(([^()]+)\)$")  # a campaign column's unit: 'max_error[nominal] (rad)'


def _column_type(values: list):
    """The Arrow type a campaign column's values share: bool, int64, float64 or string (a column
    of several kinds, a swept law name beside a number say, is text)."""
    import pyarrow as pa

    present = [v for v in values if v is not None and v != ""]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def parquet_prepared() -> None:
    """pyarrow's Parquet writer imported, where it is installed: a campaign does it while its last
    runs go on, instead of after them."""
    with contextlib.suppress(ImportError):
        import pyarrow.parquet  # noqa: F401


def _float_column(values: np.ndarray):
    """A float64 column of an array, made from its buffer (no nulls; NaN stays NaN): not
    ``pa.array``, which imports pandas (see ``_arrow_column``)."""
    import pyarrow as pa

    data = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), data.size, [None, pa.py_buffer(data)])


def _arrow_column(values: list, kind):
    """A column as an Arrow array made from its buffers (validity bitmap, values, offsets).

    Not ``pa.array(values)``: pyarrow's conversion of Python or NumPy values asks whether pandas
    is installed, and so imports it (0.25-0.33 s here, four times pyarrow's own import), for a
    table of a few columns that never meets pandas. ``values`` are of ``kind`` or None."""
    import pyarrow as pa

    valid = np.array([v is not None for v in values], dtype=bool)
    validity = pa.py_buffer(np.packbits(valid, bitorder="little"))
    nulls = int(len(values) - valid.sum())
    if kind == pa.string():
        encoded = [b"" if v is None else v.encode("utf-8") for v in values]
        offsets = np.zeros(len(values) + 1, dtype=np.int32)
        np.cumsum([len(e) for e in encoded], out=offsets[1:])
        return pa.Array.from_buffers(kind, len(values),
                                     [validity, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))],
                                     null_count=nulls)
    if kind == pa.bool_():  # a bitmap too; a null's bit is 0 (bool(None))
        data = np.packbits(np.array([bool(v) for v in values], dtype=bool), bitorder="little")
    else:
        data = np.array([0 if v is None else v for v in values], dtype=np.int64 if kind == pa.int64() else np.float64)
    return pa.Array.from_buffers(kind, len(values), [validity, pa.py_buffer(data)], null_count=nulls)


def write_results_parquet(rows: list[dict], path: str | Path, metadata: dict[str, str] | None = None) -> Path:
    """A campaign's rows as Parquet: one typed column per key (each check's verdict a bool
    column), the unit a column name ends in ('(rad)') in that field's metadata, the campaign's
    identity in the schema's; written whole or not at all."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ArmcosimError("results.parquet needs pyarrow: pip install 'armcosim[data]'") from None
    names = list(dict.fromkeys(k for r in rows for k in r))
    fields, arrays = [], []
    for name in names:
        values = [r.get(name) for r in rows]
        kind = _column_type(values)
        if kind == pa.string():
            values = [None if v is None else str(v) for v in values]
        elif kind == pa.float64():
            values = [None if v is None or v == "" else float(v) for v in values]
        else:
            values = [None if v == "" else v for v in values]
        found = UNIT_IN_NAME.search(name)
        fields.append(pa.field(name, kind, metadata={"unit": found.group(1)} if found else None))
        arrays.append(_arrow_column(values, kind))
    schema = pa.schema(fields, metadata={f"armcosim.campaign.{k}": str(v) for k, v in (metadata or {}).items()})
    path = Path(path)
    with replacing(path) as tmp:
        pq.write_table(pa.Table.from_arrays(arrays, schema=schema), tmp)
    return path
