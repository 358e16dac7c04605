"""``live``: a running graph served to Foxglove through foxglove-sdk's WebSocket server.

Off by default: started by ``arm-experiment --live`` (one more process of the graph) or
by hand (``ros2 run arm_controller live``); then open Foxglove, "Open connection",
``ws://HOST:PORT`` (default ``ws://127.0.0.1:8765``) and the layout in
``docs/foxglove/``.

The lockstep topics are decimated to ``rate`` messages per wall-clock second each. With
``source: recorder`` (the default, what ``arm-experiment --live`` runs) the recorder,
which receives every message anyway, republishes one per ``1/rate`` wall seconds on
``live/<topic>`` (its ``live_rate``), so the lockstep's publishers gain no reader and
this node sees only the decimated copies. With ``source: direct`` (no recorder, e.g. on
hardware) the topics themselves are subscribed raw, best effort, newest only
(:data:`~arm_controller.wire.qos.SENSOR_QOS`), by a second node, ``live_taps``, that no
executor spins, so each sample only replaces the previous one in the middleware's one-
deep history; a thread of ``live`` takes the newest sample of each topic ``rate`` times
a wall second. Either way a reliable lockstep publisher never waits for this node, and a
slow browser loses samples here, never in the run. ``/diagnostics`` (faults, seldom) is
subscribed by ``live`` itself and forwarded whole. The CDR bytes go to Foxglove
unchanged on a channel of the same name (encoding ``cdr``, schema ``ros2msg`` from the
run's typestore, the RIHS01 type hash in the channel metadata), with the header stamp
(sim time) as log time. Nothing is forwarded while no client is connected.

Each client has a bounded queue (``backlog`` messages, foxglove-sdk's
``message_backlog_size``): a client that reads slower than the node forwards loses the
oldest messages, and one that stops reading altogether is dropped when its control queue
fills. SIGINT and SIGTERM stop the server and end the node with status 0 within a second
whatever its clients do, like every node (:func:`arm_controller.nodes.runtime.run_node`):
foxglove-sdk's ``stop()`` waits for every client's socket to drain, for ever for a client
that does not read, so it is given :data:`STOP_WAIT` s and then left to the process's
exit, which closes those sockets. A port that cannot be bound is one line, exit status 2.
"""

from __future__ import annotations

import os
import resource
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import foxglove
from foxglove.websocket import WebSocketServer
from rclpy.node import Node
from rclpy.subscription import Subscription

from arm_controller import wire
from arm_controller.bags.write import run_typestore
from arm_controller.nodes import ros_params
from arm_controller.nodes.recorder_node import _import_type, stamp_of
from arm_controller.nodes.runtime import run_node
from arm_controller.wire.qos import SENSOR_QOS
from arm_sim.params import ConfigError, param

# /controller_state has what the layout plots but the applied torque; /joint_states (also the
# plant's lockstep output) doubles the cost of a watched live view (CPU +24 % instead of +5.5 %
# per lockstep step, bench/live.py), so it is forwarded only when asked for.
DEFAULT_TOPICS = (wire.CONTROLLER_STATE, wire.DIAGNOSTICS)
LIVE_TOPICS = {t: wire.RUN_TOPICS[t] for t in (*wire.LOCKSTEP_TOPICS, *wire.EVENT_TOPICS)}


@dataclass(frozen=True)
class LiveConfig:
    """The live view's parameters: where it listens, what it forwards and how often."""

    host: str = field(default="127.0.0.1", metadata=param("Address the WebSocket server binds to"))
    port: int = field(default=8765, metadata=param("WebSocket port (0: any free port, logged)",
                                                   minimum=0, maximum=65535))
    rate: float = field(default=100.0, metadata=param(
        "Messages per wall-clock second forwarded per lockstep topic", minimum=0.0, maximum=10_000.0,
        minimum_open=True))
    source: str = field(default="recorder", metadata=param(
        "Where the lockstep topics come from: recorder (its decimated copies on live/<topic>; set the "
        "recorder's live_rate) or direct (the topics themselves: every message reaches this node)",
        choices=("recorder", "direct")))
    topics: tuple[str, ...] = field(
        default=DEFAULT_TOPICS, metadata=param("Topics to forward (known: " + ", ".join(LIVE_TOPICS) + ")"))
    backlog: int = field(default=256, metadata=param(
        "Messages queued per WebSocket client; a slow client loses the oldest, one that stops reading is "
        "dropped", minimum=16, maximum=1_000_000))


STOP_WAIT = 0.5  # wall s: longest wait for foxglove-sdk's server to stop (a client that does not read)
TAPS_NODE = "live_taps"  # the unspun node holding the lockstep subscriptions (a node of the graph)


