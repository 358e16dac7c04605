"""``live``: a running graph served to Foxglove through foxglove-sdk's WebSocket server.

Off by default: started by ``arm-experiment --live`` or by hand (``ros2 run
arm_controller live``); then open Foxglove, "Open connection", ``ws://HOST:PORT``
(default ``ws://127.0.0.1:8765``) and the layout in ``docs/foxglove/``. By hand the node
serves its own :class:`LiveServer`; ``arm-experiment --live`` runs one live session for
the whole invocation (:mod:`arm_controller.nodes.live_session`): one server, which a
client connects to once, and one ``live`` node per run on that run's domain. Each run
is announced as it starts (a status message and a ``foxglove.Log`` on ``/runs``) and
clients are told to reset (a new session id), since sim time starts again from 0.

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

The arm is shown too (:mod:`arm_controller.wire.tf`): the plant's ``robot_description``
(subscribed transient local, forwarded on ``/robot_description`` and again once a wall
second, so a client that connects later gets it), and with every ``/joint_states`` it
forwards, the transforms of the URDF's joints at that state on ``/tf`` (tf2_msgs/TFMessage,
what the recorder writes into the bag), which Foxglove's 3D panel draws.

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
from foxglove.channels import LogChannel
from foxglove.messages import Log, LogLevel
from foxglove.websocket import StatusLevel, WebSocketServer
from rclpy.node import Node
from rclpy.subscription import Subscription
from std_msgs.msg import String

from arm_controller import wire
from arm_controller.bags.write import run_typestore
from arm_controller.nodes import ros_params
from arm_controller.nodes.recorder_node import _import_type, stamp_of
from arm_controller.nodes.runtime import run_node
from arm_controller.wire.cdr import CdrError
from arm_controller.wire.qos import DESCRIPTION_QOS, SENSOR_QOS
from arm_controller.wire.tf import ArmTransforms, decode_description
from arm_sim.params import ConfigError, param

# What the layout (docs/foxglove/) plots: /joint_states carries the applied torque (its effort).
DEFAULT_TOPICS = (wire.JOINT_STATES, wire.CONTROLLER_STATE, wire.DIAGNOSTICS)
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
DESCRIPTION_PERIOD = 1.0  # wall s: how often robot_description is sent again (for clients that joined later)
RUNS_CHANNEL = "/runs"  # Foxglove-only channel (foxglove.Log): one message as each run starts
TAPS_NODE = "live_taps"  # the unspun node holding the lockstep subscriptions (a node of the graph)


class LiveServer:
    """foxglove-sdk's WebSocket server and one channel per topic of ``config``; one per process.

    A node forwards into it (:meth:`forward`); the live session of an invocation
    (:mod:`arm_controller.nodes.live_session`) keeps one for all its runs and announces
    each (:meth:`announce`).
    """

    def __init__(self, config: LiveConfig) -> None:
        unknown = [t for t in config.topics if t not in LIVE_TOPICS]
        if unknown:
            raise ConfigError("topics", f"got {unknown}; expected topics among {', '.join(LIVE_TOPICS)}")
        self.config = config
        self.foxglove = foxglove.Context()
        store = self.typestore = run_typestore()
        self.channels: dict[str, foxglove.Channel] = {}
        # The arm (robot_description, and /tf with each /joint_states) beside the run's topics.
        arm_topics = wire.ARM_TOPICS if wire.JOINT_STATES in config.topics else {}
        for topic, msgtype in (*((t, LIVE_TOPICS[t]) for t in config.topics), *arm_topics.items()):
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self.channels[topic] = foxglove.Channel(
                topic, message_encoding="cdr", context=self.foxglove,
                schema=foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode()),
                metadata={"topic_type_hash": store.hash_rihs01(msgtype)},
            )
        self.runs = LogChannel(RUNS_CHANNEL, context=self.foxglove)
        self.announced = 0
        try:
            self.server: WebSocketServer | None = foxglove.start_server(
                name="arm_controller", host=config.host, port=config.port, context=self.foxglove,
                message_backlog_size=config.backlog)
        except Exception as exc:  # foxglove raises its own error types for a port in use or a bad host
            raise ConfigError("port", f"cannot serve on {config.host}:{config.port}: {exc}") from None
        self.port = self.server.port

    def forward(self, topic: str, data: bytes, log_time: int | None = None) -> bool:
        """Log one CDR message on its channel, stamped with its header stamp (or ``log_time``);
        False when nobody listens."""
        channel = self.channels[topic]
        if channel.has_sinks() and (log_time is not None or len(data) >= 12):
            channel.log(data, log_time=stamp_of(data) if log_time is None else log_time)
            return True
        return False

    def announce(self, run: str) -> None:
        """A new run starts (its sim time from 0 again): clients reset their state and are told its name."""
        if self.server is None:
            return
        if self.announced:
            self.server.clear_session()  # the Foxglove app drops the last run's data
        self.announced += 1
        text = f"run {self.announced}: {run}"
        self.server.publish_status(text, StatusLevel.Info, id="run")
        self.runs.log(Log(message=text, level=LogLevel.Info, name="arm_controller"), log_time=0)

    def stop(self) -> bool:
        """Stop the server (once) within :data:`STOP_WAIT` s; False when a client would not let it."""
        server, self.server = self.server, None
        return stop_server(server) if server is not None else True


class LiveNode(Node):
    """``live``: forwards the run's topics, decimated, to Foxglove clients over WebSocket.

    With ``server`` (the live session's) it forwards into that one and leaves it running
    on close; else it serves on its own ``host:port`` and stops the server on close.
    """

    def __init__(self, server: LiveServer | None = None, **node_options: Any) -> None:
        super().__init__("live", **node_options)
        ros_params.attach(self, node_options)
        ros_params.declare(self, LiveConfig)
        self.config = ros_params.read(self, LiveConfig)
        ros_params.refuse_changes(self, "live view parameters are fixed once it runs")
        self.done = False
        self.exit_code = 0
        self.started = time.monotonic()
        self.forwarded = dict.fromkeys(self.config.topics, 0)
        self.owns_server = server is None
        self.server = LiveServer(self.config) if server is None else server
        direct = self.config.source == "direct"
        # Never added to an executor: its samples wait, one deep, for _poll to take them.
        self.taps = Node(TAPS_NODE, context=self.context, start_parameter_services=False,
                         enable_rosout=False) if direct else None
        self.polled: list[tuple[str, Subscription[Any]]] = []
        for topic in self.config.topics:
            if topic not in self.server.channels:
                continue  # the session's server forwards what it was started with
            cls = _import_type(LIVE_TOPICS[topic])
            if not direct and topic not in wire.EVENT_TOPICS:  # the recorder's copies, already decimated
                self.create_subscription(cls, wire.live_topic(topic), self._forwarder(topic), SENSOR_QOS, raw=True)
            elif topic in wire.EVENT_TOPICS:
                self.create_subscription(cls, wire.node_topic(topic), self._forwarder(topic), SENSOR_QOS, raw=True)
            else:  # relative names: under a namespace, the run's topics in it (/clock, /diagnostics absolute)
                assert self.taps is not None
                self.polled.append((topic, self.taps.create_subscription(cls, wire.node_topic(topic), _never,
                                                                         SENSOR_QOS, raw=True)))
        # The arm: robot_description (latched by the plant) and /tf with each forwarded state.
        self.arm_tf = ArmTransforms(self.server.typestore)
        self._arm_lock = threading.Lock()  # the executor (description, states) and the poller (states)
        self._description: bytes | None = None
        self._last_stamp = 0
        if wire.TF in self.server.channels:
            self.forwarded.update(dict.fromkeys(wire.ARM_TOPICS, 0))
            self.create_subscription(String, wire.node_topic(wire.ROBOT_DESCRIPTION), self._on_description,
                                     DESCRIPTION_QOS, raw=True)
        # A plain thread, not an rclpy timer: a timer costs the executor ~0.2 ms a tick
        # (2 % of a core at 100 Hz, measured), the thread's wake-up a few microseconds.
        self._stop = threading.Event()
        self._poller = threading.Thread(target=self._poll_loop, name="live-poll", daemon=True)
        self._poller.start()
        self._closed = False
        if self.owns_server:
            self.get_logger().info(
                f"live view on ws://{self.config.host}:{self.server.port} (Foxglove: Open connection): "
                f"{', '.join(self.config.topics)}, lockstep topics at most {self.config.rate:g} msg/s each")

    def _forwarder(self, topic: str) -> Any:
        def forward(data: bytes) -> None:
            self._forward(topic, data)
        return forward

    def _forward(self, topic: str, data: bytes) -> None:
        if self.server.forward(topic, data):
            self.forwarded[topic] += 1
            if topic == wire.JOINT_STATES and wire.TF in self.server.channels:
                self._forward_tf(data)

    def _forward_tf(self, state: bytes) -> None:
        """The transforms of the arm at a forwarded state, on /tf."""
        with self._arm_lock:
            self._last_stamp = stamp_of(state)
            try:
                transforms = self.arm_tf.sample(self._last_stamp, state)
            except CdrError:
                return
            for stamp, data in transforms:
                if self.server.forward(wire.TF, data, log_time=stamp):
                    self.forwarded[wire.TF] += 1

    def _on_description(self, data: bytes) -> None:
        """The plant's robot_description: forwarded, and the arm of /tf from now on."""
        try:
            text = decode_description(data)
            with self._arm_lock:
                self.arm_tf.describe(text, "robot_description")
                self._description = data
        except (CdrError, ConfigError) as exc:
            self.get_logger().warning(f"the arm is not shown: {exc}")
        self._send_description()

    def _send_description(self) -> None:
        with self._arm_lock:
            data, stamp = self._description, self._last_stamp
        if data is not None and self.server.forward(wire.ROBOT_DESCRIPTION, data, log_time=stamp):
            self.forwarded[wire.ROBOT_DESCRIPTION] += 1

    def _poll_loop(self) -> None:
        """``rate`` times a wall second: take the newest sample of each lockstep topic and forward it."""
        period = 1.0 / self.config.rate
        next_at = time.monotonic()
        describe_at = next_at + DESCRIPTION_PERIOD
        while not self._stop.is_set():
            for topic, sub in self.polled:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is not None:
                    self._forward(topic, taken[0])
            if time.monotonic() >= describe_at:  # for the clients that connected since
                describe_at += DESCRIPTION_PERIOD
                self._send_description()
            next_at = max(next_at + period, time.monotonic())
            self._stop.wait(next_at - time.monotonic())

    def close(self) -> None:
        """Stop forwarding (once), stop the server if it is this node's own, and log what was forwarded."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._poller.join(timeout=1.0)
        if self.taps is not None:
            self.taps.destroy_node()
        drained = self.server.stop() if self.owns_server else True
        counts = ", ".join(f"{t} {n}" for t, n in self.forwarded.items())
        usage = resource.getrusage(resource.RUSAGE_SELF)
        cpu = usage.ru_utime + usage.ru_stime
        what = "live view stopped" if self.owns_server else "live view left the run"
        self.get_logger().info(f"{what}; forwarded {counts}; CPU {cpu:.2f} s "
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
