"""What stands between a command and the arm: effort limits, refusals, rate-limited logging.

Plain Python (no rclpy), shared by the plant node (which must never integrate a bad
torque) and the controller nodes (which must never send one).

- :class:`EffortLimiter` clamps each joint's torque to ``[-limit, limit]`` (a limit of 0
  means "no limit" for that joint, the default, so lockstep runs are unchanged) and counts
  the commands it clamped.
- :func:`check_command` refuses efforts of the wrong length, for unknown or missing joint
  names, or non-finite; it returns the efforts in the receiver's joint order.
- :class:`Refusals` counts refused inputs per reason (the keys of :data:`REASONS`).
- :class:`RateLimitedLog` logs at most one line per reason and period, and says how many
  it held back.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

Pair = tuple[float, float]

# Why an input was refused: the key is what /diagnostics and the logs report.
REASONS = {
    "undecodable": "not a valid CDR message of the expected type",
    "wrong_length": "not one value per joint",
    "unknown_joint": "joint names that are not the receiver's joints",
    "non_finite": "NaN or infinite values",
    "repeated": "the stamp of a command already applied",
    "out_of_order": "a stamp older than the newest command applied",
    "stale": "answers a state older than command_max_age",
    "future": "answers a state that was never published",
    "unstamped": "an unstamped Float64MultiArray cannot answer a lockstep step",
    "non_monotonic": "trajectory point times that are negative or not strictly increasing",
}


class EffortLimiter:
    """Clamp torques per joint; ``limits[i] == 0`` is no limit for joint i."""

    def __init__(self, limits: Sequence[float]) -> None:
        for value in limits:
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"effort limits must be finite and >= 0, got {list(limits)}")
        self.limits = tuple(float(v) for v in limits)
        self.active = any(v > 0.0 for v in self.limits)
        self.clamped = 0  # commands with at least one joint clamped

    def __call__(self, effort: Sequence[float]) -> tuple[tuple[float, ...], bool]:
        """(clamped effort, whether any joint was clamped)."""
        if not self.active:
            return tuple(effort), False
        out = []
        hit = False
        for u, limit in zip(effort, self.limits, strict=True):
            # NaN compares false and passes unchanged: finiteness is check_command's job.
            if limit > 0.0 and (u > limit or u < -limit):
                hit = True
                out.append(limit if u > limit else -limit)
            else:
                out.append(u)
        if hit:
            self.clamped += 1
        return tuple(out), hit


def joint_order(names: Sequence[str], joints: Sequence[str], *, exact: bool = True) -> list[int] | None:
    """Index in ``names`` of each of ``joints`` (the first, if one is repeated), or None.

    ``exact``: ``names`` must be ``joints`` in some order (None if a name is unknown,
    missing or repeated); otherwise ``names`` may hold more (None only if one of
    ``joints`` is missing).
    """
    if exact and (len(names) != len(joints) or set(names) != set(joints) or len(set(names)) != len(names)):
        return None
    listed = list(names)
    try:
        return [listed.index(j) for j in joints]
    except ValueError:
        return None


def check_command(names: Sequence[str], effort: Sequence[float],
                  joints: Sequence[str]) -> tuple[str, str] | tuple[None, tuple[float, ...]]:
    """Validate one effort command for ``joints``.

    ``names`` may be empty (the efforts are then in ``joints`` order). Returns
    ``(reason, message)`` when refused, else ``(None, efforts in joints order)``.
    """
    n = len(joints)
    if len(effort) != n:
        return "wrong_length", f"{len(effort)} efforts for {n} joints"
    if names:
        if len(names) != len(effort):
            return "wrong_length", f"{len(names)} names for {len(effort)} efforts"
        in_order = tuple(names) == tuple(joints) and len(set(joints)) == n  # the common case: nothing to reorder
        if not in_order:
            order = joint_order(names, joints)
            if order is None:
                return "unknown_joint", f"joint names {list(names)} are not {list(joints)}"
            effort = [effort[i] for i in order]
    values = tuple(map(float, effort))
    if not all(map(math.isfinite, values)):
        return "non_finite", f"non-finite effort {list(values)}"
    return None, values


class Refusals:
    """Counts of refused inputs per reason."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self.total = 0

    def add(self, reason: str) -> int:
        """Count one refusal for ``reason`` (a key of :data:`REASONS`); the total so far."""
        if reason not in REASONS:
            raise KeyError(f"unknown refusal reason {reason!r}")
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self.total += 1
        return self.total

    def summary(self) -> str:
        """``reason count`` per reason, sorted (``none`` when nothing was refused)."""
        return ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())) or "none"


class RateLimitedLog:
    """At most one line per key every ``period`` seconds; the next one says how many were held back."""

    def __init__(self, emit: Callable[[str], object], period: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.emit = emit
        self.period = period
        self.clock = clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, key: str, message: str) -> bool:
        """Emit ``message`` unless ``key`` was logged within ``period``; whether it was emitted."""
        now = self.clock()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._held[key] = self._held.get(key, 0) + 1
            return False
        held = self._held.pop(key, 0)
        self._last[key] = now
        if held and last is not None:
            message += f" ({held} more like it in the last {now - last:.1f} s)"
        self.emit(message)
        return True
