"""The plant's command guard and stamp rules (arm_controller.nodes.plant.guard), without ROS."""

from __future__ import annotations

import math

import pytest

from arm_controller.nodes.plant.guard import CommandGuard, lockstep_stamp, realtime_stamp
from arm_controller.wire.cdr import JointStateCodec

NAMES = ("joint1", "joint2")


def make(limit: tuple[float, float] = (0.0, 0.0)) -> tuple[CommandGuard, list[str], list[str]]:
    warnings: list[str] = []
    reports: list[str] = []
    return CommandGuard(NAMES, limit, warnings.append, reports.append), warnings, reports


def test_a_good_command_comes_back_in_the_plants_joint_order() -> None:
    guard, warnings, _ = make()
    assert guard.check(("joint2", "joint1"), (1.0, 2.0)) == (2.0, 1.0)
    assert guard.check((), (1.0, 2.0)) == (1.0, 2.0)
    assert guard.refusals.total == 0 and not warnings


@pytest.mark.parametrize(("names", "effort", "reason"), [
    (NAMES, (1.0,), "wrong_length"),
    (("joint1", "elbow"), (1.0, 2.0), "unknown_joint"),
    (NAMES, (math.nan, 0.0), "non_finite"),
    (NAMES, (math.inf, 0.0), "non_finite"),
])
def test_a_bad_command_is_refused_counted_logged_and_reported(names, effort, reason) -> None:
    guard, warnings, reports = make()
    assert guard.check(names, effort, "Float64MultiArray: ") is None
    assert guard.refusals.counts == {reason: 1}
    assert warnings[-1].startswith(f"refused command #1 ({reason}): Float64MultiArray: ")
    assert reports == [f"refused command ({reason}): {warnings[-1].split(': ', 1)[1]}"]


def test_logs_and_reports_are_rate_limited_and_repeated_is_never_reported() -> None:
    guard, warnings, reports = make()
    guard.refuse("repeated", "the answer to a re-sent state")
    assert guard.refusals.counts == {"repeated": 1} and len(warnings) == 1 and reports == []
    for _ in range(3):
        guard.refuse("future", "ahead")
    assert guard.refusals.total == 4
    assert len(warnings) == 2  # one line per reason and second
    assert len(reports) == 1  # one refusal status per second


def test_undecodable_bytes_are_refused() -> None:
    guard, warnings, _ = make()
    assert guard.decode(b"\x00\x01\x00\x00junk") is None
    assert guard.refusals.counts == {"undecodable": 1} and "undecodable JointState" in warnings[-1]
    command = JointStateCodec(NAMES).encode(500, (), (), (1.0, -1.0))
    msg = guard.decode(command)
    assert msg is not None and msg["stamp"] == 500 and tuple(msg["effort"]) == (1.0, -1.0)


def test_efforts_beyond_the_limit_are_clamped_counted_and_logged() -> None:
    guard, warnings, _ = make((1.0, 0.5))
    assert guard.check(NAMES, (2.0, -0.25)) == (1.0, -0.25)
    assert guard.limiter.clamped == 1 and "clamped to [1.0, -0.25] by effort_limit [1.0, 0.5]" in warnings[-1]
    assert guard.check(NAMES, (0.5, 0.25)) == (0.5, 0.25) and guard.limiter.clamped == 1


def test_counts_and_summary() -> None:
    guard, _, _ = make((1.0, 1.0))
    assert guard.summary() == "0 command(s) refused"
    guard.check(NAMES, (5.0, 0.0))
    guard.refuse("future", "x")
    guard.refuse("stale", "y")
    guard.refuse("stale", "z")
    assert guard.counts() == {"refused": 3, "clamped": 1, "refused_future": 1, "refused_stale": 2}
    assert guard.summary() == "3 command(s) refused (future 1, stale 2), 1 clamped"


def test_lockstep_stamps() -> None:
    dt = 100_000
    assert lockstep_stamp(5 * dt, 5 * dt, dt) is None
    assert lockstep_stamp(6 * dt, 5 * dt, dt) == ("future", "stamp 600000 ns does not answer the current state "
                                                            "(500000 ns)")
    assert lockstep_stamp(4 * dt, 5 * dt, dt)[0] == "repeated"  # type: ignore[index]
    assert lockstep_stamp(3 * dt, 5 * dt, dt)[0] == "out_of_order"  # type: ignore[index]


@pytest.mark.parametrize(("stamp", "newest", "last", "reason"), [
    (100, None, None, "future"),  # nothing published yet
    (300, 200, None, "future"),  # answers a state never published
    (150, 200, 150, "repeated"),
    (120, 200, 150, "out_of_order"),
    (160, 200, 150, None),
    (200, 200, None, None),
])
def test_realtime_stamps(stamp, newest, last, reason) -> None:
    refusal = realtime_stamp(stamp, newest, last, now_stamp=stamp + 1000, max_age=1.0)
    assert (refusal[0] if refusal else None) == reason


def test_a_realtime_command_older_than_command_max_age_is_stale() -> None:
    assert realtime_stamp(0, 0, None, now_stamp=20_000_000, max_age=0.02) is None
    refusal = realtime_stamp(0, 0, None, now_stamp=20_000_001, max_age=0.02)
    assert refusal == ("stale", "stamp 0 ns is 20.0 ms old (command_max_age 0.02 s)")
