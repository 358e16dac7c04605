"""``recorder``: every topic of a run, as received, into a rosbag2 bag with MCAP storage.

Subscriptions are ``raw=True``: the CDR bytes from the wire go into the bag unchanged
(no re-serialization), through rosbags' Writer, which writes metadata.yaml, the offered
QoS profiles of the publishers and the RIHS01 type hashes. The log time of each message
is its header stamp (sim time), so the bag's time axis is the run's. A message with the
same stamp as the previous one on its topic is a lockstep re-send and is skipped (and
counted). Every ``progress_every`` complete steps it publishes how many it holds on
``/recorder_progress`` (std_msgs/UInt64): the plant's flow control (``max_lead_steps``)
keeps the lockstep from outrunning the recorder, so no sample is ever overwritten in a
publisher's history however slow the disk or the CPU share. With ``expected_steps`` > 0
the recorder closes the bag and exits once it has that many messages on each lockstep
topic (and ``expected_clock`` on /clock, which can arrive well after the lockstep under
load); SIGINT/SIGTERM close it cleanly at any time.

Namespaces and remaps: the recorder subscribes to the run's topics by their relative
names (``joint_states``, ...), so ``-r __ns:=/arm`` and ``-r joint_states:=...`` move
them, and the bag records each topic under the name it resolved to
(``/arm/joint_states``); ``/clock`` and ``/diagnostics`` are absolute, as ROS has them.
The readers (:mod:`arm_controller.bags.read`) take a run under any one namespace. Every timer
runs on the steady clock, so ``use_sim_time`` never holds the recorder at step 0.

``/diagnostics`` (diagnostic_msgs/DiagnosticArray: the plant's faults and status) is
recorded too, but it is not a lockstep topic: it counts for no completion, it is not
de-duplicated by stamp (two statuses may share one), and a run without faults has none.
``/joint_trajectory`` (trajectory_msgs/JointTrajectory, the reference of a controller
with ``reference: topic``) is recorded the same way, each message at its header stamp
(at the newest step's time when stamped 0, "start now"); a run with the built-in
reference has none.

The arm, made visible (:mod:`arm_controller.wire.tf`): the plant's ``robot_description``
(std_msgs/String, subscribed transient local, so it comes whenever the recorder joins) is
recorded under the name it resolved to, at the log time of the run's first message (or
the newest one when it comes later), with the offered QoS of its publisher; and ``/tf``
(tf2_msgs/TFMessage, one transform per URDF joint, from the forward kinematics of the
URDF at each recorded ``/joint_states``) at most ``tf_rate`` times a simulated second, each
at its state's stamp. /tf is not a run topic: it counts for no completion.

Killed (SIGKILL, power loss of the process), the recorder leaves an MCAP file without
summary and no metadata.yaml: every chunk written so far (rosbags closes one per MiB of
messages) is intact. ``python -m arm_controller.bags.recover BAG`` rewrites those messages
into a complete bag (docs/hardware.md, "Recovering a bag").

On close the bag gets its run status (:mod:`arm_controller.bags.runstatus`, in custom_data):
``complete`` once it holds ``expected_steps`` on every lockstep topic (or, with
``expected_steps`` 0, an open-ended recording, whenever it is closed); ``diverged`` /
``timed_out`` / ``failed`` when the plant's last /diagnostics said it aborted the run
(with the sim time); ``interrupted`` when closed earlier (SIGINT, SIGTERM, SIGHUP);
``failed`` on a write error, or when the lockstep topics carry more messages than
planned or stamps out of order (cross-talk: another graph on the domain). What the run
was comes from the parameters ``controller_type``, ``trajectory``, ``seed``,
``duration``, ``law_distribution``, ``law_version``, ``law_label`` (the graph passes them;
unknown when left at their defaults).

Every chunk carries its CRC (:class:`arm_controller.bags.write.CrcWriter`) and is
compressed as ``compression`` says (``zstd``, the default, or ``none``). Each channel
carries the offered QoS and the type hash (``topic_type_hash``) its publishers announce
(RIHS01, from the endpoint info, as rosbag2 records it; the typestore's hash of the type
when no publisher announces one). An ``output``
that cannot be created (exists, parent missing, not writable) ends the node at start-up
with one line, exit status 2. A write error during the run (a full disk) is one log
line naming the disk; recording stops, the bag is closed as ``failed`` if the disk lets
the summary through (else left as a killed recorder leaves it, for arm-bag-recover),
and the node exits with status 6 (:data:`arm_controller.wire.EXIT_WRITE_FAILED`).
"""

