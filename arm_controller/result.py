"""What one run produced and how it ended: :class:`RunResult` and :class:`RunStatus` (no rclpy).

A ``RunResult`` is the same from every engine and from a bag. A ``RunStatus`` is how a
run ended; :mod:`arm_controller.bags.runstatus` stores it in the bag. Statuses:
``complete`` (every planned step recorded), ``interrupted`` (closed before that:
SIGINT/SIGTERM/SIGHUP, or a bag rebuilt by arm-bag-recover), ``diverged`` and
``timed_out`` (the plant aborted the run, at ``time_s``), ``failed`` (e.g. a write
error). ``unknown`` is never written: it is what a bag without a status reads as when
its content does not prove it complete.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

__all__ = ["COMPLETE", "DIVERGED", "FAILED", "INTERRUPTED", "SIGNALS", "STATUSES", "TIMED_OUT", "UNKNOWN",
           "RunResult", "RunStatus"]

FloatArray = npt.NDArray[np.float64]

COMPLETE = "complete"
INTERRUPTED = "interrupted"
DIVERGED = "diverged"
TIMED_OUT = "timed_out"
FAILED = "failed"
UNKNOWN = "unknown"
STATUSES = (COMPLETE, INTERRUPTED, DIVERGED, TIMED_OUT, FAILED)

# Per-step arrays of every run, each (N, joints) with one column per joint (the arm's, in
# the order of the law's joint_names; the paper's arm has two), in ControllerState's names;
# the law's internal terms (its plugin's term_names) follow under their own names.
SIGNALS = (
    "position", "velocity", "true_velocity", "reference_position", "reference_velocity",
    "reference_acceleration", "effort", "applied_effort",
)



@dataclass
class RunResult:
    """Sampled arrays of one run; ``signals[name]`` is (N, joints) for each name in SIGNALS and each term."""

    controller: str
    trajectory: str
    seed: int
    dt: float
    time: FloatArray
    signals: dict[str, FloatArray]
    nn_weight_norm: FloatArray
    wall_s: float = 0.0
    engine: str = "inprocess"
    # The law recorded adaptive weights (Controller.weights() not empty, and recording them
    # was asked for): nn_weight_norm is theirs, not zeros standing in for none.
    records_weights: bool = False
    extra: dict[str, object] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Number of samples."""
        return int(self.time.shape[0])

    @property
    def joints(self) -> int:
        """Number of joints (columns of every signal)."""
        return int(self.signals[SIGNALS[0]].shape[1])

    def __getitem__(self, name: str) -> FloatArray:
        return self.signals[name]


@dataclass(frozen=True)
class RunStatus:
    """A run's final status; ``time_s`` is the sim time of the last recorded step (or of the abort).

    ``planned_steps`` 0 and ``seed`` -1 mean unknown, as do ``""`` and ``duration_s`` None."""

    status: str
    time_s: float
    planned_steps: int
    recorded_steps: int
    detail: str = ""
    controller: str = ""
    trajectory: str = ""
    seed: int = -1
    duration_s: float | None = None
    # The law that produced the run, as resolved when it ran (registry.provenance, label).
    law_distribution: str = ""
    law_version: str = ""
    law_label: str = ""

    @property
    def complete(self) -> bool:
        """Whether every planned step was recorded (status ``complete``)."""
        return self.status == COMPLETE

    def describe(self) -> str:
        """``diverged at t = 0.0014 s`` (the text a table shows instead of a number)."""
        return self.status.replace("_", " ") + f" at t = {self.time_s:.6g} s"

    def summary(self) -> str:
        """One clause for an error line: status, time, recorded / planned steps, detail."""
        planned = f" of {self.planned_steps} planned" if self.planned_steps else ""
        detail = f": {self.detail}" if self.detail else ""
        return f"{self.describe()}, {self.recorded_steps}{planned} steps recorded{detail}"

    def with_(self, **changes: object) -> RunStatus:
        """A copy with the given fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]
