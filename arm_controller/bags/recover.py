"""Recover a bag whose recorder was killed (used by ``arm-bag-recover``, :mod:`arm_controller.cli.recover`)."""

from __future__ import annotations

import fcntl
import os
import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2 import ReaderError, StoragePlugin
from rosbags.rosbag2.metadata import parse_qos

from arm_controller import wire
from arm_controller.bags.read import BagError, read_metadata
from arm_controller.bags.runstatus import read_status
from arm_controller.bags.write import CrcWriter
from arm_controller.result import INTERRUPTED, RunStatus
from arm_sim import safe_yaml

PROG = "arm-bag-recover"


class RecoveryError(BagError):
    """Nothing could be recovered (one line naming the file); a :class:`BagError`, the bags' one error type."""


class LiveBagError(BagError):
    """The bag is still being recorded: nothing to recover yet (one line; exit status 2)."""


class OutputError(RecoveryError):
    """The recovered bag cannot be written where asked (one line; exit status 2)."""


@dataclass
class Recovery:
    """What :func:`recover` got out of a broken bag: messages per topic and why reading stopped."""

    source: Path
    output: Path
    counts: dict[str, int] = field(default_factory=dict)
    stopped: str = "end of file"
    controller: str = ""
    last_state_ns: int = 0
    status: RunStatus | None = None

    @property
    def messages(self) -> int:
        """Messages recovered, all topics."""
        return sum(self.counts.values())

    def summary(self) -> str:
        """The one line the tool prints: source, output, messages per topic, where reading stopped."""
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.counts.items())) or "nothing"
        return (f"{self.source} -> {self.output}: {self.messages} message(s) ({per_topic}); "
                f"reading stopped at: {self.stopped}")


def _mcap_file(path: Path) -> Path:
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise RecoveryError(f"{path}: expected one .mcap file, found {len(files)}")
    return files[0]


def _typestore() -> object:
    from arm_controller.bags.write import run_typestore

    return run_typestore()


