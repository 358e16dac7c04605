"""What the plant reports (arm_controller.nodes.plant.report): /diagnostics values and the end of a run."""

from __future__ import annotations

from arm_controller import wire
from arm_controller.nodes.plant.guard import CommandGuard
from arm_controller.nodes.plant.report import abort_status, complete_line, status_values
from arm_controller.wire import diagnostics


def guard() -> CommandGuard:
    g = CommandGuard(("joint1", "joint2"), (1.0, 1.0), lambda _m: None, lambda _m: None)
    g.refuse("future", "x")
    g.check((), (3.0, 0.0))
    return g


def test_status_values_in_order_the_modes_last() -> None:
    values = status_values("realtime", 12, 1_200_000, guard(), {"watchdog": "ok"})
    assert list(values.items()) == [("mode", "realtime"), ("step", 12), ("stamp_ns", 1_200_000), ("refused", 1),
                                    ("clamped", 1), ("refused_future", 1), ("watchdog", "ok")]


def test_an_aborted_runs_status_follows_its_exit_status() -> None:
    assert abort_status(wire.EXIT_DIVERGED) == diagnostics.DIVERGED
    assert abort_status(wire.EXIT_TIMEOUT) == diagnostics.TIMED_OUT
    assert abort_status(wire.EXIT_FOREIGN) == diagnostics.FAILED
    assert {abort_status(c) for c in (wire.EXIT_DIVERGED, wire.EXIT_TIMEOUT, 1)} == set(diagnostics.ABORT_STATUSES)


def test_the_complete_line() -> None:
    assert complete_line(100, 100, guard(), ", 0 watchdog trip(s)") == (
        "run complete: 100/100 steps, 1 command(s) refused (future 1), 1 clamped, 0 watchdog trip(s)")
