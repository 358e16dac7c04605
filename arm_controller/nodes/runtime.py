"""The one spin loop every node uses, and start-up error handling.

rclpy's EventsExecutor busy-loops and ignores signals when spun without a timeout
(../shared/ros2-from-pypi.md), so every node spins ``spin_once(timeout_sec=...)`` in a
loop that also checks ``rclpy.ok()`` and the node's own ``done`` flag. SIGINT and SIGTERM
set a flag that ends the loop, so the node's ``close()`` (closing a bag, logging a
summary) still runs on a live context before rclpy shuts down.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from typing import Protocol

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.task import Future
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from arm_controller.nodes import ros_params
from arm_sim.params import ConfigError

EXIT_BAD_INPUT = 2
SPIN_SLICE = 0.1  # s: how often the loop looks at signals and the nodes' done flags


def spin_for(executor: Executor, seconds: float) -> None:
    """Process callbacks for ``seconds`` inside the executor (never without a timeout).

    One ``spin_once`` per callback would return to Python, and re-check rclpy.ok(), for
    every message: at 10 kHz that loop costs more than a third of a step. Spinning on a
    future that never completes keeps the dispatch in the executor for the whole slice.
    """
    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


class Closable(Protocol):
    done: bool
    exit_code: int

    def close(self) -> None: ...


def stamp_to_ns(stamp: object) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


def run_node(make: Callable[[], Node], args: Sequence[str] | None = None, period: float = 0.1) -> int:
    """Init rclpy, build the node, spin until done or signalled, clean up; return the exit code."""
    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    stop = {"signal": 0}

    def on_signal(signum: int, _frame: object) -> None:
        stop["signal"] = signum

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node: Node | None = None
    code = 0
    try:
        node = make()
        ros_params.refuse_undeclared(node)  # a mistyped parameter must not run the default
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop["signal"] and not getattr(node, "done", False):
            spin_for(executor, period)
        code = int(getattr(node, "exit_code", 0))
    except (ConfigError, ParameterException, InvalidParameterTypeException) as exc:
        print(f"{sys.argv[0].rsplit('/', 1)[-1]}: {exc}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
