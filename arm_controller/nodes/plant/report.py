"""What the plant reports of its run (no ROS): the /diagnostics values and the run's end.

Both modes publish the same status values (the mode, the step, the stamp, the commands
refused per reason and clamped, then the mode's own), an aborted run carries its run
status (``diverged``, ``timed_out``, ``failed``: the exit status's) and sim time for the
bag, and a complete one ends with one summary line.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from arm_controller import wire
from arm_controller.nodes.plant.guard import CommandGuard
from arm_controller.wire import diagnostics

__all__ = ["abort_status", "complete_line", "status_values"]

_ABORT_STATUSES = {wire.EXIT_DIVERGED: diagnostics.DIVERGED, wire.EXIT_TIMEOUT: diagnostics.TIMED_OUT}


def status_values(mode: str, step: int, stamp_ns: int, guard: CommandGuard,
                  extra: Mapping[str, Any]) -> dict[str, Any]:
    """The values of the plant's DiagnosticStatus at ``step`` (``extra``: the mode's own, last)."""
    return {"mode": mode, "step": step, "stamp_ns": stamp_ns, **guard.counts(), **extra}


def abort_status(code: int) -> str:
    """The run status an aborted run with exit status ``code`` reports on /diagnostics."""
    return _ABORT_STATUSES.get(code, diagnostics.FAILED)


def complete_line(step: int, steps: int, guard: CommandGuard, extra: str = "") -> str:
    """The log line of a complete run (``extra``: the mode's own counts, after a comma)."""
    return f"run complete: {step}/{steps} steps, {guard.summary()}{extra}"
