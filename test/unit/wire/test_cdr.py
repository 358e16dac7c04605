"""The hand-written CDR codecs against rosbags' serializer and rclpy's (de)serializer."""

from __future__ import annotations

import random

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from arm_controller.bags.write import run_typestore
from arm_controller.wire.cdr import (
    CLOCK,
    CONTROLLER_STATE,
    JOINT_STATE,
    STATE_ARRAYS,
    CdrError,
    ControllerStateCodec,
    FixedLayout,
    JointStateCodec,
    Schema,
    decode,
    decode_columns,
    encode,
)
from arm_msgs.msg import ControllerState

STORE = run_typestore()
NAMES = ("joint1", "joint2")
STAMPS = (0, 1, 99_999, 3_000_012_345, 1_700_000_000_123_456_789)


def bag_joint_state(stamp: int, names, pos, vel, eff) -> bytes:
    t = STORE.types
    sec, nsec = divmod(stamp, 1_000_000_000)
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=""),
        name=list(names), position=np.array(pos, dtype=float), velocity=np.array(vel, dtype=float),
        effort=np.array(eff, dtype=float),
    )
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


TERMS = ("sliding_surface", "u_eq", "u_nn", "u_tde", "u_r", "tde_estimate", "nn_output")


def controller_values(rng: random.Random, weights: int, terms: tuple[str, ...] = TERMS,
                      names: tuple[str, ...] = NAMES) -> dict[str, object]:
    values: dict[str, object] = {
        "stamp": rng.randrange(0, 10**12), "frame_id": "", "controller_type": "nftsmc_arbnn",
        "step": rng.randrange(0, 10**6), "dt": 1e-4, "joint_names": names,
        "nn_weight_norm": rng.random(), "nn_weights": [rng.uniform(-1, 1) for _ in range(weights)],
        "term_names": terms, "terms": [rng.uniform(-10, 10) for _ in range(len(names) * len(terms))],
    }
    for name in STATE_ARRAYS:
        values[name] = tuple(rng.uniform(-10, 10) for _ in names)
    return values


@pytest.mark.parametrize("stamp", STAMPS)
@pytest.mark.parametrize("shape", [(2, 2, 2), (0, 0, 2), (0, 2, 0), (0, 0, 0)])
def test_joint_state_bytes_equal_rosbags(stamp: int, shape: tuple[int, int, int]) -> None:
    rng = random.Random(stamp)
    pos, vel, eff = ([rng.uniform(-5, 5) for _ in range(n)] for n in shape)
    expected = bag_joint_state(stamp, NAMES, pos, vel, eff)
    assert encode(JOINT_STATE, {"stamp": stamp, "name": NAMES, "position": pos, "velocity": vel,
                                "effort": eff}) == expected
    assert JointStateCodec(NAMES).encode(stamp, pos, vel, eff) == expected


@pytest.mark.parametrize("stamp", STAMPS)
def test_joint_state_decodes_rclpy_bytes(stamp: int) -> None:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.name = list(NAMES)
    msg.position, msg.velocity, msg.effort = [0.25, -1.5], [3.0, 4.0], [5.5, -6.5]
    data = serialize_message(msg)
    for decoded in (decode(JOINT_STATE, data), JointStateCodec(NAMES).decode(data)):
        assert decoded["stamp"] == stamp
        assert decoded["name"] == NAMES
        assert decoded["position"] == (0.25, -1.5)
        assert decoded["velocity"] == (3.0, 4.0)
        assert decoded["effort"] == (5.5, -6.5)


def test_rclpy_reads_our_joint_state() -> None:
    data = JointStateCodec(NAMES).encode(3_000_012_345, (), (), (1.25, -2.5))
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 12345)
    assert list(msg.name) == list(NAMES)
    assert list(msg.effort) == [1.25, -2.5]
    assert len(msg.position) == 0


def test_codec_falls_back_for_other_names_and_sizes() -> None:
    data = bag_joint_state(7, ("a", "b", "c"), [1.0, 2.0, 3.0], [], [4.0, 5.0, 6.0])
    decoded = JointStateCodec(NAMES).decode(data)
    assert decoded["name"] == ("a", "b", "c")
    assert decoded["effort"] == (4.0, 5.0, 6.0)


@pytest.mark.parametrize("terms", [TERMS, (), ("u_ct", "a_ct")])
@pytest.mark.parametrize("weights", [0, 10, 14])
def test_controller_state_bytes_equal_rosbags_and_rclpy(weights: int, terms: tuple[str, ...]) -> None:
    values = controller_values(random.Random(weights), weights, terms)
    codec = ControllerStateCodec("nftsmc_arbnn", NAMES, terms)
    ours = codec.encode(values)
    assert ours == encode(CONTROLLER_STATE, values)
    decoded = STORE.deserialize_cdr(ours, "arm_msgs/msg/ControllerState")
    assert STORE.serialize_cdr(decoded, "arm_msgs/msg/ControllerState").tobytes() == ours
    msg = deserialize_message(ours, ControllerState)
    assert msg.controller_type == "nftsmc_arbnn"
    assert msg.step == values["step"]
    assert list(msg.nn_weights) == list(values["nn_weights"])  # type: ignore[call-overload]
    assert list(msg.term_names) == list(terms)
    assert list(msg.terms) == list(values["terms"])  # type: ignore[call-overload]
    assert codec.layout(weights).decode(ours) is not None
    columns = decode_columns(codec.layout(weights), [ours, ours])
    assert columns is not None
    if terms:
        assert columns["terms"].tolist() == [list(values["terms"])] * 2  # type: ignore[call-overload]
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == values["stamp"]


