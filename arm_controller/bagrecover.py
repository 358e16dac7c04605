"""Recover a bag whose recorder was killed: every message of every complete MCAP chunk.

A recorder that dies without closing its bag (SIGKILL, OOM killer, power cut of the
process) leaves ``<bag>/<bag>.mcap`` without summary or footer and no ``metadata.yaml``:
rosbags and ``mcap``'s seeking reader refuse it. The data section is intact up to the
last chunk written (rosbags' writer closes a chunk every MiB of messages and writes the
schemas and channels into the chunk where they first appear), so the file can be read
front to back, chunk by chunk, with ``mcap``'s :class:`~mcap.stream_reader.StreamReader`
until the truncated record; those messages are rewritten unchanged (CDR bytes, log
times, topics, types, offered QoS) into a new, complete rosbag2 bag.

    python -m arm_controller.bagrecover BROKEN_BAG [RECOVERED_BAG]

``RECOVERED_BAG`` defaults to ``BROKEN_BAG-recovered``. Prints one line: the messages
recovered per topic and why reading stopped. Exit status 0 when something was recovered,
1 when nothing could be, 2 on bad arguments. The broken bag is left untouched.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos


class RecoveryError(RuntimeError):
    """Nothing could be recovered (one line naming the file)."""


@dataclass
class Recovery:
    source: Path
    output: Path
    counts: dict[str, int] = field(default_factory=dict)
    stopped: str = "end of file"

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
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
    from arm_controller.bagwrite import run_typestore

    return run_typestore()


def recover(source: str | Path, output: str | Path | None = None) -> Recovery:
    """Rewrite every message of every complete chunk of ``source`` into the new bag ``output``."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    source = Path(source)
    if not source.exists():
        raise RecoveryError(f"{source}: no such bag")
    mcap = _mcap_file(source)
    bag_dir = source if source.is_dir() else source.parent
    output = Path(output) if output is not None else bag_dir.with_name(bag_dir.name + "-recovered")
    if output.exists():
        raise RecoveryError(f"{output}: exists already")
    result = Recovery(source, output)
    store = _typestore()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    pending: list[Message] = []  # the messages of the chunk being read (kept only when it is complete)
    writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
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
            except (McapError, EOFError, ValueError, OSError) as exc:
                result.stopped = f"{type(exc).__name__} ({exc or 'a record runs past the end of the file'})"
        _write(writer, store, schemas, channels, connections, pending, result)
    finally:
        writer.close()
    if not result.messages:
        import shutil

        shutil.rmtree(output, ignore_errors=True)
        raise RecoveryError(f"{source}: no complete chunk to recover ({result.stopped})")
    return result


def _write(writer: Writer, store: object, schemas: dict[int, Any], channels: dict[int, Any],
           connections: dict[int, object], messages: list[Any], result: Recovery) -> None:
    """Messages decoded from chunks the reader finished (a chunk is yielded only when whole)."""
    for msg in messages:
        conn = connections.get(msg.channel_id)
        if conn is None:
            channel = channels[msg.channel_id]
            schema = schemas.get(channel.schema_id)
            msgtype = schema.name if schema is not None else channel.topic
            qos_text = channel.metadata.get("offered_qos_profiles", "")
            profiles = parse_qos(qos_text) if qos_text else []
            conn = writer.add_connection(channel.topic, msgtype, typestore=store,  # type: ignore[arg-type]
                                         serialization_format=channel.message_encoding,
                                         offered_qos_profiles=profiles)
            connections[msg.channel_id] = conn
        writer.write(conn, msg.log_time, msg.data)  # type: ignore[arg-type]
        topic = channels[msg.channel_id].topic
        result.counts[topic] = result.counts.get(topic, 0) + 1
    messages.clear()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="arm-bag-recover", description=__doc__.split("\n")[0])
    parser.add_argument("bag", type=Path, help="the broken bag (directory or .mcap file)")
    parser.add_argument("output", type=Path, nargs="?", help="the new bag (default: BAG-recovered)")
    args = parser.parse_args(argv)
    try:
        result = recover(args.bag, args.output)
    except RecoveryError as exc:
        print(f"arm-bag-recover: {exc}", file=sys.stderr)
        return 1
    print(result.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
