"""A campaign's journal: every row on disk as it comes, and kept compactly in the client."""

import errno
import json
import pickle
import tracemalloc

import pytest

from armcosim.campaign import journal


def a_row(index: int) -> dict:
    """A row as a worker sends one (the keys and kinds of fig10's), unpickled as the client gets it:
    its key strings are new objects, not shared with any other row's."""
    checks = ["log integrity", "run completed", "finite signals", "bounded angle", "fault flags",
              "messages logged", "error: nominal", "peak torque"]
    row = {"index": index, "point": 0, "seed": index + 1, "scenario": "fig10", "host": "vm",
           "armcosim": "armcosim 0.1.0 (commit b5c2975d82fa)", "attempts": 1, "completed": True, "diagnosis": "",
           "log": f"fig10_{index:04d}.mcap", "wall (s)": 0.092 + index * 1e-6, "stepping (s)": 0.0175,
           "checks_passed": True, "checks_failed": ""}
    for k, name in enumerate(checks):
        row[f"check[{name}]"] = True
        row[f"check[{name}] (unit)"] = 2.739359140080608 + index + k
        row[f"check[{name}] limit (unit)"] = 10.0 + k
    row["max_error[nominal] (rad)"] = 7.744655954988744e-05 * (index + 1)
    return pickle.loads(pickle.dumps(row))


def kept_bytes(make) -> float:
    """Bytes per row still held by what ``make`` returns when fed 1000 rows one at a time
    (tracemalloc: each row made while traced, and gone unless the holder keeps it)."""
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        holder = make(a_row(i) for i in range(1000))
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert len(holder) == 1000
    return held / 1000


def test_the_journal_keeps_a_row_in_a_third_of_the_memory_of_the_row_itself(tmp_path):
    """The client of a 10 000-run campaign grew by the rows it kept as dicts (4.3 kB each here); as
    their journal lines they take the line's length and a string's header (1.4 kB)."""
    line = len(journal.encoded(a_row(500)))
    as_dicts = kept_bytes(lambda rows: list(rows))
    opened = []

    def as_journal(rows):
        j = journal.Journal(tmp_path / "results.jsonl")
        opened.append(j)
        for r in rows:
            j.append(r)
        return j

    as_lines = kept_bytes(as_journal)
    opened[0].close()
    assert as_lines < line + 120, (as_lines, line)  # a str's header and the list's pointer
    assert as_lines < as_dicts / 2.5, (as_lines, as_dicts)


def test_each_row_is_on_disk_when_appended_and_iterating_gives_the_rows_as_json_has_them(tmp_path):
    path = tmp_path / "results.jsonl"
    kept = [json.loads(json.dumps(a_row(0)))]
    with journal.Journal(path, kept) as j:
        j.append(a_row(1))
        on_disk = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]
        assert [r["index"] for r in on_disk] == [0, 1]  # flushed, before the journal is closed
        j.append({**a_row(2), "odd": {1, 2}.__class__.__name__, "path": tmp_path})  # a Path: as its text
        assert len(j) == 3
        rows = list(j)
    assert rows[:2] == [kept[0], json.loads(json.dumps(a_row(1)))]
    assert rows[2]["path"] == str(tmp_path)
    assert rows == list(journal.recorded(path))


def test_a_journal_started_over_holds_only_the_rows_kept_and_a_cut_line_is_not_recorded(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text(journal.encoded(a_row(0)) + "\n" + journal.encoded(a_row(1))[:40], encoding="utf-8")
    assert [r["index"] for r in journal.recorded(path)] == [0]  # the line a kill cut short runs again
    with journal.Journal(path, journal.recorded(path)) as j:
        j.append(a_row(5))
    assert [r["index"] for r in journal.recorded(path)] == [0, 5]
    assert list(journal.recorded(tmp_path / "none.jsonl")) == []


def test_a_row_the_disk_refuses_is_still_kept_for_the_tables(tmp_path):
    """A full disk fails the journal's write; the campaign then writes what tables it can on its
    way out, and they must still hold that run's row."""
    with journal.Journal(tmp_path / "results.jsonl") as j:
        def full(_text):
            raise OSError(errno.ENOSPC, "No space left on device")

        j._file.write = full
        with pytest.raises(OSError):
            j.append(a_row(3))
        assert [r["index"] for r in j] == [3]
