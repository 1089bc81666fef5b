"""A campaign's record of its finished runs: ``results.jsonl``, one JSON line a run.

Each row is appended (and flushed) as its run finishes, so an interrupted or killed campaign keeps
what it has done and a rerun resumes from it. The client keeps the rows as those same lines, not as
dicts: a row that came from a worker is some 40 freshly unpickled key strings and values, 4.3 kB,
where its line takes 1.4 kB (``tests/test_journal.py``). Over 10 000 runs the dicts made the
client grow by the rows (+6.6 MB per 1000 runs, ``benchmarks/bench_campaign_memory.py``). The
lines are decoded once, for the tables at the end, where a resumed campaign's rows came from this
file anyway: both kinds of row are the same JSON.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..filesystem.writes import write_text


def encoded(row: dict) -> str:
    """A row as its journal line (without the newline); what JSON cannot hold, as its text."""
    return json.dumps(row, default=str)


def recorded(path: Path) -> Iterator[dict]:
    """The rows an earlier run of the campaign recorded at ``path`` (none if there is no file); a
    line cut short by a kill is left out: that run runs again."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return
    for line in lines:
        try:
            yield json.loads(line)
        except json.JSONDecodeError:
            continue


class Journal:
    """``results.jsonl`` of a campaign, started over with the rows ``kept`` from an earlier run
    of it, then appended to one row at a time; iterating gives the rows, decoded."""

    def __init__(self, path: Path, kept: Iterable[dict] = ()):
        self._lines = [encoded(row) for row in kept]
        write_text(path, "".join(line + "\n" for line in self._lines))  # whole, or not at all
        self._file = open(path, "a", encoding="utf-8")  # noqa: SIM115 (closed by close / the with)

    def append(self, row: dict) -> None:
        """The row kept here first, then on disk: a journal the disk refuses still leaves the row to
        the tables the campaign writes on its way out."""
        line = encoded(row)
        self._lines.append(line)
        self._file.write(line + "\n")
        self._file.flush()

    def __len__(self) -> int:
        return len(self._lines)

    def __iter__(self) -> Iterator[dict]:
        return (json.loads(line) for line in self._lines)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
