"""The plant's command guard (no ROS): a bad command is refused and counted, never integrated.

:class:`CommandGuard` is what both plant nodes apply to every command before the
physics: a command is refused, counted per reason and logged (at most one line per
reason and second), when it is undecodable, of the wrong length, for unknown joint names
or non-finite (:func:`arm_controller.safety.check_command`), or breaks its mode's stamp
rules (:func:`lockstep_stamp`, :func:`realtime_stamp`); efforts beyond ``effort_limit`` are clamped and counted.
A refusal is also reported on ``/diagnostics`` (at most once a second; a lockstep
``repeated`` answer to the re-sent first state is benign and reports nothing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from arm_controller.safety import EffortLimiter, RateLimitedLog, Refusals, check_command
from arm_controller.wire.cdr import CdrError, JointStateCodec

__all__ = ["CommandGuard", "lockstep_stamp", "realtime_stamp"]


class CommandGuard:
    """Decode, check and clamp the commands of the joints ``joint_names``.

    ``warn`` takes a log line; ``report`` a refusal's message for ``/diagnostics`` (WARN).
    """

    def __init__(self, joint_names: Sequence[str], effort_limit: Sequence[float], warn: Callable[[str], object],
                 report: Callable[[str], object]) -> None:
        self.joint_names = tuple(joint_names)
        self.effort_limit = tuple(effort_limit)
        self.refusals = Refusals()
        self.limiter = EffortLimiter(self.effort_limit)
        self._codec = JointStateCodec(self.joint_names)
        self._report = report
        self._log_refusal = RateLimitedLog(warn, 1.0)
        self._log_event = RateLimitedLog(warn, 1.0)
        self._diag_refusals = RateLimitedLog(lambda _m: None, 1.0)  # at most one refusal status per second

    def refuse(self, reason: str, message: str) -> None:
        """Count and log one refused command (``reason``: a key of :data:`arm_controller.safety.REASONS`)."""
        n = self.refusals.add(reason)
        self._log_refusal(reason, f"refused command #{n} ({reason}): {message}")
        if reason != "repeated" and self._diag_refusals("refused", ""):
            self._report(f"refused command ({reason}): {message}")

    def decode(self, data: bytes) -> dict[str, Any] | None:
        """The JointState command in ``data``, or None (refused as undecodable)."""
        try:
            return self._codec.decode(data)
        except CdrError as exc:
            self.refuse("undecodable", f"undecodable JointState: {exc}")
            return None

    def check(self, names: Sequence[str], effort: Sequence[float], what: str = "") -> tuple[float, ...] | None:
        """The efforts in the plant's joint order, clamped to ``effort_limit``; None when refused.

        ``what`` prefixes the refusal's message (e.g. the message type)."""
        reason, checked = check_command(names, effort, self.joint_names)
        if reason is not None:
            self.refuse(reason, f"{what}{checked}")
            return None
        assert not isinstance(checked, str)
        return self.limit(checked)

    def limit(self, effort: tuple[float, ...]) -> tuple[float, ...]:
        """``effort`` clamped to ``effort_limit`` (counted and logged when it was)."""
        limited, clamped = self.limiter(effort)
        if clamped:
            self._log_event("clamped", f"command {list(effort)} clamped to {list(limited)} by effort_limit "
                                       f"{list(self.effort_limit)} ({self.limiter.clamped} so far)")
        return limited

    def counts(self) -> dict[str, Any]:
        """The refused (in all and per reason) and clamped counts, as /diagnostics reports them."""
        values: dict[str, Any] = {"refused": self.refusals.total, "clamped": self.limiter.clamped}
        values.update({f"refused_{k}": v for k, v in sorted(self.refusals.counts.items())})
        return values

    def summary(self) -> str:
        """``N command(s) refused`` with the reasons and the clamped count, for the end-of-run line."""
        extra = f" ({self.refusals.summary()})" if self.refusals.total else ""
        if self.limiter.clamped:
            extra += f", {self.limiter.clamped} clamped"
        return f"{self.refusals.total} command(s) refused{extra}"


def lockstep_stamp(stamp: int, expected: int, dt_ns: int) -> tuple[str, str] | None:
    """Lockstep: a command must carry the stamp of the current state (``expected``); else (reason, message).

    ``repeated`` is the previous step's stamp (an answer to a re-sent state), ``future`` one
    never published, ``out_of_order`` an older one."""
    if stamp == expected:
        return None
    if stamp > expected:
        return "future", f"stamp {stamp} ns does not answer the current state ({expected} ns)"
    reason = "repeated" if stamp == expected - dt_ns else "out_of_order"
    return reason, f"stamp {stamp} ns does not answer the current state ({expected} ns)"


def realtime_stamp(stamp: int, newest: int | None, last: int | None, now_stamp: int,
                   max_age: float) -> tuple[str, str] | None:
    """Real time: a command must answer a published state (``newest``: the newest one's stamp), come after
    the last one applied (``last``), and be at most ``max_age`` seconds older than ``now_stamp``; else
    (reason, message)."""
    if newest is None or stamp > newest:
        return "future", f"stamp {stamp} ns answers no published state (newest {newest} ns)"
    if last is not None and stamp <= last:
        reason = "repeated" if stamp == last else "out_of_order"
        return reason, f"stamp {stamp} ns is not after the last command applied ({last} ns)"
    age = now_stamp - stamp
    if age > max_age * 1e9:
        return "stale", f"stamp {stamp} ns is {age * 1e-6:.1f} ms old (command_max_age {max_age:g} s)"
    return None
