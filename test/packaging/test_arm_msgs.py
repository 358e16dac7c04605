"""Tests of the arm_msgs interface package (arm_msgs/msg/ControllerState.msg).

arm_msgs must be built and installed into the environment first
(scripts/build_arm_msgs.sh does it for the project venv); these tests fail,
rather than skip, when it is missing.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest

MSG_FILE = Path(__file__).resolve().parents[2] / 'arm_msgs' / 'msg' / 'ControllerState.msg'
MSG_TYPE = 'arm_msgs/msg/ControllerState'
N_JOINTS = 2
N_HIDDEN = 7  # nn_weights: hidden x joints = 14 values

ARRAY_FIELDS = [
    'position', 'velocity', 'reference_position', 'reference_velocity',
    'reference_acceleration', 'error', 'velocity_error', 'effort',
]
# The paper's terms, named in term_names; terms holds them term-major (2 values each).
TERM_NAMES = ['sliding_surface', 'u_eq', 'u_nn', 'u_tde', 'u_r', 'tde_estimate', 'nn_output']

# .msg type -> type name reported by the generated Python class
ROSIDL_TYPE_NAMES = {
    'float64': 'double',
    'float64[]': 'sequence<double>',
    'string': 'string',
    'string[]': 'sequence<string>',
    'uint64': 'uint64',
    'std_msgs/Header': 'std_msgs/Header',
}


def controller_state_class():
    try:
        from arm_msgs.msg import ControllerState
    except ImportError as exc:
        pytest.fail(f'arm_msgs is not importable ({exc}); build it with scripts/build_arm_msgs.sh')
    return ControllerState


def msg_fields():
    """(type, name) pairs of ControllerState.msg, in order."""
    fields = []
    for raw in MSG_FILE.read_text().splitlines():
        line = raw.split('#', 1)[0].strip()
        if line:
            ftype, name = line.split()[:2]
            fields.append((ftype, name))
    return fields


def rosbags_typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg(MSG_FILE.read_text(), MSG_TYPE))
    return store


def populated_state():
    msg = controller_state_class()()
    msg.header.stamp.sec = 1234
    msg.header.stamp.nanosec = 567_000_000
    msg.header.frame_id = 'base_link'
    msg.controller_type = 'nftsmc_arbnn'
    msg.step = 2**40 + 7
    msg.dt = 0.001
    msg.joint_names = ['joint1', 'joint2']
    for i, name in enumerate(ARRAY_FIELDS):
        setattr(msg, name, [0.25 * i - 1.0, math.pi * (i + 1) * 1e-3])
    msg.term_names = list(TERM_NAMES)
    msg.terms = [0.5 * i - 3.0 for i in range(2 * len(TERM_NAMES))]
    msg.nn_weights = list(np.linspace(-1.0, 1.0, N_HIDDEN * N_JOINTS))
    msg.nn_weight_norm = float(np.linalg.norm(msg.nn_weights))
    return msg


def assert_same_values(decoded, msg):
    assert decoded.header.stamp.sec == msg.header.stamp.sec
    assert decoded.header.stamp.nanosec == msg.header.stamp.nanosec
    assert decoded.header.frame_id == msg.header.frame_id
    assert decoded.controller_type == msg.controller_type
    assert decoded.step == msg.step
    assert decoded.dt == msg.dt
    assert list(decoded.joint_names) == list(msg.joint_names)
    for name in [*ARRAY_FIELDS, 'terms', 'nn_weights']:
        np.testing.assert_array_equal(np.asarray(getattr(decoded, name)),
                                      np.asarray(getattr(msg, name)), err_msg=name)
    assert list(decoded.term_names) == list(msg.term_names)
    assert decoded.nn_weight_norm == msg.nn_weight_norm


def test_import():
    msg = controller_state_class()()
    assert msg.controller_type == ''
    assert msg.step == 0
    assert len(msg.nn_weights) == 0


def test_msg_fields_match_generated_class():
    generated = controller_state_class().get_fields_and_field_types()
    fields = msg_fields()
    assert [name for _, name in fields] == list(generated.keys())
    assert {name: ROSIDL_TYPE_NAMES[ftype] for ftype, name in fields} == generated


def test_rclpy_cdr_decodes_with_rosbags():
    from rclpy.serialization import serialize_message

    msg = populated_state()
    assert len(msg.position) == N_JOINTS and len(msg.nn_weights) == 14
    data = serialize_message(msg)
    store = rosbags_typestore()
    decoded = store.deserialize_cdr(data, MSG_TYPE)
    assert_same_values(decoded, msg)
    # rosbags encodes it to the same length, so a bag written either way agrees.
    assert len(store.serialize_cdr(decoded, MSG_TYPE)) == len(data)


def test_rosbags_cdr_decodes_with_rclpy():
    from rclpy.serialization import deserialize_message, serialize_message

    msg = populated_state()
    store = rosbags_typestore()
    data = bytes(store.serialize_cdr(store.deserialize_cdr(serialize_message(msg), MSG_TYPE), MSG_TYPE))
    assert deserialize_message(data, controller_state_class()) == msg


def test_empty_sequences_rclpy_prefix_decodes():
    """With empty float64[] fields (e.g. no NN), serialize_message returns a buffer
    longer than the CDR content (the size estimate, not the written length), and
    rosbags rejects the extra bytes. The content itself is the leading part."""
    from rclpy.serialization import serialize_message

    msg = populated_state()
    msg.term_names = []
    msg.terms = []
    msg.nn_weights = []
    msg.nn_weight_norm = 0.0
    data = serialize_message(msg)
    store = rosbags_typestore()
    types = store.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=msg.header.stamp.sec,
                                                   nanosec=msg.header.stamp.nanosec),
        frame_id=msg.header.frame_id)
    values = {name: np.asarray(getattr(msg, name), dtype=np.float64)
              for name in [*ARRAY_FIELDS, 'terms', 'nn_weights']}
    reference = types[MSG_TYPE](header=header, controller_type=msg.controller_type,
                                step=msg.step, dt=msg.dt, joint_names=list(msg.joint_names),
                                term_names=list(msg.term_names),
                                nn_weight_norm=msg.nn_weight_norm, **values)
    size = len(store.serialize_cdr(reference, MSG_TYPE))
    assert len(data) >= size
    assert_same_values(store.deserialize_cdr(data[:size], MSG_TYPE), msg)


def test_msg_file_cites_paper_equations():
    text = MSG_FILE.read_text()
    assert 'Appl. Sci. 2022, 12, 9605' in text
    for eq in ['Eq. 28', 'Eqs. 31/45', 'Eq. 35', 'Eq. 43', 'Eqs. 32/45', 'Eq. 42', 'Eq. 52']:
        assert re.search(re.escape(eq) + r'\b', text), eq
