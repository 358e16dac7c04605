"""Writing run bags without ROS: rosbags ``Writer``, MCAP storage, the run's typestore.

The messages have the layouts the nodes publish (``arm_controller.nodes``):

- ``/joint_states`` (``sensor_msgs/JointState``): stamp, joint names, position,
  velocity, effort (the torque applied after backlash);
- ``/robot_joint_commands`` (``sensor_msgs/JointState``): stamp of the answered state,
  joint names, effort = the command U (position and velocity empty);
- ``/controller_state`` (``arm_msgs/ControllerState``): every field of one control step.

Log time = header stamp, as the recorder writes it. :func:`run_typestore` is the ROS-free
typestore of every bag (Kilted plus ``arm_msgs/ControllerState``, read from the installed
arm_msgs or the source tree); the recorder and live nodes use it too.

Every bag we write goes through :class:`CrcWriter`: rosbags' MCAP writer leaves each
chunk's CRC at 0 ("not computed"); ours fills in the CRC32 of the chunk's records
(rosbags' and mcap's readers then check it). Its file is written unbuffered, so a write
error (ENOSPC) surfaces at once: the chunk that failed is cut off the file and its
messages are taken out of the counts, so the file ends on a whole record (what
arm-bag-recover reads) and, if the disk then lets the summary through, the bag closes
valid with what was written before. A run status goes into ``custom_data``
(:mod:`arm_controller.bags.runstatus`).

What rosbag2 writes and rosbags leaves out, :class:`CrcWriter` adds:

- chunk compression: zstd by default (:data:`DEFAULT_COMPRESSION`; ``"none"`` writes
  the chunks as they are), as rosbag2's ``zstd_fast`` / ``compression: Zstd`` storage
  presets; the chunk CRC is over the uncompressed records, as MCAP specifies, and
  ``metadata.yaml``'s ``compression_mode`` stays ``""`` (the compression is the
  storage's own, as rosbag2 records it);
- ``topic_type_hash`` (``RIHS01_<hex>``, REP 2011) in each MCAP channel's metadata,
  beside ``offered_qos_profiles``, as rosbag2's MCAP storage writes it and reads it back;
- ``ros_distro``: :func:`ros_distro` instead of rosbags' ``rosbags``.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib.metadata
import json
import os
import re
import struct
from binascii import crc32
from collections import defaultdict
from collections.abc import Sequence
from io import BytesIO
from pathlib import Path
from types import MappingProxyType, TracebackType
from typing import Any, Literal

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, PendingChunk, write_channel, write_string
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from arm_controller import wire
from arm_controller.bags.runstatus import to_custom_data
from arm_controller.controllers.base import ControlOutput
from arm_controller.controllers.blocks.rbf import weight_norm
from arm_controller.result import RunStatus
from arm_controller.trajectories import ReferenceSample

TOPIC_TYPES = {t: wire.TOPIC_TYPES[t] for t in wire.LOCKSTEP_TOPICS}  # the topics a RunBagWriter writes
_EMPTY = np.zeros(0, dtype=np.float64)


_CHUNK_CRC_OFFSET = 1 + 8 + 24  # opcode, record length, start time, end time, uncompressed size
# An MCAP Message record's head: opcode 0x05, record length, channel id, sequence 0, log and
# publish time (both the stamp): the bytes rosbags' McapWriter.write builds field by field.
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIELDS = 2 + 4 + 8 + 8
_CHUNK_SIZE = 2**20  # a chunk is closed once its records pass this size, as rosbags does

COMPRESSIONS = ("zstd", "none")  # MCAP chunk compression of the bags written here
DEFAULT_COMPRESSION = "zstd"

# rclpy's major version -> the ROS 2 distribution it belongs to (when ROS_DISTRO is unset).
_RCLPY_DISTROS = {3: "humble", 4: "iron", 7: "jazzy", 9: "kilted"}
_ROSBAGS_DISTRO = re.compile(r"^(\s*ros_distro:) rosbags$", re.MULTILINE)


def ros_distro() -> str:
    """The ROS 2 distribution for a bag's ``ros_distro``, as rosbag2 records it.

    ``ROS_DISTRO`` from the environment (what a sourced ROS 2 installation sets, and
    what rosbag2 reads); else the distribution of the installed rclpy, told by its major
    version (the PyPI wheels set no ROS_DISTRO: ``ros-rclpy`` 9.x is Kilted); else
    ``unknown``."""
    distro = os.environ.get("ROS_DISTRO", "").strip()
    if distro:
        return distro
    for dist in ("ros-rclpy", "rclpy"):
        try:
            major = int(importlib.metadata.version(dist).split(".")[0])
        except (importlib.metadata.PackageNotFoundError, ValueError):
            continue
        return _RCLPY_DISTROS.get(major, "unknown")
    return "unknown"


def _with_distro(metadata_text: str) -> str:
    """rosbags' metadata YAML with ``ros_distro`` set to :func:`ros_distro`."""
    distro = ros_distro()
    value = distro if re.fullmatch(r"[A-Za-z0-9_.-]+", distro) else json.dumps(distro)
    return _ROSBAGS_DISTRO.sub(lambda m: f"{m.group(1)} {value}", metadata_text)


