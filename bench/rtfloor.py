#!/usr/bin/env python3
"""The floor of ``bench/realtime.py``: bare rclpy at the plant's rate, no plant and no law.

Two processes, scheduled as the bench schedules the plant and the controller
(``thread_priority``, ``cpu_affinity``: :mod:`arm_controller.scheduling`):

* the *driver* publishes a ``sensor_msgs/JointState`` on ``joint_states`` from a
  steady-clock timer at ``--rate`` (the plant's QoS: reliable, depth 1000), stamped with
  the tick's instant on a 0.1 ms grid in system time, as the realtime plant stamps its
  states; it takes the answers on ``robot_joint_commands`` (the plant's command QoS) and
  measures each one's age on the same grid with the plant's own
  :class:`~arm_sim.realtime.CommandLatency` (an answer not newer than the last one taken
  is not counted, as the plant refuses it);
* the *echo* answers each state with its bytes at once (the controller's realtime QoS:
  best effort, newest only), doing no work.

What the pair shows is what this machine, its scheduler and rclpy give before any of this
project's code runs: a law's row of ``bench/realtime.py`` at the same rate cannot be
better. ``bench/realtime.py`` runs it as the law ``bare``, beside the laws, in one run.

    python bench/rtfloor.py --role driver --rate 1000 --duration 20 --out result.json
    python bench/rtfloor.py --role echo
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import rclpy
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState  # type: ignore[import-untyped]

from arm_controller import scheduling
from arm_controller.wire.cdr import JointStateCodec
from arm_controller.wire.qos import COMMAND_PUBLISH_QOS, COMMAND_QOS, RELIABLE_SENSOR_QOS, SENSOR_QOS
from arm_sim.realtime import CommandLatency

GRID_NS = 100_000  # the plant's step (dt = 0.1 ms): stamps and arrivals on its grid
NAMES = ("joint1", "joint2")
SUBSCRIBERS = 2  # the echo and bench/realtime.py's probe, as the plant waits for the controller and the probe


def _spin(executor: Executor, done: Callable[[], bool]) -> None:
    """Spin with a timeout (rclpy's EventsExecutor ignores signals without one) until ``done()``."""
    while rclpy.ok() and not done():
        executor.spin_once(timeout_sec=0.1)


@contextlib.contextmanager
def _running(name: str, priority: int, cpu: int) -> Iterator[tuple[Node, Executor]]:
    """A node on an EventsExecutor, scheduled as the plant and the controller schedule theirs
    (after the node exists, so that the middleware's threads are scheduled too); ended on exit."""
    rclpy.init()
    node = rclpy.create_node(name, start_parameter_services=False)
    executor = EventsExecutor()
    executor.add_node(node)
    scheduling.apply(scheduling.SchedulingConfig(thread_priority=priority, cpu_affinity=cpu))
    try:
        yield node, executor
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


def run_driver(rate: float, duration: float, out: Path, priority: int, cpu: int) -> int:
    codec = JointStateCodec(NAMES)
    latency = CommandLatency(round(1e9 / rate))
    run: dict[str, int] = {"published": 0, "start": 0, "offset": 0, "last_published": -1, "last_taken": -1}

    def on_grid() -> int:  # now, on the plant's step grid, in system time
        return run["offset"] + (time.monotonic_ns() - run["start"]) // GRID_NS * GRID_NS

    def on_answer(data: bytes) -> None:
        if not run["start"]:
            return
        stamp = codec.decode(data)["stamp"]
        if stamp <= run["last_taken"] or stamp > run["last_published"]:
            return  # not newer than the last taken, or answering nothing published: the plant refuses it
        run["last_taken"] = stamp
        latency.add(on_grid() - stamp)

    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException), \
            _running("rtfloor_driver", priority, cpu) as (node, executor):
        states = node.create_publisher(JointState, "joint_states", RELIABLE_SENSOR_QOS)

        def on_tick() -> None:
            if run["start"]:
                stamp = on_grid()
                states.publish(codec.encode(stamp, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
                run["last_published"] = stamp
                run["published"] += 1

        node.create_subscription(JointState, "robot_joint_commands", on_answer, COMMAND_QOS, raw=True)
        _spin(executor, lambda: states.get_subscription_count() >= SUBSCRIBERS
              and node.count_publishers("robot_joint_commands") >= 1)
        node.create_timer(1.0 / rate, on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        run["offset"], run["start"] = time.time_ns(), time.monotonic_ns()
        end = time.monotonic() + duration
        _spin(executor, lambda: time.monotonic() >= end)
        out.write_text(json.dumps({"published": run["published"], "answered": len(latency.ages_ns),
                                   "late": latency.late, **latency.summary()}))
        return 0
    return 130  # interrupted: no result


def run_echo(priority: int, cpu: int) -> int:
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException), \
            _running("rtfloor_echo", priority, cpu) as (node, executor):
        answers = node.create_publisher(JointState, "robot_joint_commands", COMMAND_PUBLISH_QOS)
        node.create_subscription(JointState, "joint_states", answers.publish, SENSOR_QOS, raw=True)
        _spin(executor, lambda: False)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--role", choices=("driver", "echo"), required=True)
    parser.add_argument("--rate", type=float, default=1000.0, help="the driver's rate [Hz]")
    parser.add_argument("--duration", type=float, default=20.0, help="the driver's wall seconds")
    parser.add_argument("--out", type=Path, help="the driver's result (JSON)")
    parser.add_argument("--thread-priority", type=int, default=0, help="SCHED_FIFO priority (0: normal)")
    parser.add_argument("--cpu", type=int, default=-1, help="pin to this CPU (-1: any)")
    args = parser.parse_args(argv)
    if args.role == "echo":
        return run_echo(args.thread_priority, args.cpu)
    if args.out is None or not args.rate > 0 or not args.duration > 0:
        parser.error("the driver needs --out, --rate > 0 and --duration > 0")
    return run_driver(args.rate, args.duration, args.out, args.thread_priority, args.cpu)


if __name__ == "__main__":
    sys.exit(main())
