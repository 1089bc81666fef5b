"""Progress displays: a run's (a bar on a terminal, a line every 25 % elsewhere, as in CI logs) and
a campaign's (a tqdm bar on a terminal, a line every few seconds elsewhere)."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass


class Progress:
    """A long job's progress on a terminal: one line per step of progress, or a bar where tqdm and a terminal are
    there."""
    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self.last_quarter = -1

    def __call__(self, fraction: float) -> None:
        fraction = min(max(fraction, 0.0), 1.0)
        elapsed = time.perf_counter() - self.start
        if self.tty:
            n = int(fraction * 30)
            self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {fraction * 100:5.1f}% {elapsed:6.1f}s")
            self.stream.flush()
            if fraction >= 1.0:
                self.stream.write("\n")
        else:
            quarter = int(fraction * 4)
            if quarter > self.last_quarter:
                self.last_quarter = quarter
                self.stream.write(f"{self.label}: {fraction * 100:.0f}% ({elapsed:.1f} s)\n")
                self.stream.flush()

    def message(self, text: str) -> None:
        """A line of its own (a warning, a note), beside the progress."""
        self.stream.write(f"{text}\n")
        self.stream.flush()


@dataclass
class CampaignStatus:
    """Where a campaign stands after a finished run; as text, the line a log shows."""

    label: str
    new: int  # runs finished in this session
    todo: int  # runs this session has to do
    done: int  # runs in the tables (kept from an earlier session included)
    total: int
    failed: int  # runs that did not complete or failed their checks
    elapsed: float  # s in this session

    def __str__(self) -> str:
        left = self.elapsed / self.new * (self.todo - self.new) if self.new else float("nan")
        eta = f", about {left:.0f} s left" if self.new and self.todo > self.new else ""
        return (f"{self.label}: {self.done}/{self.total} runs done, {self.failed} failed or failing their checks, "
                f"{self.elapsed:.1f} s{eta}")


class CampaignDisplay:
    """A campaign's progress for a person: on a terminal a tqdm bar (runs done of all, failures,
    elapsed, remaining time); elsewhere (a CI log) the first status, then one line at most every
    ``every`` seconds, and the last. Other messages are printed as lines. Call ``close`` at the end."""

    def __init__(self, stream=None, every: float = 5.0, clock=time.monotonic):
        self.stream = stream or sys.stderr
        self.clock = clock
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every = every
        self.bar = None
        self.last_line = -math.inf
        self.pending: CampaignStatus | None = None

    def __call__(self, item) -> None:
        if not isinstance(item, CampaignStatus):
            self.message(str(item))
        elif self.tty:
            self._bar(item)
        else:
            now = self.clock()
            final = item.new >= item.todo
            if final or now - self.last_line >= self.every:
                self.stream.write(f"{item}\n")
                self.stream.flush()
                self.last_line, self.pending = now, None
            else:
                self.pending = item

    def _bar(self, item: CampaignStatus) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(total=item.total, initial=item.done - item.new, desc=item.label, unit="run",
                            file=self.stream, dynamic_ncols=True)
        self.bar.update(item.done - self.bar.n)
        self.bar.set_postfix_str(f"{item.failed} failed", refresh=True)

    def message(self, text: str) -> None:
        """A line of its own above the bar (or plain, without one)."""
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            self.stream.write(f"{text}\n")
            self.stream.flush()

    def close(self) -> None:
        """The last status not yet shown, and the bar's end."""
        if self.pending is not None:
            self.stream.write(f"{self.pending}\n")
            self.stream.flush()
            self.pending = None
        if self.bar is not None:
            self.bar.close()
            self.bar = None
