"""Writing run bags without ROS: rosbags ``Writer``, MCAP storage, the run's typestore.

The messages have the layouts the nodes publish (``arm_controller.nodes``):

- ``/joint_states`` (``sensor_msgs/JointState``): stamp, joint names, position,
  velocity, effort (the torque applied after backlash);
- ``/robot_joint_commands`` (``sensor_msgs/JointState``): stamp of the answered state,
  joint names, effort = the command U (position and velocity empty);
- ``/controller_state`` (``arm_msgs/ControllerState``): every field of one control step.

Log time = header stamp, as the recorder writes it. :func:`run_typestore` is the ROS-free
twin of ``arm_controller.nodes.recorder_node.run_typestore`` (Kilted plus
``arm_msgs/ControllerState``, read from the installed arm_msgs or the source tree).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from arm_controller.controllers.base import ControlOutput
from arm_controller.rbf import weight_norm
from arm_controller.trajectories import ReferenceSample

JOINT_TOPIC = "/joint_states"
COMMAND_TOPIC = "/robot_joint_commands"
STATE_TOPIC = "/controller_state"
JOINT_STATE = "sensor_msgs/msg/JointState"
CONTROLLER_STATE = "arm_msgs/msg/ControllerState"
TOPIC_TYPES = {JOINT_TOPIC: JOINT_STATE, COMMAND_TOPIC: JOINT_STATE, STATE_TOPIC: CONTROLLER_STATE}
_EMPTY = np.zeros(0, dtype=np.float64)


def controller_state_msgdef() -> str:
    """ControllerState.msg text, from the installed arm_msgs (or the source tree)."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("arm_msgs")) / "msg" / "ControllerState.msg")
    except Exception:  # not in an ament prefix: fall back to the source tree
        pass
    candidates.append(Path(__file__).resolve().parents[1] / "arm_msgs" / "msg" / "ControllerState.msg")
    for path in candidates:
        if path.is_file():
            return path.read_text()
    raise FileNotFoundError("arm_msgs/msg/ControllerState.msg not found")


def run_typestore() -> Typestore:
    """The Kilted typestore plus arm_msgs/ControllerState."""
    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg(controller_state_msgdef(), CONTROLLER_STATE))
    return store


def _f64(values: Sequence[float]) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.asarray(values, dtype=np.float64) if len(values) else _EMPTY


class RunBagWriter:
    """A new rosbag2/MCAP bag holding the three lockstep topics of a run.

    Use as a context manager; ``add_connection`` may pass the offered QoS profiles of
    an original bag (rosbags ``Qos`` objects) to keep them."""

    def __init__(self, path: Path, typestore: Typestore | None = None) -> None:
        self.path = Path(path)
        self.typestore = typestore or run_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[str, Connection] = {}
        t = self.typestore.types
        self._JointState = t[JOINT_STATE]
        self._ControllerState = t[CONTROLLER_STATE]
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]

    def __enter__(self) -> RunBagWriter:
        self._writer.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._writer.close()

    def add_connection(self, topic: str, msgtype: str | None = None, offered_qos_profiles: Sequence[Any] = ()) -> None:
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
        self.write_message(JOINT_TOPIC, stamp_ns, self.joint_state(stamp_ns, names, position, velocity, effort))

    def write_command(self, stamp_ns: int, names: Sequence[str], effort: Sequence[float]) -> None:
        """The controller's command: names and effort only, as the controller node sends it."""
        self.write_message(COMMAND_TOPIC, stamp_ns, self.joint_state(stamp_ns, names, (), (), effort))

    def write_controller_state(
        self, stamp_ns: int, *, controller_type: str, step: int, names: Sequence[str],
        position: Sequence[float], reference: ReferenceSample, out: ControlOutput,
        nn_weights: Sequence[float] = (),
    ) -> None:
        """One control step, with the fields the controller node fills in."""
        q, v = position, out.velocity
        qd, qd_dot, qdd = reference
        msg = self._ControllerState(
            header=self._header(stamp_ns), controller_type=controller_type, step=int(step), dt=float(out.dt),
            joint_names=list(names), position=_f64(q), velocity=_f64(v),
            reference_position=_f64(qd), reference_velocity=_f64(qd_dot), reference_acceleration=_f64(qdd),
            error=_f64((q[0] - qd[0], q[1] - qd[1])),
            velocity_error=_f64((v[0] - qd_dot[0], v[1] - qd_dot[1])),
            sliding_surface=_f64(out.sliding_surface), effort=_f64(out.effort), u_eq=_f64(out.u_eq),
            u_nn=_f64(out.u_nn), u_tde=_f64(out.u_tde), u_r=_f64(out.u_r),
            tde_estimate=_f64(out.tde_estimate), nn_output=_f64(out.nn_output),
            nn_weight_norm=weight_norm(nn_weights), nn_weights=_f64(nn_weights),
        )
        self.write_message(STATE_TOPIC, stamp_ns, msg)
