"""The controller node's messages as raw CDR (no ROS): states in, the command and /controller_state out.

:class:`ControllerMessages` holds the codecs one configured controller needs
(:mod:`arm_controller.wire.cdr`): ``sensor_msgs/JointState`` decoded from
``joint_states`` (and, in hot standby, from ``robot_joint_commands``), the command of a
:class:`~arm_controller.nodes.control_loop.Step` as a stamped ``JointState`` or as
ros2_control's ``std_msgs/Float64MultiArray`` ordered by ``command_joints``, and the
step's ``arm_msgs/ControllerState``.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import sub
from typing import Any

from arm_controller.controllers import Controller
from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.nodes.control_loop import Step
from arm_controller.wire.cdr import ControllerStateCodec, Float64MultiArrayCodec, JointStateCodec

__all__ = ["ControllerMessages"]


class ControllerMessages:
    """The codecs of one law on its joints; ``command_interface`` picks the command's type."""

    def __init__(self, controller_type: str, joint_names: Sequence[str], term_names: Sequence[str],
                 node_config: ControllerNodeConfig) -> None:
        names = tuple(joint_names)
        self.controller_type = controller_type
        self.joint_names = names
        self.term_names = tuple(term_names)
        self._joint_states = JointStateCodec(names)
        self._command = self._joint_states.layout(0, 0, len(names))  # a stamped command: efforts only
        self._controller_states = ControllerStateCodec(controller_type, names, self.term_names)
        # joint_state: stamped commands; otherwise ros2_control's unstamped array, in command_joints order.
        self.arrays = node_config.command_interface != "joint_state"
        self._array = Float64MultiArrayCodec(len(names)) if self.arrays else None
        self._order = [names.index(j) for j in node_config.command_joints]

    def decode(self, data: bytes) -> dict[str, Any]:
        """A ``JointState`` (a state, or another law's command): ``stamp``, ``name``, ``position``, ``effort``, ...

        Raises :class:`~arm_controller.wire.cdr.CdrError` for bytes that are not one."""
        return self._joint_states.decode(data)

    def command(self, step: Step) -> bytes:
        """The command that answers ``step`` (its stamp, or none for the array)."""
        effort = step.effort
        if self._array is None:
            return self._command.encode({"stamp": step.stamp, "effort": effort})
        return self._array.encode([effort[k] for k in self._order])

    def controller_state(self, step: Step, law: Controller) -> bytes:
        """The ``/controller_state`` of ``step``: reference, errors, effort as sent, the law's terms and weights."""
        out = step.output
        q, v, ref = step.position, out.velocity, step.reference
        return self._controller_states.encode({
            "stamp": step.stamp, "controller_type": self.controller_type, "step": step.step, "dt": out.dt,
            "joint_names": self.joint_names, "position": q, "velocity": v,
            "reference_position": ref.position, "reference_velocity": ref.velocity,
            "reference_acceleration": ref.acceleration,
            "error": tuple(map(sub, q, ref.position)),
            "velocity_error": tuple(map(sub, v, ref.velocity)),
            "effort": step.effort, "term_names": self.term_names, "terms": out.terms,
            "nn_weight_norm": law.weight_norm(), "nn_weights": law.weights(),
        })
