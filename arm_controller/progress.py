"""One-line progress displays on stderr: of one run's simulated time, and of a batch of runs.

On a terminal :class:`Progress` redraws ``label [#####.....] 4.20/10.00 s sim, 1.3 s wall``
in place, once the run has lasted longer than ``delay`` seconds; elsewhere (CI logs,
pipes) it prints one line per run when the run ends. :class:`BatchProgress` does the same
for many runs at once (the batch engine): runs done of total, steps/s and time left.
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


class BatchProgress:
    """The progress of many runs at once (the batch engine): runs done of total, steps/s, time left.

    On a terminal it redraws ``batch [#####.....] 37/160 runs, 4,100,000 steps/s, 12 s left``
    in place, once the call has lasted longer than ``delay`` seconds; :meth:`close` prints
    the one line ``batch: 160 of 160 runs, 16,000,000 steps in 3.2 s (5,000,000 steps/s)``.
    """

    def __init__(self, runs: int, steps: int, stream: TextIO | None = None, delay: float = 1.0,
                 label: str = "batch") -> None:
        self.label = label
        self.runs = runs
        self.steps = steps
        self.stream = stream or sys.stderr
        self.delay = delay
        self.started = time.perf_counter()
        self.runs_done = 0
        self.steps_done = 0
        self._tty = self.stream.isatty()
        self._drawn = False

    def rate(self) -> float:
        """Steps per second so far (0 before any)."""
        elapsed = time.perf_counter() - self.started
        return self.steps_done / elapsed if elapsed > 0.0 else 0.0

    def line(self) -> str:
        """``37/160 runs, 4,100,000 steps/s, 12 s left`` (the time left from the rate so far)."""
        rate = self.rate()
        left = f"{(self.steps - self.steps_done) / rate:.0f} s left" if rate > 0.0 else "time left unknown"
        return f"{self.runs_done}/{self.runs} runs, {rate:,.0f} steps/s, {left}"

    def update(self, runs_done: int, steps_done: int) -> None:
        """``runs_done`` runs and ``steps_done`` steps done; on a terminal, redraw (once ``delay`` has passed)."""
        self.runs_done, self.steps_done = runs_done, steps_done
        if not self._tty:
            return
        if time.perf_counter() - self.started < self.delay and not self._drawn:
            return
        fraction = steps_done / self.steps if self.steps else 1.0
        bar = "#" * int(30 * fraction)
        self._drawn = True  # before the write: a signal within it still finds the bar to clear
        self.stream.write(f"\r\033[K{self.label} [{bar:30s}] {self.line()}")
        self.stream.flush()

    def clear(self) -> None:
        """Clear the bar, if drawn (before another line is printed)."""
        if self._tty and self._drawn:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self._drawn = False

    def close(self) -> None:
        """Clear the bar and print the call's one line: runs, steps, wall time, steps/s."""
        elapsed = time.perf_counter() - self.started
        self.clear()
        self.stream.write(f"{self.label}: {self.runs_done} of {self.runs} runs, {self.steps_done:,} steps in "
                          f"{elapsed:.1f} s ({self.rate():,.0f} steps/s)\n")
        self.stream.flush()