from __future__ import annotations

import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin
from std_msgs.msg import String, UInt64

from arm_controller import wire
from arm_controller.bags.write import COMPRESSIONS, DEFAULT_COMPRESSION, CrcWriter, run_typestore
from arm_controller.errors import describe_os_error
from arm_controller.nodes import ros_params
from arm_controller.nodes.runtime import run_node
from arm_controller.result import COMPLETE, FAILED, INTERRUPTED, RunStatus
from arm_controller.wire import diagnostics
from arm_controller.wire.cdr import CdrError
from arm_controller.wire.qos import DESCRIPTION_QOS, LOCKSTEP_QOS, PROGRESS_QOS, SENSOR_QOS, TF_QOS
from arm_controller.wire.tf import ArmTransforms, decode_description
from arm_sim.params import ConfigError, param

_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time right after the 4-byte CDR header


def stamp_of(cdr: bytes) -> int:
    """Header stamp (ns) of a CDR message whose first field is a Header or a Time."""
    sec, nsec = _STAMP.unpack_from(cdr, 4)
    return sec * 1_000_000_000 + nsec  # type: ignore[no-any-return]


def _to_bag_qos(profile: object) -> Qos:
    def enum(cls: type, value: object, default: str) -> object:
        name = getattr(value, "name", default).upper()
        return getattr(cls, name, getattr(cls, default))

    def qtime(d: object) -> QosTime:
        ns = int(getattr(d, "nanoseconds", 0))
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=enum(QosHistory, getattr(profile, "history", None), "UNKNOWN"),  # type: ignore[arg-type]
        depth=int(getattr(profile, "depth", 0)),
        reliability=enum(QosReliability, getattr(profile, "reliability", None), "UNKNOWN"),  # type: ignore[arg-type]
        durability=enum(QosDurability, getattr(profile, "durability", None), "UNKNOWN"),  # type: ignore[arg-type]
        deadline=qtime(getattr(profile, "deadline", None)),
        lifespan=qtime(getattr(profile, "lifespan", None)),
        liveliness=enum(QosLiveliness, getattr(profile, "liveliness", None), "UNKNOWN"),  # type: ignore[arg-type]
        liveliness_lease_duration=qtime(getattr(profile, "liveliness_lease_duration", None)),
        avoid_ros_namespace_conventions=bool(getattr(profile, "avoid_ros_namespace_conventions", False)),
    )


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters: where the bag goes, what it records and when it is complete."""

    output: str = field(default="bag", metadata=param("Bag directory to create (must not exist)"))
    expected_steps: int = field(
        default=0, metadata=param("Exit after this many messages per lockstep topic (0: on SIGINT)", minimum=0)
    )
    expected_clock: int = field(
        default=0, metadata=param("With expected_steps: also wait for this many /clock messages", minimum=0)
    )
    progress_every: int = field(
        default=50, metadata=param("Publish /recorder_progress every N recorded steps", minimum=1)
    )
    live_rate: float = field(
        default=0.0, metadata=param(
            "For the live view: republish each recorded lockstep topic on live/<topic> at most this many "
            "times a wall second (0: off), so that only these messages reach the live node", minimum=0.0,
            maximum=10_000.0),
    )
    tf_rate: float = field(
        default=50.0, metadata=param(
            "/tf messages per simulated second, from robot_description and /joint_states (0: no /tf)",
            minimum=0.0, maximum=100_000.0),
    )
    compression: str = field(
        default=DEFAULT_COMPRESSION,
        metadata=param("MCAP chunk compression of the bag (zstd or none)", choices=COMPRESSIONS),
    )
    topics: tuple[str, ...] = field(
        default=tuple(wire.RUN_TOPICS),
        metadata=param("Topics to record (known: " + ", ".join(wire.RUN_TOPICS) + "); each is subscribed in the "
                       "node's namespace, with its remaps (/clock and /diagnostics stay absolute), and recorded "
                       "under the name it resolved to"),
    )
    # What the run is, written into the bag's run status ("" / -1 / 0: unknown).
    controller_type: str = field(default="", metadata=param("The run's controller type (for the run status)"))
    trajectory: str = field(default="", metadata=param("The run's trajectory (for the run status)"))
    seed: int = field(default=-1, metadata=param("The run's noise seed (for the run status; -1: unknown)",
                                                 minimum=-1))
    duration: float = field(default=0.0, metadata=param("The run's planned duration [s] (0: unknown)", minimum=0.0))
    law_distribution: str = field(default="", metadata=param("Distribution that registered the run's law "
                                                             "(for the run status)"))
    law_version: str = field(default="", metadata=param("Version of that distribution (for the run status)"))
    law_label: str = field(default="", metadata=param("The law's label in tables (for the run status)"))


def open_bag(output: str, compression: str = DEFAULT_COMPRESSION) -> CrcWriter:
    """The bag writer for ``output``; ConfigError (one line, exit 2) when it cannot be created."""
    path = Path(output)
    if path.exists() or path.is_symlink():
        raise ConfigError("output", f"{path} exists already; the recorder only creates new bags")
    if not path.parent.is_dir():
        raise ConfigError("output", f"{path.parent}: no such directory (the recorder creates only the bag)")
    writer = CrcWriter(path, version=9, storage_plugin=StoragePlugin.MCAP, compression=compression)
    try:
        writer.open()
    except OSError as exc:
        raise ConfigError("output", f"cannot create the bag: {describe_os_error(exc)}") from None
    return writer


class RecorderNode(Node):
    """``recorder``: the run's topics, raw, into a rosbag2/MCAP bag with its run status."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("recorder", **node_options)
        ros_params.attach(self, node_options)
        ros_params.declare(self, RecorderConfig)
        self.config = ros_params.read(self, RecorderConfig)
        # The bag's path, topics and plan are fixed once it is open.
        ros_params.refuse_changes(self, "recorder parameters are fixed during a recording")
        unknown = [t for t in self.config.topics if t not in wire.RUN_TOPICS]
        if unknown:
            raise ConfigError("topics", f"got {unknown}; expected topics among {', '.join(wire.RUN_TOPICS)}")
        self.done = False
        self.exit_code = 0
        self.typestore = run_typestore()
        self.writer: CrcWriter | None = open_bag(self.config.output, self.config.compression)
        self.connections: dict[str, object] = {}
        self.counts = dict.fromkeys(self.config.topics, 0)
        self.last_stamp: dict[str, int] = {}
        self.skipped = 0
        self.unstamped = 0
        self.disordered = 0  # lockstep messages with a stamp older than their topic's last one
        self.aborted: tuple[str, float, str] | None = None  # the plant's abort (status, sim time, message)
        self.write_error: str | None = None
        self._progress = UInt64()
        self._next_progress = self.config.progress_every
        self.progress_pub = self.create_publisher(
            UInt64, wire.node_topic(wire.RECORDER_PROGRESS), PROGRESS_QOS
        )
        self.subscriptions_by_topic = {
            topic: self.create_subscription(
                _import_type(wire.RUN_TOPICS[topic]), wire.node_topic(topic),
                lambda data, t=topic: self._on_message(t, data), LOCKSTEP_QOS, raw=True,
            )
            for topic in self.config.topics
        }
        # The live view's decimated copies (arm_controller.nodes.live_node): one publish per
        # 1/live_rate wall seconds and topic, so the lockstep's publishers gain no reader.
        self._live: dict[str, Any] = {
            topic: self.create_publisher(_import_type(wire.RUN_TOPICS[topic]), wire.live_topic(topic), SENSOR_QOS)
            for topic in self.config.topics if topic in wire.LOCKSTEP_TOPICS and self.config.live_rate > 0
        }
        self._live_period = 1.0 / self.config.live_rate if self.config.live_rate > 0 else 0.0
        self._live_next = dict.fromkeys(self._live, 0.0)
        # What the bag calls each topic: the name the subscription resolved to (namespace, remaps).
        self.recorded_names = {topic: sub.topic_name for topic, sub in self.subscriptions_by_topic.items()}
        # The arm (arm_controller.wire.tf): robot_description as the plant latches it, and /tf
        # computed from it and the recorded /joint_states, one per 1/tf_rate simulated seconds.
        self.description_sub = self.create_subscription(
            String, wire.node_topic(wire.ROBOT_DESCRIPTION), self._on_description, DESCRIPTION_QOS, raw=True)
        self.arm_names = {wire.ROBOT_DESCRIPTION: self.description_sub.topic_name, wire.TF: wire.TF}
        rate = self.config.tf_rate
        self.arm_tf = ArmTransforms(self.typestore, round(1e9 / rate) if rate > 0 else 0)
        self._tf_on = rate > 0 and wire.JOINT_STATES in self.config.topics
        self._held_description: bytes | None = None  # until the run's first stamp is known
        self.arm_counts = dict.fromkeys(wire.ARM_TOPICS, 0)
        ns = self.get_namespace()  # its plant's and controller's statuses, on the shared /diagnostics
        self.status_name = diagnostics.status_name(ns)
        self._abort_names = (self.status_name, diagnostics.status_name(ns, diagnostics.CONTROLLER))
        # Until every lockstep topic has a publisher, announce nothing: the plant's flow
        # control waits for the first /recorder_progress, so no step runs unrecorded. The
        # timer runs on the steady clock: with use_sim_time the ROS clock stands still
        # until /clock comes, and /clock comes only once the plant has started.
        self.ready = False
        self.readiness = self.create_timer(0.1, self._announce_ready, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {', '.join(self.recorded_names.values())} to {self.config.output}")

    def _announce_ready(self) -> None:
        if not self.ready:
            lockstep = [t for t in wire.LOCKSTEP_TOPICS if t in self.subscriptions_by_topic]
            if any(self.subscriptions_by_topic[t].get_publisher_count() < 1 for t in lockstep):
                return
            self.ready = True
            self.get_logger().info("every lockstep topic has a publisher: ready")
        if self._next_progress == self.config.progress_every:  # nothing recorded yet: repeat it
            self._progress.data = 0
            self.progress_pub.publish(self._progress)
        else:
            self.readiness.cancel()

    def _connection(self, topic: str) -> object:
        conn = self.connections.get(topic)
        if conn is None:
            name = self.recorded_names.get(topic) or self.arm_names[topic]
            infos = self.get_publishers_info_by_topic(name) if topic != wire.TF else []
            # /tf is the recorder's own: recorded with tf2's QoS (a broadcaster's, reliable, volatile)
            profiles = [_to_bag_qos(i.qos_profile) for i in infos] or (
                [_to_bag_qos(TF_QOS)] if topic == wire.TF else [])
            msgtype = wire.RUN_TOPICS.get(topic) or wire.ARM_TOPICS[topic]
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            assert self.writer is not None
            conn = self.writer.add_connection(
                name, msgtype, msgdef=msgdef, rihs01=self._type_hash(name, msgtype, infos),
                offered_qos_profiles=profiles,
            )
            self.connections[topic] = conn
        return conn

    def _type_hash(self, topic: str, msgtype: str, infos: Sequence[Any]) -> str:
        """The RIHS01 hash the publishers of ``topic`` announce; the typestore's when none does."""
        known = self.typestore.hash_rihs01(msgtype)
        announced = {str(i.topic_type_hash) for i in infos if getattr(i.topic_type_hash, "version", 0) == 1}
        if len(announced) == 1:
            (found,) = announced
            if found != known:
                self.get_logger().warning(f"{topic}: publishers announce type hash {found}, "
                                          f"{msgtype} here has {known}: recorded as announced")
            return found
        return known

    def _write(self, topic: str, stamp: int, data: bytes) -> bool:
        """Write one message; on an OSError stop recording (False)."""
        assert self.writer is not None
        try:
            self.writer.write(self._connection(topic), stamp, data)  # type: ignore[arg-type]
        except OSError as exc:
            self.write_error = describe_os_error(exc)
            self.get_logger().error(f"recording stopped: write error: {self.write_error}")
            self.exit_code = wire.EXIT_WRITE_FAILED
            self.done = True
            return False
        return True

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.writer is None or self.write_error is not None:
            return
        stamp = stamp_of(data) if len(data) >= 12 else -1
        if stamp < 0:
            # Not a stamped message of the type (bad input from some publisher): kept as
            # evidence at its topic's last log time, but counted for nothing.
            self.unstamped += 1
            self._write(topic, self.last_stamp.get(topic, 0), data)
            return
        if topic in wire.EVENT_TOPICS:
            self._note_abort(data)
        elif topic in wire.REFERENCE_TOPICS:
            # A planner's trajectory stamped 0 ("start now") is logged at the newest step's time.
            stamp = stamp or max(self.last_stamp.values(), default=0)
        else:
            last = self.last_stamp.get(topic)
            if last == stamp:
                self.skipped += 1
                return
            if last is None or stamp > last:
                self.last_stamp[topic] = stamp  # the newest so far
            else:
                self.disordered += 1
        if self._held_description is not None:  # the run's first stamp: the description goes there
            held, self._held_description = self._held_description, None
            self._write_arm(wire.ROBOT_DESCRIPTION, stamp, held)
        if not self._write(topic, stamp, data):
            return
        if self._tf_on and topic == wire.JOINT_STATES and self.arm_tf.due(stamp):
            self._record_tf(stamp, data)
        live = self._live.get(topic)
        if live is not None:
            now = time.monotonic()
            if now >= self._live_next[topic]:
                self._live_next[topic] = now + self._live_period
                live.publish(data)
        count = self.counts[topic] = self.counts[topic] + 1
        if count < self._next_progress and count < self.config.expected_steps and topic in wire.LOCKSTEP_TOPICS:
            return  # the common case: nothing to announce or check yet
        complete = min(self.counts.get(t, 0) for t in wire.LOCKSTEP_TOPICS if t in self.counts)
        if complete >= self._next_progress:
            self._progress.data = complete
            self.progress_pub.publish(self._progress)
            self._next_progress = complete + self.config.progress_every
        n = self.config.expected_steps
        clock_done = self.counts.get(wire.CLOCK, 0) >= self.config.expected_clock or wire.CLOCK not in self.counts
        if n and clock_done and all(self.counts.get(t, n) >= n for t in wire.LOCKSTEP_TOPICS if t in self.counts):
            self.get_logger().info(f"recorded {n} steps: closing {self.config.output}")
            self.done = True

    def _on_description(self, data: bytes) -> None:
        """The plant's robot_description: recorded, and the arm of /tf from now on."""
        if self.writer is None or self.write_error is not None:
            return
        if self.last_stamp:
            self._write_arm(wire.ROBOT_DESCRIPTION, max(self.last_stamp.values()), data)
        else:
            self._held_description = data
        if not self._tf_on:
            return
        try:
            pending = self.arm_tf.describe(decode_description(data), self.arm_names[wire.ROBOT_DESCRIPTION])
        except (CdrError, ConfigError) as exc:
            self.get_logger().warning(f"no /tf in the bag: {exc}")
            return
        for stamp, tf in pending:
            self._write_arm(wire.TF, stamp, tf)

    def _record_tf(self, stamp: int, state: bytes) -> None:
        try:
            transforms = self.arm_tf.sample(stamp, state)
        except CdrError:
            return  # a state that is not a JointState: recorded as it came, no /tf from it
        for tf_stamp, tf in transforms:
            self._write_arm(wire.TF, tf_stamp, tf)

    def _write_arm(self, topic: str, stamp: int, data: bytes) -> None:
        if self._write(topic, stamp, data):
            self.arm_counts[topic] += 1

    def _note_abort(self, data: bytes) -> None:
        try:
            found = diagnostics.aborted(data, self._abort_names)
        except (CdrError, ValueError, IndexError, struct.error):
            return
        if found is not None:
            self.aborted = found
            if self._controller_failed(data):
                self.done = True  # the law ended the run: close the bag now (failed), nothing more comes

    def _controller_failed(self, data: bytes) -> bool:
        return diagnostics.aborted(data, self._abort_names[1]) is not None

    def run_status(self, writer: CrcWriter) -> RunStatus:
        """The status the bag is closed with (see the module docstring)."""
        cfg = self.config
        lockstep = [t for t in wire.LOCKSTEP_TOPICS if t in self.counts]
        recorded = self.counts.get(wire.CONTROLLER_STATE, min((self.counts[t] for t in lockstep), default=0))
        last = round(max((self.last_stamp.get(t, 0) for t in lockstep), default=0) * 1e-9, 9)
        state = self.connections.get(wire.CONTROLLER_STATE)
        if self.write_error is not None and state is not None:  # what the file holds, not what came
            recorded = writer.counts.get(state.id, 0)  # type: ignore[attr-defined]
            last = round(writer.max_timestamp * 1e-9, 9) if recorded else 0.0
        over = [t for t in lockstep if cfg.expected_steps and self.counts[t] > cfg.expected_steps]
        status, time_s, detail = COMPLETE, last, ""
        if self.write_error is not None:
            status, detail = FAILED, f"write error: {self.write_error}"
        elif self.disordered or over:
            status = FAILED
            detail = (f"cross-talk: {self.disordered} message(s) out of stamp order"
                      + "".join(f", {self.counts[t]} on {t} for {cfg.expected_steps} steps" for t in over)
                      + " (another graph on the ROS domain?)")
        elif self.aborted is not None:
            status, time_s, detail = self.aborted
        elif cfg.expected_steps and not self.done:
            status = INTERRUPTED
            detail = "closed by a signal before every step was recorded"
        return RunStatus(
            status=status, time_s=time_s, planned_steps=cfg.expected_steps, recorded_steps=recorded, detail=detail,
            controller=cfg.controller_type, trajectory=cfg.trajectory, seed=cfg.seed,
            duration_s=cfg.duration or None, law_distribution=cfg.law_distribution, law_version=cfg.law_version,
            law_label=cfg.law_label,
        )

    def close(self) -> None:
        """Write the run status and close the bag (once); log what was recorded."""
        if self.writer is not None:
            writer, self.writer = self.writer, None
            status = self.run_status(writer)
            writer.set_status(status)
            try:
                writer.close()
            except OSError as exc:
                writer.abort()
                self.exit_code = self.exit_code or wire.EXIT_WRITE_FAILED
                self.get_logger().error(
                    f"bag not closed: {describe_os_error(exc)}; what was written is recoverable with "
                    f"arm-bag-recover {self.config.output}")
                return
            counts = ", ".join([f"{self.recorded_names[t]} {c}" for t, c in self.counts.items()]
                               + [f"{self.arm_names[t]} {c}" for t, c in self.arm_counts.items() if c])
            self.get_logger().info(f"bag closed ({status.status}): {counts}; {self.skipped} re-sent message(s) skipped"
                                   + (f", {self.unstamped} unstamped message(s) kept" if self.unstamped else ""))


def _import_type(name: str) -> type:
    package, _, cls = name.split("/")
    module = __import__(f"{package}.msg", fromlist=[cls])
    return getattr(module, cls)  # type: ignore[no-any-return]


def main(args: Sequence[str] | None = None) -> int:
    """``recorder`` executable: record until complete or signalled (exits with its status)."""
    code = run_node(RecorderNode, args)
    if args is None:
        sys.exit(code)
    return code



if __name__ == "__main__":
    main()
