"""arm_controller.nodes.recorder_node, directly: what it records, skips, counts and how it closes.

Most tests hand the node CDR bytes through its subscription callback (no DDS in the
loop: deterministic and fast); one records over the wire. rclpy runs in this process on
a leased domain (DomainLease, LOCALHOST discovery).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt64

from arm_controller import wire
from arm_controller.bags import runstatus
from arm_controller.nodes.recorder_node import RecorderNode, stamp_of
from arm_controller.nodes.runtime import spin_while
from arm_controller.wire.cdr import JointStateCodec
from arm_controller.wire.qos import DESCRIPTION_QOS, LOCKSTEP_QOS
from arm_controller.wire.tf import decode_description, encode_description
from arm_sim.params import ConfigError

TOPICS = ["/joint_states", "/robot_joint_commands"]  # the JointState lockstep pair
CODEC = JointStateCodec(("joint1", "joint2"))
MS = 1_000_000




def recorder(context: Context, output: Path, **values: object) -> RecorderNode:
    given = {"output": str(output), "topics": TOPICS, "progress_every": 2, **values}
    return RecorderNode(context=context, start_parameter_services=False,
                        parameter_overrides=[Parameter(k, value=v) for k, v in given.items()])


def state(stamp: int) -> bytes:
    return CODEC.encode(stamp, (0.1, 0.2), (0.0, 0.0), (1.0, -1.0))


def feed(node: RecorderNode, stamps: list[int], topics: list[str] = TOPICS) -> None:
    for stamp in stamps:
        for topic in topics:
            node._on_message(topic, state(stamp))


def messages(bag: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    with Reader(bag) as reader:
        for connection, timestamp, _raw in reader.messages():
            out.setdefault(connection.topic, []).append(timestamp)
    return out


def test_stamp_of_reads_the_header_stamp() -> None:
    assert stamp_of(state(3 * MS + 7)) == 3 * MS + 7


def test_a_complete_run_is_closed_as_complete_with_resends_skipped(context: Context, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    node = recorder(context, bag, expected_steps=3, controller_type="pid", trajectory="periodic", seed=4)
    try:
        feed(node, [0, MS])
        feed(node, [MS])  # a lockstep re-send: skipped
        assert not node.done and node.skipped == 2
        feed(node, [2 * MS])
        assert node.done and node.counts == {"/joint_states": 3, "/robot_joint_commands": 3}
    finally:
        node.close()
        node.destroy_node()
    assert messages(bag) == {t: [0, MS, 2 * MS] for t in TOPICS}  # log time = header stamp
    status = runstatus.read_status(bag)
    assert status is not None
    assert (status.status, status.planned_steps, status.recorded_steps, status.time_s) == ("complete", 3, 3, 0.002)
    assert (status.controller, status.trajectory, status.seed) == ("pid", "periodic", 4)


def test_closed_early_is_interrupted(context: Context, tmp_path: Path) -> None:
    node = recorder(context, tmp_path / "bag", expected_steps=10)
    try:
        feed(node, [0, MS])
    finally:
        node.close()
        node.destroy_node()
    status = runstatus.read_status(tmp_path / "bag")
    assert status is not None and status.status == "interrupted" and status.recorded_steps == 2


def test_stamps_out_of_order_are_cross_talk_and_fail_the_run(context: Context, tmp_path: Path) -> None:
    node = recorder(context, tmp_path / "bag", expected_steps=3)
    try:
        feed(node, [0, 2 * MS, MS])
        assert node.disordered == 2
    finally:
        node.close()
        node.destroy_node()
    status = runstatus.read_status(tmp_path / "bag")
    assert status is not None and status.status == "failed" and "cross-talk" in status.detail


def test_an_unstamped_message_is_kept_but_counted_for_nothing(context: Context, tmp_path: Path) -> None:
    node = recorder(context, tmp_path / "bag")
    try:
        feed(node, [5 * MS], ["/joint_states"])
        node._on_message("/joint_states", b"\x00\x01\x00\x00junk")
        assert node.unstamped == 1 and node.counts["/joint_states"] == 1
    finally:
        node.close()
        node.destroy_node()
    assert messages(tmp_path / "bag") == {"/joint_states": [5 * MS, 5 * MS]}  # at its topic's last log time
    status = runstatus.read_status(tmp_path / "bag")
    assert status is not None and status.status == "complete"  # open-ended (expected_steps 0): closed is complete


@pytest.mark.parametrize(("setup", "values", "fragment"), [
    ("exists", {}, "exists already"),
    ("no_parent", {}, "no such directory"),
    ("ok", {"topics": ["/joint_states", "/tf"]}, "'/tf'"),
])
def test_refused_at_start_up(context: Context, tmp_path: Path, setup: str, values: dict[str, object],
                             fragment: str) -> None:
    output = tmp_path / "bag"
    if setup == "exists":
        output.mkdir()
    elif setup == "no_parent":
        output = tmp_path / "missing" / "bag"
    with pytest.raises(ConfigError) as info:
        recorder(context, output, **values)
    assert fragment in str(info.value)
    assert setup == "exists" or not output.exists()


def test_records_over_the_wire_and_announces_progress(context: Context, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    node = recorder(context, bag, expected_steps=4)
    source = Node("source", context=context, start_parameter_services=False)
    progress: list[int] = []
    try:
        publishers = {t: source.create_publisher(JointState, t, LOCKSTEP_QOS) for t in TOPICS}
        source.create_subscription(UInt64, "recorder_progress", lambda m: progress.append(m.data), 10)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        executor.add_node(source)
        deadline = time.monotonic() + 20.0
        spin_while(executor, source, lambda: not node.ready and time.monotonic() < deadline, period=0.05)
        assert node.ready, "the recorder never saw a publisher on every lockstep topic"
        for k in range(4):
            for pub in publishers.values():
                pub.publish(state(k * MS))
        spin_while(executor, source, lambda: not (node.done and 4 in progress) and time.monotonic() < deadline,
                   period=0.05)
        assert node.done, node.counts
        assert progress[0] == 0 and 2 in progress and 4 in progress  # ready, then every progress_every steps
        executor.shutdown(timeout_sec=1.0)
    finally:
        node.close()
        node.destroy_node()
        source.destroy_node()
    assert messages(bag) == {t: [0, MS, 2 * MS, 3 * MS] for t in TOPICS}
    status = runstatus.read_status(bag)
    assert status is not None and status.status == "complete"


def test_under_a_namespace_and_remaps_the_bag_records_the_resolved_names(context: Context, tmp_path: Path) -> None:
    node = RecorderNode(
        context=context, start_parameter_services=False, namespace="/cell/arm",
        cli_args=["--ros-args", "-r", "joint_states:=sensors/joint_states"],
        parameter_overrides=[Parameter("output", value=str(tmp_path / "bag")),
                             Parameter("topics", value=[*TOPICS, "/clock", "/diagnostics"])])
    try:
        assert node.recorded_names == {
            "/joint_states": "/cell/arm/sensors/joint_states",
            "/robot_joint_commands": "/cell/arm/robot_joint_commands",
            "/clock": "/clock", "/diagnostics": "/diagnostics"}
        assert node.progress_pub.topic_name == "/cell/arm/recorder_progress"
        feed(node, [0, MS])
    finally:
        node.close()
        node.destroy_node()
    assert set(messages(tmp_path / "bag")) == {"/cell/arm/sensors/joint_states", "/cell/arm/robot_joint_commands"}


def test_live_rate_republishes_one_message_per_period_per_topic(context: Context, tmp_path: Path) -> None:
    # The live view's copies: at most live_rate a wall second, on live/<topic>; off by default.
    assert recorder(context, tmp_path / "off")._live == {}
    node = recorder(context, tmp_path / "bag", live_rate=0.5)  # one per 2 s: a burst gives one
    try:
        published: dict[str, list[bytes]] = {t: [] for t in node._live}
        for topic, pub in node._live.items():
            assert pub.topic_name == "/" + wire.live_topic(topic)
            pub.publish = published[topic].append  # type: ignore[method-assign]
        feed(node, [0, 100_000, 200_000])
        assert set(published) == {t for t in TOPICS if t in wire.LOCKSTEP_TOPICS}
        assert all(len(sent) == 1 for sent in published.values()), published
    finally:
        node.close()
        node.destroy_node()


TWO_LINK = (Path(__file__).resolve().parents[3] / "urdf" / "two_link.urdf").read_text()


def test_the_arm_goes_into_the_bag_its_description_and_tf_at_tf_rate(context: Context, tmp_path: Path) -> None:
    """robot_description before the first state waits for its stamp; /tf once per 1/tf_rate of sim time."""
    pytest.importorskip("pinocchio")
    bag = tmp_path / "bag"
    node = recorder(context, bag, tf_rate=1000.0)  # one /tf per ms of sim time
    try:
        node._on_description(encode_description(TWO_LINK))
        feed(node, [k * MS // 2 for k in range(10)])  # states every 0.5 ms for 5 ms
        assert node.arm_counts == {"/robot_description": 1, "/tf": 5}
    finally:
        node.close()
        node.destroy_node()
    got = {t: sorted(s) for t, s in messages(bag).items()}
    assert got["/robot_description"] == [0] and got["/tf"] == [0, MS, 2 * MS, 3 * MS, 4 * MS]
    with Reader(bag) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/tf"]
        assert conn.msgtype == "tf2_msgs/msg/TFMessage"
        assert conn.ext.offered_qos_profiles[0].reliability.name == "RELIABLE"  # tf2's broadcaster QoS
    status = runstatus.read_status(bag)
    assert status is not None and status.status == "complete"  # /tf counts for no completion


def test_states_before_the_description_get_their_tf_and_tf_rate_0_records_none(context: Context,
                                                                                tmp_path: Path) -> None:
    pytest.importorskip("pinocchio")
    node = recorder(context, tmp_path / "late", tf_rate=1000.0)
    try:
        feed(node, [0, MS, 2 * MS])
        node._on_description(encode_description(TWO_LINK))  # DDS delivered it after three states
        feed(node, [3 * MS])
    finally:
        node.close()
        node.destroy_node()
    got = {t: sorted(s) for t, s in messages(tmp_path / "late").items()}
    assert got["/robot_description"] == [2 * MS] and got["/tf"] == [0, MS, 2 * MS, 3 * MS]
    node = recorder(context, tmp_path / "off", tf_rate=0.0)
    try:
        node._on_description(encode_description(TWO_LINK))
        feed(node, [0, MS])
    finally:
        node.close()
        node.destroy_node()
    assert set(messages(tmp_path / "off")) == {*TOPICS, "/robot_description"}


def test_the_description_latched_before_the_recorder_started_is_recorded(context: Context, tmp_path: Path) -> None:
    """Transient local, as robot_state_publisher has it: a recorder that joins later still gets it."""
    source = Node("describer", context=context, start_parameter_services=False)
    publisher = source.create_publisher(String, "robot_description", DESCRIPTION_QOS)
    publisher.publish(String(data="<robot name='late'/>"))
    node = recorder(context, tmp_path / "bag")
    try:
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        executor.add_node(source)
        deadline = time.monotonic() + 20.0
        spin_while(executor, source, lambda: node._held_description is None and time.monotonic() < deadline,
                   period=0.05)
        executor.shutdown(timeout_sec=1.0)
        assert node._held_description is not None, "robot_description never came"
        feed(node, [5 * MS])
    finally:
        node.close()
        node.destroy_node()
        source.destroy_node()
    with Reader(tmp_path / "bag") as reader:
        found = [(c.topic, t, decode_description(bytes(raw))) for c, t, raw in reader.messages()
                 if c.topic == "/robot_description"]
        (conn,) = [c for c in reader.connections if c.topic == "/robot_description"]
        assert conn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert found == [("/robot_description", 5 * MS, "<robot name='late'/>")]
