#!/usr/bin/env python3
"""Bare rclpy lockstep round-trip benchmark: the anchor the controllers are compared to.

Two processes on a domain of their own (:class:`~arm_controller.engines.isolation.DomainLease`):

* the *plant* side (this process) publishes ``sensor_msgs/JointState`` (joints
  ``joint1``/``joint2``, header stamp advancing by 100 000 ns per step) on
  ``/bench/pingpong/ping`` and sends the next message only once the answer to
  the previous one has come back;
* the *echo* side (this script re-run with ``--role echo``) answers each
  message on ``/bench/pingpong/pong`` with a ``JointState`` carrying the same stamp.

The plant's answer callback publishes the next message itself, so the only spin
loop is ``while not done: executor.spin_once(timeout_sec=0.1)``: spin calls are
always given a finite timeout (a bare ``spin()`` of rclpy's EventsExecutor
busy-loops and ignores signals). A message whose answer does not come back
within ``resend_after`` seconds (0.1 s by default; checked when ``spin_once``
times out, so a loss costs 0.1-0.2 s) is sent again and counted as a resend:
best-effort QoS can lose messages, and without resending the lockstep would stall.

With ``--raw`` both subscriptions are ``raw=True`` and both sides publish CDR
bytes with ``Publisher.publish(bytes)``; the plant pre-serializes its messages
before timing, the echo sends back the bytes it received.

Usage (from the repository root)::

    python bench/pingpong.py --steps 20000 --executor events --raw --json

From Python: ``from bench.pingpong import measure_pingpong``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

if __package__ in (None, ""):  # run as a script: make `arm_controller` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState  # type: ignore[import-untyped]

from arm_controller.engines.isolation import DomainLease, apply_to_current_process, restore_env
from arm_controller.engines.processes import ManagedProcess

ExecutorKind = Literal["events", "single"]
QosKind = Literal["reliable", "best_effort"]

PING_TOPIC = "/bench/pingpong/ping"
PONG_TOPIC = "/bench/pingpong/pong"
JOINT_NAMES = ("joint1", "joint2")
STEP_NS = 100_000  # 10 kHz sim time
DEFAULT_STEPS = 20_000
DEFAULT_WARMUP = 500
DEFAULT_REPEATS = 3
SPIN_TIMEOUT_S = 0.1
_STAMP = slice(4, 12)  # CDR: 4-byte encapsulation header, then header.stamp (sec, nanosec)


def make_qos(qos: QosKind) -> QoSProfile:
    """QoS of both topics: keep-last 10, volatile, reliable or best effort."""
    reliability = ReliabilityPolicy.RELIABLE if qos == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=10,
        reliability=reliability,
        durability=DurabilityPolicy.VOLATILE,
    )


def make_executor(kind: ExecutorKind, context: Context) -> Executor:
    """rclpy.experimental.EventsExecutor or SingleThreadedExecutor on ``context``."""
    if kind == "events":
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}")


def _make_node(name: str, context: Context | None = None) -> Node:
    # No rosout / parameter services: nothing but the two benchmark topics.
    return Node(name, context=context, enable_rosout=False, start_parameter_services=False)


def make_state(step: int) -> Any:
    """The plant's JointState for ``step`` (stamp = step * 100 000 ns)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step * STEP_NS, 1_000_000_000)
    msg.name = list(JOINT_NAMES)
    msg.position = [0.1, -0.2]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    return msg


@dataclass
class PingPongResult:
    """Outcome of :func:`run_pingpong`."""

    executor: str
    raw: bool
    qos: str
    steps: int
    warmup: int
    domain_id: int
    rates: list[float] = field(default_factory=list)  # round trips/s, one per repeat
    resends: int = 0  # during the timed repeats: each costs about resend_after
    warmup_resends: int = 0  # usually the first message, sent before the reader matched
    stale_answers: int = 0
    echo_exit_code: int | None = None

    @property
    def median(self) -> float:
        """Median round trips/s over the repeats."""
        return statistics.median(self.rates)


