"""arm_controller.wire.tf: robot_description and /tf as CDR, and the decimation the recorder uses.

- robot_description's CDR is rosbags' std_msgs/String serialization, both ways;
- a /tf message decodes with the run's typestore into one transform per URDF joint,
  parent -> child, stamped, equal to arm_sim.links at the state's positions (the joint
  order of the state may differ from the chain's);
- ArmTransforms emits one /tf per period of sim time, holds the states that came before
  the description and emits them once it comes, and skips states of other joints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arm_controller import arms, wire
from arm_controller.bags.write import run_typestore
from arm_controller.wire.cdr import JointStateCodec
from arm_controller.wire.tf import ArmTransforms, TfEncoder, decode_description, encode_description
from arm_sim.links import joint_transforms, rotation_matrix
from arm_sim.params import ConfigError

pytest.importorskip("pinocchio", reason="pin (Pinocchio) is not installed")

STORE = run_typestore()
MS = 1_000_000


def test_the_description_is_a_std_msgs_string() -> None:
    text = arms.load("two_link").description
    data = encode_description(text)
    assert data == bytes(STORE.serialize_cdr(STORE.types[wire.STRING_TYPE](data=text), wire.STRING_TYPE))
    assert decode_description(data) == text


def test_a_tf_message_is_the_urdfs_joints_at_the_state() -> None:
    arm = arms.load("ur5e")
    q = np.linspace(-1.0, 1.2, arm.chain.n_joints)
    data = TfEncoder(arm, STORE).encode(3 * MS + 5, q)
    message = STORE.deserialize_cdr(data, wire.TF_MESSAGE_TYPE)
    rot, trans = joint_transforms(arm.links, arm.chain, q)
    assert len(message.transforms) == len(arm.links.edges) == arm.chain.n_joints + 1  # + tool0's fixed joint
    for t, edge, r, p in zip(message.transforms, arm.links.edges, rot, trans, strict=True):
        assert (t.header.stamp.sec, t.header.stamp.nanosec) == (0, 3 * MS + 5)
        assert (t.header.frame_id, t.child_frame_id) == (arm.links.links[edge.parent], arm.links.links[edge.child])
        tr, qr = t.transform.translation, t.transform.rotation
        assert np.allclose([tr.x, tr.y, tr.z], p, atol=1e-15)
        assert np.allclose(rotation_matrix(qr.x, qr.y, qr.z, qr.w), r, atol=1e-12)


def _state(codec: JointStateCodec, stamp: int, q: tuple[float, float]) -> bytes:
    return codec.encode(stamp, q, (0.0, 0.0), (0.0, 0.0))


def test_one_tf_per_period_and_the_states_before_the_description_wait_for_it() -> None:
    arm = arms.load("two_link")
    tf = ArmTransforms(STORE, period_ns=20 * MS)
    codec = JointStateCodec(("joint2", "joint1"))  # another order than the chain's
    out: list[tuple[int, bytes]] = []
    for k in range(0, 100):  # 0.1 s at 1 ms
        stamp = k * MS
        if k == 30:
            out += tf.describe(arm.description, "test")
        if tf.due(stamp):
            out += tf.sample(stamp, _state(codec, stamp, (0.01 * k, -0.02 * k)))
    assert [s for s, _ in out] == [0, 20 * MS, 40 * MS, 60 * MS, 80 * MS]  # 0 and 20 ms waited for the description
    message = STORE.deserialize_cdr(out[2][1], wire.TF_MESSAGE_TYPE)
    rot, trans = joint_transforms(arm.links, arm.chain, np.array([-0.02 * 40, 0.01 * 40]))  # joint1, joint2
    for t, r, p in zip(message.transforms, rot, trans, strict=True):
        tr, qr = t.transform.translation, t.transform.rotation
        assert np.allclose([tr.x, tr.y, tr.z], p) and np.allclose(rotation_matrix(qr.x, qr.y, qr.z, qr.w), r)
    assert not np.allclose(rot[0], np.eye(3))  # joint1 turned by -0.8 rad
    assert tf.arm is not None and tf.arm.joint_names == ("joint1", "joint2")


def test_states_of_other_joints_give_no_tf_and_a_bad_description_is_one_line() -> None:
    tf = ArmTransforms(STORE)
    tf.describe(arms.load("two_link").description, "test")
    assert tf.sample(0, _state(JointStateCodec(("a", "b")), 0, (0.0, 0.0))) == [] and tf.unmatched == 1
    assert len(tf.sample(MS, _state(JointStateCodec(("joint1", "joint2")), MS, (0.0, 0.0)))) == 1  # period 0: all
    with pytest.raises(ConfigError, match=r"parameter 'robot_description': topic: is not a URDF"):
        tf.describe("<robot name='x'><link name='a'/>", "topic")


def test_a_ros_installations_tf2_msgs_definition_is_used_when_there_is_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without one (these wheels), /tf is the typestore's Kilted TFMessage; with one, the installed .msg."""
    import os

    assert STORE.fielddefs[wire.TF_MESSAGE_TYPE][1][0][0] == "transforms"
    (tmp_path / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (tmp_path / "share" / "ament_index" / "resource_index" / "packages" / "tf2_msgs").touch()
    (tmp_path / "share" / "tf2_msgs" / "msg").mkdir(parents=True)
    # A definition that differs from Kilted's, so that it shows which one the typestore took.
    (tmp_path / "share" / "tf2_msgs" / "msg" / "TFMessage.msg").write_text(
        "geometry_msgs/TransformStamped[] transforms\nstring source\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([str(tmp_path), os.environ.get("AMENT_PREFIX_PATH", "")]))
    store = run_typestore()
    assert [name for name, _ in store.fielddefs[wire.TF_MESSAGE_TYPE][1]] == ["transforms", "source"]
    assert store.hash_rihs01(wire.TF_MESSAGE_TYPE) != STORE.hash_rihs01(wire.TF_MESSAGE_TYPE)
