"""A one-line progress display of simulated time on stderr.

On a terminal it redraws ``label [#####.....] 4.20/10.00 s sim, 1.3 s wall`` in place,
once the run has lasted longer than ``delay`` seconds; elsewhere (CI logs, pipes) it
prints one line per run when the run ends.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """The progress of one run of ``duration`` simulated seconds on ``stream`` (stderr by default)."""

    def __init__(self, label: str, duration: float, stream: TextIO | None = None, delay: float = 1.0) -> None:
        self.label = label
        self.duration = duration
        self.stream = stream or sys.stderr
        self.delay = delay
        self.started = time.perf_counter()
        self.fraction = 0.0
        self._tty = self.stream.isatty()
        self._drawn = False

    def update(self, done: int, total: int) -> None:
        """``done`` of ``total`` steps run; on a terminal, redraw the bar (once ``delay`` has passed)."""
        self.fraction = done / total if total else 1.0
        if not self._tty:
            return
        elapsed = time.perf_counter() - self.started
        if elapsed < self.delay and not self._drawn:
            return
        bar = "#" * int(30 * self.fraction)
        self.stream.write(
            f"\r{self.label:24s} [{bar:30s}] {self.fraction * self.duration:6.2f}/{self.duration:.2f} s sim,"
            f" {elapsed:6.1f} s wall"
        )
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Clear the bar, if drawn, and print the run's one line: simulated time and wall time."""
        elapsed = time.perf_counter() - self.started
        if self._tty and self._drawn:
            self.stream.write("\r" + " " * 90 + "\r")
        self.stream.write(
            f"{self.label}: {self.fraction * self.duration:.2f} s simulated in {elapsed:.1f} s\n"
        )
        self.stream.flush()