class _Plant:
    """Plant side: publishes a step, and the next one from the answer callback."""

    def __init__(self, node: Node, raw: bool, qos: QoSProfile) -> None:
        self.raw = raw
        self.pub: Publisher[Any] = node.create_publisher(JointState, PING_TOPIC, qos)
        self.sub: Subscription[Any] = node.create_subscription(
            JointState, PONG_TOPIC, self._on_raw if raw else self._on_msg, qos, raw=raw
        )
        self.msg = make_state(0)
        self.frames: list[bytes] = []
        self.first = 0
        self.step = 0
        self.end = 0
        self.done = True
        self.expected: tuple[int, int] = (0, 0)
        self.key = b""
        self.resends = 0
        self.stale = 0

    def _send(self) -> None:
        if self.raw:
            frame = self.frames[self.step - self.first]
            self.key = frame[_STAMP]
            self.pub.publish(frame)
        else:
            stamp = self.msg.header.stamp
            stamp.sec, stamp.nanosec = self.expected = divmod(self.step * STEP_NS, 1_000_000_000)
            self.pub.publish(self.msg)

    def _advance(self) -> None:
        self.step += 1
        if self.step >= self.end:
            self.done = True
        else:
            self._send()

    def _on_msg(self, msg: Any) -> None:
        stamp = msg.header.stamp
        if self.done or (stamp.sec, stamp.nanosec) != self.expected:
            self.stale += 1  # answer to a resent duplicate
            return
        self._advance()

    def _on_raw(self, data: bytes) -> None:
        if self.done or data[_STAMP] != self.key:
            self.stale += 1
            return
        self._advance()

    def wait_matched(self, executor: Executor, echo: ManagedProcess, timeout: float) -> None:
        """Spin until both topics are matched with the echo side, or raise."""
        deadline = time.monotonic() + timeout
        while self.pub.get_subscription_count() < 1 or self.sub.get_publisher_count() < 1:
            if not echo.running():
                raise RuntimeError(f"pingpong: echo process exited early with code {echo.returncode}")
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"pingpong: echo side not matched after {timeout:g} s "
                    f"({PING_TOPIC}: {self.pub.get_subscription_count()} subscriptions, "
                    f"{PONG_TOPIC}: {self.sub.get_publisher_count()} publishers)"
                )
            executor.spin_once(timeout_sec=0.05)

    def run(self, executor: Executor, first: int, count: int, resend_after: float, timeout: float) -> float:
        """Do ``count`` lockstep round trips from stamp index ``first``; return seconds taken."""
        if self.raw:
            self.frames = [serialize_message(make_state(k)) for k in range(first, first + count)]
        self.first = self.step = first
        self.end = first + count
        self.done = False
        start = last_progress = time.perf_counter()
        last_step = self.step
        self._send()
        while not self.done:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            now = time.perf_counter()
            if self.step != last_step:
                last_step, last_progress = self.step, now
            elif not self.done and now - last_progress > resend_after:
                if now - start > timeout:
                    raise TimeoutError(f"pingpong: {self.step - first} of {count} round trips after {timeout:g} s")
                self.resends += 1
                last_progress = now
                self._send()
        return time.perf_counter() - start


def run_pingpong(
    steps: int = DEFAULT_STEPS,
    executor: ExecutorKind = "events",
    raw: bool = False,
    qos: QosKind = "reliable",
    repeats: int = DEFAULT_REPEATS,
    *,
    warmup: int = DEFAULT_WARMUP,
    match_timeout: float = 30.0,
    resend_after: float = 0.1,
    echo_log: str | os.PathLike[str] | None = None,
) -> PingPongResult:
    """Run the two-process ping-pong and return the rates of all repeats and counters."""
    if steps < 1 or repeats < 1 or warmup < 0:
        raise ValueError("steps and repeats must be >= 1, warmup >= 0")
    qos_profile = make_qos(qos)
    with DomainLease() as lease:
        result = PingPongResult(executor, raw, qos, steps, warmup, lease.domain_id)
        cmd = [
            sys.executable,
            str(Path(__file__).resolve()),
            "--role", "echo",
            "--executor", executor,
            "--qos", qos,
            "--parent-pid", str(os.getpid()),
            "--match-timeout", str(match_timeout),
        ] + (["--raw"] if raw else [])  # fmt: skip
        with ManagedProcess(cmd, env=lease.env(), stderr=echo_log) as echo:
            context = Context()
            previous = apply_to_current_process(lease)  # rcl reads the discovery range at init
            try:
                rclpy.init(context=context, domain_id=lease.domain_id)
            finally:
                restore_env(previous)
            node: Node | None = None
            spin: Executor | None = None
            try:
                node = _make_node("pingpong_plant", context)
                spin = make_executor(executor, context)
                plant = _Plant(node, raw, qos_profile)
                spin.add_node(node)
                plant.wait_matched(spin, echo, match_timeout)
                timeout = max(60.0, steps / 50.0)
                step = 0
                if warmup:
                    plant.run(spin, step, warmup, resend_after, timeout)
                    step += warmup
                result.warmup_resends = plant.resends
                for _ in range(repeats):
                    elapsed = plant.run(spin, step, steps, resend_after, timeout)
                    step += steps
                    result.rates.append(steps / elapsed)
                result.resends = plant.resends - result.warmup_resends
                result.stale_answers = plant.stale
            finally:
                if spin is not None:
                    spin.shutdown(timeout_sec=1.0)
                if node is not None:
                    node.destroy_node()
                context.try_shutdown()
            with contextlib.suppress(subprocess.TimeoutExpired):  # the echo side exits once the plant is gone
                echo.wait(timeout=5.0)
            result.echo_exit_code = echo.stop()
    return result


