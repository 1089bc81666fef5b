"""A small progress display: a bar on a terminal, a line every 25 % elsewhere (CI logs)."""

from __future__ import annotations

import sys
import time


class Progress:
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
        self.stream.write(f"{text}\n")
        self.stream.flush()