def check_compression(value: str, key: str = "compression") -> str:
    """``value`` if it is one of :data:`COMPRESSIONS`, else ValueError naming ``key``."""
    if value not in COMPRESSIONS:
        raise ValueError(f"{key}: got {value!r}; expected one of {', '.join(COMPRESSIONS)}")
    return value


class _WriteAll:
    """An unbuffered binary file whose ``write`` writes everything or raises."""

    def __init__(self, raw: Any) -> None:
        self.raw = raw

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast("B")
        while view:
            written = self.raw.write(view)
            if not written:
                raise OSError(28, os.strerror(28), getattr(self.raw, "name", None))
            view = view[written:]
        return len(data)

    def tell(self) -> int:
        return int(self.raw.tell())

    def seek(self, offset: int, whence: int = 0) -> int:
        return int(self.raw.seek(offset, whence))

    def truncate(self, size: int) -> int:
        return int(self.raw.truncate(size))

    def close(self) -> None:
        """Close the file."""
        self.raw.close()


class CrcMcapWriter(McapWriter):
    """rosbags' MCAP storage writer, with the chunk CRCs filled in and write errors contained."""

    def __init__(self, path: Path, compression: Any) -> None:
        super().__init__(path, compression)
        self.bio.flush()
        raw = self.bio.detach()
        # Held while the file is written (the kernel drops it with the process, however it ends):
        # arm-bag-recover tells a live bag by it. A file system without flock: it looks in /proc.
        with contextlib.suppress(OSError):
            fcntl.flock(raw.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        self.bio = _WriteAll(raw)  # type: ignore[assignment]
        self.dropped: dict[int, int] = {}  # channel id -> messages of a chunk that could not be written
        self.written_end_time = 0

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Add a channel with the metadata rosbag2 writes: offered QoS and the RIHS01 type hash."""
        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles), ("topic_type_hash", connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        ext = connection.ext
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     ext.serialization_format, metadata.getvalue()))  # type: ignore[union-attr]
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)  # type: ignore[arg-type]

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Append one Message record to the pending chunk: rosbags' bytes, in one pack.

        The recorder writes every lockstep message (three per step): rosbags' own
        write builds the record in a BytesIO field by field."""
        self.message_start_time = min(self.message_start_time, timestamp)
        self.message_end_time = max(self.message_end_time, timestamp)
        cid = connection.id
        self.channel_stats[cid] += 1
        chunk = self.chunk
        chunk.message_start_time = min(chunk.message_start_time, timestamp)
        chunk.message_end_time = max(chunk.message_end_time, timestamp)
        bio = chunk.bio
        chunk.msgs[cid].append((timestamp, bio.tell()))
        bio.write(_MESSAGE_HEAD.pack(0x05, _MESSAGE_FIELDS + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > _CHUNK_SIZE:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Write the pending chunk with its CRC; on an OSError cut it off and drop its messages."""
        start, known = self.bio.tell(), len(self.chunks)
        pending = self.chunk
        crc = crc32(pending.bio.getbuffer())
        try:
            super().close_chunk()
            self.bio.seek(start + _CHUNK_CRC_OFFSET)
            self.bio.write(crc.to_bytes(4, "little"))
            self.bio.seek(0, 2)
        except OSError:
            del self.chunks[known:]
            self.bio.truncate(start)
            self.bio.seek(start)
            for cid, msgs in pending.msgs.items():
                self.dropped[cid] = self.dropped.get(cid, 0) + len(msgs)
                self.channel_stats[cid] -= len(msgs)
            self.message_end_time = self.written_end_time
            self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
            raise
        self.written_end_time = max(self.written_end_time, pending.message_end_time)

    def close(self, version: int, metadata: str) -> None:
        """The summary; when it cannot be written, the file is cut back to its last chunk."""
        if self.chunk.bio.tell():
            self.close_chunk()
        end = self.bio.tell()
        try:
            super().close(version, _with_distro(metadata))
        except OSError:
            self.bio.truncate(end)
            raise


class CrcWriter(Writer):
    """rosbags' rosbag2 ``Writer`` with :class:`CrcMcapWriter` as its MCAP storage.

    A write that fails leaves the counts and the time range as the file holds them
    (the messages of the failed chunk are not in the bag); the error propagates."""

    STORAGE_PLUGINS = MappingProxyType({**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: CrcMcapWriter})

    def __init__(self, path: Path | str, version: Literal[8, 9] = 9,
                 storage_plugin: StoragePlugin = StoragePlugin.MCAP, *, compression: str = DEFAULT_COMPRESSION) -> None:
        super().__init__(Path(path), version=version, storage_plugin=storage_plugin)
        if check_compression(compression) == "zstd":
            self.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._checked: set[int] = set()  # id() of the connections rosbags' write has accepted once

    def set_status(self, status: RunStatus) -> None:
        """Store ``status`` in the bag's custom data (written when the bag closes)."""
        for key, value in to_custom_data(status).items():
            self.set_custom_data(key, value)

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message; a failed write names the bag and leaves the counts right.

        After rosbags' write has accepted a connection once (open bag, known connection),
        its messages skip that check (a scan of every connection by equality): what it
        does besides is done here."""
        try:
            storage = self.storage
            if id(connection) in self._checked and storage is not None:
                storage.write(connection, timestamp, data)
                self.counts[connection.id] += 1
                self.min_timestamp = min(self.min_timestamp, timestamp)
                self.max_timestamp = max(self.max_timestamp, timestamp)
            else:
                super().write(connection, timestamp, data)
                if self.compression_mode != CompressionMode.MESSAGE:
                    self._checked.add(id(connection))  # kept alive by self.connections
        except OSError as exc:
            self.counts[connection.id] += 1  # this message is among the dropped ones, not yet counted
            self._take_back_dropped()
            raise self._named(exc) from exc

    def close(self) -> None:
        """Close the bag (``ros_distro`` set in metadata.yaml too); a failed close names the bag."""
        try:
            super().close()
            text = self.metapath.read_text("utf8")
            tmp = self.metapath.with_suffix(".yaml.tmp")
            tmp.write_text(_with_distro(text), "utf8")
            tmp.replace(self.metapath)
        except OSError as exc:
            self._take_back_dropped()
            raise self._named(exc) from exc

    def _named(self, exc: OSError) -> OSError:
        """``exc`` with the bag as its file name when it has none (a write on an open file)."""
        return exc if exc.filename is not None else OSError(exc.errno, exc.strerror, str(self.path))

    def abort(self) -> None:
        """Close the file as it is (no summary, no metadata.yaml): what arm-bag-recover reads."""
        storage, self.storage = self.storage, None
        if storage is not None:
            storage.abort()  # type: ignore[attr-defined]

    def _take_back_dropped(self) -> None:
        storage = self.storage
        if isinstance(storage, CrcMcapWriter):
            for cid, n in storage.dropped.items():
                self.counts[cid] -= n
            storage.dropped.clear()
            self.max_timestamp = min(self.max_timestamp, storage.written_end_time)


def controller_state_msgdef() -> str:
    """ControllerState.msg text, from the installed arm_msgs (or the source tree)."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("arm_msgs")) / "msg" / "ControllerState.msg")
    except Exception:  # not in an ament prefix: fall back to the source tree
        pass
    candidates.append(Path(__file__).resolve().parents[2] / "arm_msgs" / "msg" / "ControllerState.msg")
    for path in candidates:
        if path.is_file():
            return path.read_text()
    raise FileNotFoundError("arm_msgs/msg/ControllerState.msg not found")


def installed_definition(msgtype: str) -> str | None:
    """The ``.msg`` text of ``msgtype`` in a ROS installation (``share/<pkg>/msg/`` of the ament index), else None."""
    package, _, name = msgtype.split("/")
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(package)) / "msg" / f"{name}.msg"
    except Exception:  # the package is not in the ament index (tf2_msgs has no wheel), or there is no index
        return None
    return path.read_text() if path.is_file() else None


def run_typestore() -> Typestore:
    """The Kilted typestore plus arm_msgs/ControllerState, and a ROS installation's tf2_msgs/TFMessage.

    tf2_msgs has no wheel on PyPI: /tf is written with the typestore's definition (Kilted's),
    or with the installed package's when a ROS installation provides it (sourced: the
    ament index has it), so a bag's /tf is the type that installation's tools read."""
    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg(controller_state_msgdef(), wire.CONTROLLER_STATE_TYPE))
    installed = installed_definition(wire.TF_MESSAGE_TYPE)
    if installed is not None:
        for table in (store.fielddefs, store.types, store.cache):
            table.pop(wire.TF_MESSAGE_TYPE, None)  # type: ignore[attr-defined]
        store.register(get_types_from_msg(installed, wire.TF_MESSAGE_TYPE))
    return store


def _f64(values: Sequence[float]) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.asarray(values, dtype=np.float64) if len(values) else _EMPTY


class RunBagWriter:
    """A new rosbag2/MCAP bag holding the three lockstep topics of a run.

    Use as a context manager; ``add_connection`` may pass the offered QoS profiles of
    an original bag (rosbags ``Qos`` objects) to keep them. ``compression``: one of
    :data:`COMPRESSIONS`."""

    def __init__(self, path: Path, typestore: Typestore | None = None, compression: str = DEFAULT_COMPRESSION) -> None:
        self.path = Path(path)
        self.typestore = typestore or run_typestore()
        self._writer = CrcWriter(self.path, compression=compression)
        self._connections: dict[str, Connection] = {}
        t = self.typestore.types
        self._JointState = t[wire.JOINT_STATE_TYPE]
        self._ControllerState = t[wire.CONTROLLER_STATE_TYPE]
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]

    def __enter__(self) -> RunBagWriter:
        self._writer.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._writer.close()

    def set_status(self, status: RunStatus) -> None:
        """The run status written into the bag's custom_data on close."""
        self._writer.set_status(status)

    def add_connection(self, topic: str, msgtype: str | None = None, offered_qos_profiles: Sequence[Any] = ()) -> None:
        """Add ``topic`` (its type from TOPIC_TYPES unless given) with the offered QoS."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype or TOPIC_TYPES[topic], typestore=self.typestore,
            offered_qos_profiles=list(offered_qos_profiles),
        )

    def _conn(self, topic: str) -> Connection:
        if topic not in self._connections:
            self.add_connection(topic)
        return self._connections[topic]

    def write_raw(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """CDR bytes as they are (e.g. copied from another bag)."""
        self._writer.write(self._conn(topic), stamp_ns, data)

    def _header(self, stamp_ns: int) -> Any:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self._Header(stamp=self._Time(sec=sec, nanosec=nsec), frame_id="")

    def joint_state(
        self, stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
        velocity: Sequence[float] = (), effort: Sequence[float] = (),
    ) -> Any:
        """A ``sensor_msgs/JointState`` message object of the run's typestore."""
        return self._JointState(
            header=self._header(stamp_ns), name=list(names), position=_f64(position),
            velocity=_f64(velocity), effort=_f64(effort),
        )

    def write_message(self, topic: str, stamp_ns: int, message: Any) -> bytes:
        """Serialize ``message`` (CDR, little endian) and write it; returns the bytes."""
        data = bytes(self.typestore.serialize_cdr(message, message.__msgtype__))
        self._writer.write(self._conn(topic), stamp_ns, data)
        return data

    def write_joint_state(
        self, stamp_ns: int, names: Sequence[str], position: Sequence[float],
        velocity: Sequence[float], effort: Sequence[float],
    ) -> None:
        """One ``/joint_states`` message, as the plant publishes it."""
        self.write_message(wire.JOINT_STATES, stamp_ns, self.joint_state(stamp_ns, names, position, velocity, effort))

    def write_command(self, stamp_ns: int, names: Sequence[str], effort: Sequence[float]) -> None:
        """The controller's command: names and effort only, as the controller node sends it."""
        self.write_message(wire.COMMANDS, stamp_ns, self.joint_state(stamp_ns, names, (), (), effort))

    def write_controller_state(
        self, stamp_ns: int, *, controller_type: str, step: int, names: Sequence[str],
        position: Sequence[float], reference: ReferenceSample, out: ControlOutput,
        term_names: Sequence[str], nn_weights: Sequence[float] = (),
    ) -> None:
        """One control step, with the fields the controller node fills in (terms named ``term_names``)."""
        q, v = position, out.velocity
        qd, qd_dot, qdd = reference
        msg = self._ControllerState(
            header=self._header(stamp_ns), controller_type=controller_type, step=int(step), dt=float(out.dt),
            joint_names=list(names), position=_f64(q), velocity=_f64(v),
            reference_position=_f64(qd), reference_velocity=_f64(qd_dot), reference_acceleration=_f64(qdd),
            error=_f64((q[0] - qd[0], q[1] - qd[1])),
            velocity_error=_f64((v[0] - qd_dot[0], v[1] - qd_dot[1])),
            effort=_f64(out.effort), term_names=list(term_names), terms=_f64(out.terms),
            nn_weight_norm=weight_norm(nn_weights), nn_weights=_f64(nn_weights),
        )
        self.write_message(wire.CONTROLLER_STATE, stamp_ns, msg)