def measure_pingpong(
    steps: int = DEFAULT_STEPS,
    executor: ExecutorKind = "events",
    raw: bool = False,
    qos: QosKind = "reliable",
    repeats: int = DEFAULT_REPEATS,
) -> list[float]:
    """Round trips/s of each repeat of the lockstep ping-pong (see :func:`run_pingpong`)."""
    return run_pingpong(steps, executor, raw, qos, repeats).rates


def run_echo(
    executor: ExecutorKind,
    raw: bool,
    qos: QosKind,
    *,
    count: int = 0,
    parent_pid: int | None = None,
    match_timeout: float = 30.0,
) -> int:
    """Echo side: answer every message until the plant is gone (or ``count`` answers); return exit code.

    Also exits when the parent process ``parent_pid`` is gone or when no plant
    shows up within ``match_timeout`` (exit code 2). SIGINT/SIGTERM end it cleanly.
    """
    qos_profile = make_qos(qos)
    context = Context()
    rclpy.init(context=context)  # ROS_DOMAIN_ID etc. come from the environment
    answered = 0
    node = _make_node("pingpong_echo", context)
    pub: Publisher[Any] = node.create_publisher(JointState, PONG_TOPIC, qos_profile)

    if raw:

        def on_ping(data: Any) -> None:
            nonlocal answered
            pub.publish(data)  # the same CDR bytes: same stamp
            answered += 1

    else:
        answer = JointState()
        answer.name = list(JOINT_NAMES)
        answer.effort = [0.0, 0.0]

        def on_ping(data: Any) -> None:
            nonlocal answered
            answer.header.stamp = data.header.stamp
            pub.publish(answer)
            answered += 1

    sub: Subscription[Any] = node.create_subscription(JointState, PING_TOPIC, on_ping, qos_profile, raw=raw)
    spin = make_executor(executor, context)
    spin.add_node(node)
    code = 0
    matched = False
    start = time.monotonic()
    next_check = start
    linger_until: float | None = None
    try:
        while context.ok():
            spin.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            now = time.monotonic()
            if now < next_check:
                continue
            next_check = now + 0.2
            if parent_pid is not None and os.getppid() != parent_pid:
                break  # orphaned
            if sub.get_publisher_count() > 0:
                matched = True
            elif matched:
                break  # the plant has gone
            elif now - start > match_timeout:
                print(f"pingpong echo: no plant within {match_timeout:g} s", file=sys.stderr)
                code = 2
                break
            if count and answered >= count:
                if linger_until is None:
                    linger_until = now + 1.0  # let the last answer get out
                elif now > linger_until:
                    break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        spin.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
    return code


def _print_result(result: PingPongResult, as_json: bool) -> None:
    if as_json:
        data = asdict(result)
        data["median"] = result.median
        print(json.dumps(data))
        return
    print(
        f"pingpong: executor={result.executor} raw={result.raw} qos={result.qos} "
        f"steps={result.steps} warmup={result.warmup} domain={result.domain_id}"
    )
    for i, rate in enumerate(result.rates, 1):
        print(f"  repeat {i}: {rate:10,.0f} round trips/s  ({result.steps / rate:.2f} s)")
    print(
        f"  median:   {result.median:10,.0f} round trips/s  "
        f"(resends {result.resends} + {result.warmup_resends} in warmup, stale answers {result.stale_answers}, "
        f"echo exit {result.echo_exit_code})"
    )


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--role", choices=("plant", "echo"), default="plant", help="plant (default) starts the echo")
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="timed round trips per repeat")
    parser.add_argument("--warmup", type=int, default=DEFAULT_WARMUP, help="untimed round trips first")
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS)
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--qos", choices=("reliable", "best_effort"), default="reliable")
    parser.add_argument("--raw", action="store_true", help="raw=True subscriptions, publish(bytes)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--match-timeout", type=float, default=30.0, help="seconds to wait for discovery")
    parser.add_argument("--count", type=int, default=0,
                        help="echo: exit after this many answers (0: when plant is gone)")
    parser.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "echo":
        return run_echo(
            args.executor,
            args.raw,
            args.qos,
            count=args.count,
            parent_pid=args.parent_pid,
            match_timeout=args.match_timeout,
        )
    result = run_pingpong(
        args.steps,
        args.executor,
        args.raw,
        args.qos,
        args.repeats,
        warmup=args.warmup,
        match_timeout=args.match_timeout,
    )
    _print_result(result, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