def live_writer(path: Path) -> str | None:
    """Who is still writing the file ``path`` (``process 1234``), None when nobody is.

    A bag written here holds an exclusive ``flock`` while it is open
    (:class:`arm_controller.bags.write.CrcMcapWriter`), which the kernel drops when the
    recorder ends, however it ends; its holder is in ``/proc/locks``. A file opened for
    writing by another program (without the lock) is found among ``/proc/*/fd``."""
    try:
        with path.open("rb") as stream:
            try:
                fcntl.flock(stream.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return _lock_holder(path) or "another process"
            except OSError:
                pass  # no flock here: /proc alone
    except OSError:
        return None  # the reader says what is wrong with it
    return _writer_in_proc(path)


def _lock_holder(path: Path) -> str | None:
    """``process N`` holding a lock on ``path``'s inode, from ``/proc/locks``."""
    info = path.stat()
    inode = f"{os.major(info.st_dev):02x}:{os.minor(info.st_dev):02x}:{info.st_ino}"
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        fields = line.split()
        if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == inode and fields[4].isdigit():
            return f"process {fields[4]}"
    return None


def _writer_in_proc(path: Path) -> str | None:
    """``process N`` with ``path`` open for writing, from ``/proc/*/fd`` (the processes this user may see)."""
    target = str(path.resolve())
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        pid = fd_dir.parent.name
        if pid == str(os.getpid()):
            continue
        try:
            for fd in fd_dir.iterdir():
                if str(fd.readlink()) != target:
                    continue
                flags = (fd_dir.parent / "fdinfo" / fd.name).read_text().split("flags:")[1].split()[0]
                if int(flags, 8) & (os.O_WRONLY | os.O_RDWR):
                    return f"process {pid}"
        except (OSError, IndexError, ValueError):
            continue  # gone, or not ours to look at
    return None


def recover(source: str | Path, output: str | Path | None = None) -> Recovery:
    """Rewrite every message of every complete chunk of ``source`` into the new bag ``output``.

    LiveBagError when ``source`` is still being written (:func:`live_writer`)."""
    source = Path(source)
    if not source.exists():
        raise RecoveryError(f"{source}: no such bag")
    mcap = _mcap_file(source)
    writer = live_writer(mcap)
    if writer is not None:
        raise LiveBagError(f"{mcap}: still being recorded ({writer} has it open for writing); stop the recorder "
                           "first (it closes the bag itself), or recover a copy of the bag as it is now")
    bag_dir = source if source.is_dir() else source.parent
    read_metadata(bag_dir, lenient=True)  # a refused metadata.yaml (aliases, duplicate keys): BagError, first
    output = Path(output) if output is not None else bag_dir.with_name(bag_dir.name + "-recovered")
    if output.exists() or output.is_symlink():
        raise OutputError(f"{output}: exists already")
    if not output.parent.is_dir():
        raise OutputError(f"{output.parent}: no such directory")
    staging = output.parent / f".{output.name}.recovering-{os.getpid()}"
    try:
        staging.mkdir()
    except OSError as exc:
        from arm_controller.errors import describe_os_error

        raise OutputError(f"cannot write {output}: {describe_os_error(exc)}") from None
    try:
        result = _recover_into(source, bag_dir, mcap, staging / output.name)
        (staging / output.name).rename(output)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    staging.rmdir()
    result.output = output
    return result


def _recover_into(source: Path, bag_dir: Path, mcap: Path, output: Path) -> Recovery:
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    result = Recovery(source, output)
    store = _typestore()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    pending: list[Message] = []  # the messages of the chunk being read (kept only when it is complete)
    writer = CrcWriter(output, version=9, storage_plugin=StoragePlugin.MCAP)
    connections: dict[int, object] = {}
    writer.open()
    try:
        with mcap.open("rb") as stream:
            reader = StreamReader(stream, validate_crcs=True)
            try:
                for record in reader.records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        pending.append(record)
                        if len(pending) >= 4096:
                            _write(writer, store, schemas, channels, connections, pending, result)
            except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
                result.stopped = f"{type(exc).__name__} ({exc or 'a record runs past the end of the file'})"
        _write(writer, store, schemas, channels, connections, pending, result)
        if result.messages:
            result.status = recovered_status(bag_dir, result)
            writer.set_status(result.status)
    except BaseException:
        writer.abort()
        raise
    writer.close()
    if not result.messages:
        raise RecoveryError(f"{source}: no complete chunk to recover ({result.stopped})")
    return result


def recovered_status(bag_dir: Path, result: Recovery) -> RunStatus:
    """The recovered bag's run status (see the module docstring)."""
    from arm_controller.bags.runinfo import planned_steps

    recorded = sum(n for topic, n in result.counts.items() if wire.run_topic(topic) == wire.CONTROLLER_STATE)
    original = read_status(bag_dir)
    if original is not None and original.recorded_steps == recorded:
        return original
    planned = planned_steps(bag_dir, original)
    return RunStatus(
        INTERRUPTED, result.last_state_ns * 1e-9, planned, recorded,
        detail=f"recovered by arm-bag-recover from {result.source} (reading stopped at: {result.stopped})",
        controller=result.controller or (original.controller if original else ""),
        trajectory=original.trajectory if original else "", seed=original.seed if original else -1,
        duration_s=original.duration_s if original else None,
    )


def _write(writer: CrcWriter, store: object, schemas: dict[int, Any], channels: dict[int, Any],
           connections: dict[int, object], messages: list[Any], result: Recovery) -> None:
    """Messages decoded from chunks the reader finished (a chunk is yielded only when whole)."""
    for msg in messages:
        conn = connections.get(msg.channel_id)
        if conn is None:
            channel = channels[msg.channel_id]
            schema = schemas.get(channel.schema_id)
            msgtype = schema.name if schema is not None else channel.topic
            profiles = _qos(channel, result.source)
            conn = writer.add_connection(channel.topic, msgtype, typestore=store,  # type: ignore[arg-type]
                                         serialization_format=channel.message_encoding,
                                         offered_qos_profiles=profiles)
            connections[msg.channel_id] = conn
        writer.write(conn, msg.log_time, msg.data)  # type: ignore[arg-type]
        topic = channels[msg.channel_id].topic
        result.counts[topic] = result.counts.get(topic, 0) + 1
        if wire.run_topic(topic) == wire.CONTROLLER_STATE:  # under any namespace
            result.last_state_ns = max(result.last_state_ns, msg.log_time)
            if not result.controller:
                result.controller = _controller_type(msg.data)
    messages.clear()


def _qos(channel: Any, source: Path) -> list[Any]:
    """The channel's offered QoS profiles, its YAML read by :func:`arm_sim.safe_yaml.load`."""
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return parse_qos(safe_yaml.load(text) or []) if text else []
    except safe_yaml.RefusedYamlError as exc:
        raise BagError(f"{source}: channel {channel.topic}: offered_qos_profiles refused: {exc}") from None
    except (yaml.YAMLError, ReaderError, TypeError, KeyError, ValueError) as exc:
        raise BagError(f"{source}: channel {channel.topic}: unreadable offered_qos_profiles ({exc})") from None


def _controller_type(data: bytes) -> str:
    from arm_controller.wire.cdr import CONTROLLER_STATE, CdrError, decode

    try:
        return str(decode(CONTROLLER_STATE, bytes(data))["controller_type"])
    except (CdrError, ValueError, KeyError, IndexError):
        return ""
