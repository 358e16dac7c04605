"""The CDR codecs of the hardware-facing topics against rosbags' serializer and rclpy.

``std_msgs/Float64MultiArray`` (ros2_control effort commands) and
``diagnostic_msgs/DiagnosticArray`` (faults and status on /diagnostics).
"""

from __future__ import annotations

import random

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from arm_controller.bags.write import run_typestore
from arm_controller.wire.cdr import (
    CdrError,
    Float64MultiArrayCodec,
    decode_diagnostic_array,
    decode_float64_multi_array,
    encode_diagnostic_array,
    encode_float64_multi_array,
)

STORE = run_typestore()
T = STORE.types


def bag_multi_array(data, dims=(), offset=0) -> bytes:
    layout = T["std_msgs/msg/MultiArrayLayout"](
        dim=[T["std_msgs/msg/MultiArrayDimension"](label=l, size=s, stride=st) for l, s, st in dims],
        data_offset=offset,
    )
    msg = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.array(data, dtype=float))
    return bytes(STORE.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7])
def test_multi_array_fast_path_equals_rosbags(n: int) -> None:
    rng = random.Random(n)
    data = [rng.uniform(-100, 100) for _ in range(n)]
    codec = Float64MultiArrayCodec(n)
    raw = codec.encode(data)
    assert raw == bag_multi_array(data) == encode_float64_multi_array(data)
    assert codec.decode(raw) == {"dim": (), "data_offset": 0, "data": tuple(data)}
    msg = deserialize_message(raw, Float64MultiArray)
    assert list(msg.data) == data and len(msg.layout.dim) == 0


@pytest.mark.parametrize("dims", [(("joints", 2, 2),), (("a", 1, 6), ("bc", 3, 3)), (("", 0, 0),)])
def test_multi_array_with_layout_equals_rosbags_and_rclpy(dims) -> None:
    data = [1.5, -2.25]
    raw = encode_float64_multi_array(data, dims, data_offset=3)
    assert raw == bag_multi_array(data, dims, 3)
    # What rclpy puts on the wire decodes the same (general path; padding ignored).
    msg = Float64MultiArray()
    msg.data = data
    msg.layout.data_offset = 3
    from std_msgs.msg import MultiArrayDimension

    msg.layout.dim = [MultiArrayDimension(label=l, size=s, stride=st) for l, s, st in dims]
    wire = serialize_message(msg)
    for blob in (raw, wire):
        got = Float64MultiArrayCodec(2).decode(blob)
        assert got == {"dim": tuple(dims), "data_offset": 3, "data": tuple(data)}


def test_multi_array_rejects_garbage() -> None:
    raw = encode_float64_multi_array([1.0, 2.0])
    for bad in (raw[:-3], b"\x01\x00\x00\x00" + raw[4:], b"", raw[:4] + b"\xff\xff\xff\xff"):
        with pytest.raises(CdrError):
            decode_float64_multi_array(bad)


def _statuses(rng: random.Random):
    out = []
    for i in range(rng.randrange(0, 4)):
        values = tuple((f"key{j}" * rng.randrange(1, 3), str(rng.random())) for j in range(rng.randrange(0, 4)))
        out.append((rng.randrange(0, 4), f"plant: status {i}", "m" * rng.randrange(0, 9), "arm_sim" * (i % 2), values))
    return tuple(out)


@pytest.mark.parametrize("seed", range(6))
def test_diagnostic_array_equals_rosbags_and_rclpy(seed: int) -> None:
    rng = random.Random(seed)
    stamp = rng.randrange(0, 2 * 10**18)
    statuses = _statuses(rng)
    frame = "f" * rng.randrange(0, 3)
    raw = encode_diagnostic_array(stamp, statuses, frame)
    sec, nsec = divmod(stamp, 1_000_000_000)
    expected = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame),
        status=[
            T["diagnostic_msgs/msg/DiagnosticStatus"](
                level=level, name=name, message=message, hardware_id=hw,
                values=[T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values],
            )
            for level, name, message, hw, values in statuses
        ],
    )
    assert raw == bytes(STORE.serialize_cdr(expected, "diagnostic_msgs/msg/DiagnosticArray"))
    assert decode_diagnostic_array(raw) == {"stamp": stamp, "frame_id": frame, "status": statuses}
    msg = deserialize_message(raw, DiagnosticArray)
    assert [(s.level[0] if isinstance(s.level, bytes) else s.level, s.name, s.message, s.hardware_id,
             tuple((kv.key, kv.value) for kv in s.values)) for s in msg.status] == list(statuses)
    assert decode_diagnostic_array(serialize_message(msg)) == decode_diagnostic_array(raw)