class LiveNode(Node):
    """``live``: forwards the run's topics, decimated, to Foxglove clients over WebSocket."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("live", **node_options)
        ros_params.declare(self, LiveConfig)
        self.config = ros_params.read(self, LiveConfig)
        ros_params.refuse_changes(self, "live view parameters are fixed once it runs")
        unknown = [t for t in self.config.topics if t not in LIVE_TOPICS]
        if unknown:
            raise ConfigError("topics", f"got {unknown}; expected topics among {', '.join(LIVE_TOPICS)}")
        self.done = False
        self.exit_code = 0
        self.started = time.monotonic()
        self.forwarded = dict.fromkeys(self.config.topics, 0)
        self.foxglove = foxglove.Context()
        store = run_typestore()
        self.channels: dict[str, foxglove.Channel] = {}
        for topic in self.config.topics:
            msgtype = LIVE_TOPICS[topic]
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self.channels[topic] = foxglove.Channel(
                topic, message_encoding="cdr", context=self.foxglove,
                schema=foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode()),
                metadata={"topic_type_hash": store.hash_rihs01(msgtype)},
            )
        self.server: WebSocketServer | None = None
        try:
            self.server = foxglove.start_server(name="arm_controller", host=self.config.host, port=self.config.port,
                                                context=self.foxglove, message_backlog_size=self.config.backlog)
        except Exception as exc:  # foxglove raises its own error types for a port in use or a bad host
            raise ConfigError("port", f"cannot serve on {self.config.host}:{self.config.port}: {exc}") from None
        direct = self.config.source == "direct"
        # Never added to an executor: its samples wait, one deep, for _poll to take them.
        self.taps = Node(TAPS_NODE, context=self.context, start_parameter_services=False,
                         enable_rosout=False) if direct else None
        self.polled: list[tuple[str, Subscription[Any]]] = []
        for topic in self.config.topics:
            cls = _import_type(LIVE_TOPICS[topic])
            if not direct and topic not in wire.EVENT_TOPICS:  # the recorder's copies, already decimated
                self.create_subscription(cls, wire.live_topic(topic), self._forwarder(topic), SENSOR_QOS, raw=True)
            elif topic in wire.EVENT_TOPICS:
                self.create_subscription(cls, wire.node_topic(topic), self._forwarder(topic), SENSOR_QOS, raw=True)
            else:  # relative names: under a namespace, the run's topics in it (/clock, /diagnostics absolute)
                assert self.taps is not None
                self.polled.append((topic, self.taps.create_subscription(cls, wire.node_topic(topic), _never,
                                                                         SENSOR_QOS, raw=True)))
        # A plain thread, not an rclpy timer: a timer costs the executor ~0.2 ms a tick
        # (2 % of a core at 100 Hz, measured), the thread's wake-up a few microseconds.
        self._stop = threading.Event()
        self._poller = threading.Thread(target=self._poll_loop, name="live-poll", daemon=True)
        self._poller.start()
        self.get_logger().info(
            f"live view on ws://{self.config.host}:{self.server.port} (Foxglove: Open connection): "
            f"{', '.join(self.config.topics)}, lockstep topics at most {self.config.rate:g} msg/s each")

    def _forwarder(self, topic: str) -> Any:
        def forward(data: bytes) -> None:
            self._forward(topic, data)
        return forward

    def _forward(self, topic: str, data: bytes) -> None:
        channel = self.channels[topic]
        if channel.has_sinks() and len(data) >= 12:
            channel.log(data, log_time=stamp_of(data))
            self.forwarded[topic] += 1

    def _poll_loop(self) -> None:
        """``rate`` times a wall second: take the newest sample of each lockstep topic and forward it."""
        period = 1.0 / self.config.rate
        next_at = time.monotonic()
        while not self._stop.is_set():
            for topic, sub in self.polled:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is not None:
                    self._forward(topic, taken[0])
            next_at = max(next_at + period, time.monotonic())
            self._stop.wait(next_at - time.monotonic())

    def close(self) -> None:
        """Stop the WebSocket server (once) and log what was forwarded."""
        server, self.server = self.server, None
        if server is not None:
            self._stop.set()
            self._poller.join(timeout=1.0)
            if self.taps is not None:
                self.taps.destroy_node()
            drained = stop_server(server)
            counts = ", ".join(f"{t} {n}" for t, n in self.forwarded.items())
            usage = resource.getrusage(resource.RUSAGE_SELF)
            cpu = usage.ru_utime + usage.ru_stime
            self.get_logger().info(f"live view stopped; forwarded {counts}; CPU {cpu:.2f} s "
                                   f"in {time.monotonic() - self.started:.1f} s"
                                   + ("" if drained else f"; a client that did not read was dropped after "
                                                         f"{STOP_WAIT:g} s"))


def stop_server(server: WebSocketServer, wait: float = STOP_WAIT) -> bool:
    """Stop ``server`` within ``wait`` s; False when a client's socket would not drain in that time.

    ``stop()`` releases the GIL while it waits for the clients, so a daemon thread runs it
    and the process can end meanwhile: its exit closes the sockets of the clients left.
    """
    stopper = threading.Thread(target=server.stop, name="live-stop", daemon=True)
    stopper.start()
    stopper.join(wait)
    if stopper.is_alive():
        _ABANDONED.set()
    return not stopper.is_alive()


_ABANDONED = threading.Event()  # a server's stop() was left running: see exit_now


def exit_now(code: int) -> None:
    """End the process with ``code``; at once when a server's stop was abandoned.

    The interpreter's finalisation then waits about a second for foxglove-sdk's runtime
    (measured: 0.95 s after the last atexit handler); everything of ours is closed by then.
    """
    if _ABANDONED.is_set():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def _never(_data: bytes) -> None:
    """The callback of a polled subscription (no executor ever calls it)."""


def main(args: Sequence[str] | None = None) -> int:
    """``live`` executable: serve the graph to Foxglove until signalled (exits with its status)."""
    code = run_node(LiveNode, args)
    if args is None:
        exit_now(code)
    return code


if __name__ == "__main__":
    main()
