"""CrcWriter's own message write (one struct.pack per record) against rosbags' McapWriter.write."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.storage_mcap import McapWriter

from arm_controller.bags import write
from arm_controller.bags.write import CrcWriter, run_typestore

TOPICS = ("/joint_states", "/robot_joint_commands", "/controller_state")


def _write_bag(path: Path, messages: int, compression: str) -> None:
    typestore = run_typestore()
    with CrcWriter(path, compression=compression) as writer:
        conns = [writer.add_connection(t, "std_msgs/msg/String", typestore=typestore) for t in TOPICS]
        for k in range(messages):
            for i, conn in enumerate(conns):
                text = f"step {k} topic {i}".encode()
                # std_msgs/String CDR: header, length, text with NUL (padding left to the length).
                data = b"\x00\x01\x00\x00" + (len(text) + 1).to_bytes(4, "little") + text + b"\x00"
                writer.write(conn, 1_000 + k * 100_000 + i, data)


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_the_bag_is_byte_for_byte_what_rosbags_writes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      compression: str) -> None:
    # Enough messages for several 1 MiB chunks, so the size rule closes chunks on the same message.
    _write_bag(tmp_path / "ours" / "bag", 20_000, compression)
    monkeypatch.setattr(write.CrcMcapWriter, "write", McapWriter.write)
    monkeypatch.setattr(write.CrcWriter, "write", lambda self, c, t, d: super(CrcWriter, self).write(c, t, d))
    _write_bag(tmp_path / "rosbags" / "bag", 20_000, compression)
    ours = tmp_path / "ours" / "bag" / "bag.mcap"
    assert ours.read_bytes() == (tmp_path / "rosbags" / "bag" / "bag.mcap").read_bytes()
    with ours.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 2


def test_every_message_reads_back_with_its_stamp_and_counts(tmp_path: Path) -> None:
    _write_bag(tmp_path / "bag", 3_000, "zstd")
    with AnyReader([tmp_path / "bag"]) as reader:
        seen = [(c.topic, t) for c, t, _ in reader.messages()]
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert len(seen) == 9_000
    assert counts == dict.fromkeys(TOPICS, 3_000)
    assert sorted(t for topic, t in seen if topic == TOPICS[1]) == [1_001 + k * 100_000 for k in range(3_000)]
    with (tmp_path / "bag" / "bag.mcap").open("rb") as f:
        stats = make_reader(f).get_summary().statistics  # type: ignore[union-attr]
    assert stats.message_count == 9_000
    assert (stats.message_start_time, stats.message_end_time) == (1_000, 1_002 + 2_999 * 100_000)