@pytest.mark.parametrize("names", [("joint1",), ("joint1", "joint2", "joint3"), tuple(f"j{i}" for i in range(7))])
def test_controller_state_of_any_number_of_joints(names: tuple[str, ...]) -> None:
    """The layout is arrays sized by joint_names (terms term-major, n per term): n joints need no new layout."""
    values = controller_values(random.Random(len(names)), 18, TERMS, names)
    codec = ControllerStateCodec("nftsmc_arbnn", names, TERMS)
    ours = codec.encode(values)
    assert ours == encode(CONTROLLER_STATE, values)
    assert STORE.serialize_cdr(STORE.deserialize_cdr(ours, "arm_msgs/msg/ControllerState"),
                               "arm_msgs/msg/ControllerState").tobytes() == ours
    msg = deserialize_message(ours, ControllerState)
    assert list(msg.joint_names) == list(names) and len(msg.terms) == len(TERMS) * len(names)
    assert list(msg.effort) == list(values["effort"])  # type: ignore[call-overload]
    columns = decode_columns(codec.layout(18), [ours] * 3)
    assert columns is not None and columns["position"].shape == (3, len(names))
    assert columns["terms"].shape == (3, len(TERMS) * len(names))


def test_controller_state_decode_round_trip() -> None:
    values = controller_values(random.Random(1), 10)
    back = decode(CONTROLLER_STATE, encode(CONTROLLER_STATE, values))
    for key, value in values.items():
        expected = tuple(value) if isinstance(value, list | tuple) else value  # type: ignore[arg-type]
        assert back[key] == expected, key


def test_clock_matches_rclpy() -> None:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 345
    assert encode(CLOCK, {"stamp": 12_000_000_345}) == serialize_message(msg)


def test_fixed_layout_refuses_other_shapes() -> None:
    layout = FixedLayout(JOINT_STATE, {"name": NAMES, "position": 2, "velocity": 2, "effort": 2})
    assert layout.decode(bag_joint_state(1, NAMES, [1.0], [2.0], [3.0])) is None
    assert layout.decode(bag_joint_state(1, ("jointA", "joint2"), [1.0, 1.0], [2.0, 2.0], [3.0, 3.0])) is None


@pytest.mark.parametrize("stamp", (*STAMPS, -3_000_000_001))
def test_fixed_layout_decodes_every_field_as_decode_does(stamp: int) -> None:
    """The generated decoder gives what the general one gives, the fields the shape fixes included."""
    for pos, vel, eff in (([1.0, 2.0], [3.0, 4.0], [5.0, 6.0]), ([], [], [5.0, -6.0])):
        layout = FixedLayout(JOINT_STATE, {"name": NAMES, "position": len(pos), "velocity": len(vel), "effort": 2})
        data = bag_joint_state(stamp, NAMES, pos, vel, eff) if stamp >= 0 else encode(
            JOINT_STATE, {"stamp": stamp, "name": NAMES, "position": pos, "velocity": vel, "effort": eff})
        assert layout.decode(data) == decode(JOINT_STATE, data)
    values = controller_values(random.Random(2), 7)
    layout = ControllerStateCodec("nftsmc_arbnn", NAMES, TERMS).layout(7)
    data = layout.encode(values)
    assert layout.decode(data) == decode(CONTROLLER_STATE, data)
    other = bytearray(data)
    other[data.index(b"nftsmc_arbnn")] ^= 1  # another controller type: not this shape
    assert layout.decode(bytes(other)) is None


@pytest.mark.parametrize("cut", [0, 3, 10, 30, 60])
def test_truncated_bytes_raise(cut: int) -> None:
    data = bag_joint_state(5, NAMES, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])[:cut]
    with pytest.raises(CdrError):
        decode(JOINT_STATE, data)


def test_controller_state_of_layout_1_is_refused() -> None:
    """A message of the layout before named terms (one field per paper term) does not decode."""
    old: Schema = (
        *CONTROLLER_STATE[:13], ("sliding_surface", "float64[]"), ("effort", "float64[]"), ("u_eq", "float64[]"),
        ("u_nn", "float64[]"), ("u_tde", "float64[]"), ("u_r", "float64[]"), ("tde_estimate", "float64[]"),
        ("nn_output", "float64[]"), ("nn_weight_norm", "float64"), ("nn_weights", "float64[]"),
    )
    values = {name: (0.1, -0.2) for name, kind in old if kind == "float64[]"}
    data = encode(old, {**values, "stamp": 5, "controller_type": "pid", "joint_names": NAMES, "nn_weights": ()})
    with pytest.raises(CdrError):
        decode(CONTROLLER_STATE, data)
