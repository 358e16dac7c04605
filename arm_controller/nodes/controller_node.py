"""``controller`` (and ``pid``, ``nftsmc``, ``nftsmc_tde``, ``nftsmc_arbnn``): a control law as a node.

Computes on each incoming ``/joint_states`` at its stamp (not on a timer), with the
reference trajectory sampled at that stamp, and publishes the effort command on
``/robot_joint_commands`` (``sensor_msgs/JointState``, same stamp) and the internals on
``/controller_state`` (``arm_msgs/ControllerState``). dt comes from the stamps, so a
real-time source works as well as the simulated plant.

``controller_type`` picks the law. The per-type executables preload the installed
``config/<type>.yaml`` as defaults; ``--ros-args --params-file`` and ``-p`` override.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

from arm_msgs.msg import ControllerState
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from arm_sim import params
from arm_sim.params import ConfigError

from arm_controller.cdr import CdrError, ControllerStateCodec, JointStateCodec
from arm_controller.config import CONFIG_CLASSES, CONTROLLER_TYPES, ControllerConfig
from arm_controller.controllers import Controller, make_controller
from arm_controller.nodes import ros_params
from arm_controller.nodes.plant_node import LOCKSTEP_QOS
from arm_controller.nodes.runtime import run_node
from arm_controller.paths import config_dir
from arm_controller.rbf import weight_norm
from arm_controller.trajectories import Reference, make_reference


class ControllerNode(Node):
    def __init__(self, default_type: str = "nftsmc_arbnn", preload: bool = False, **node_options: Any) -> None:
        super().__init__("controller", **node_options)
        self.declare_parameter(
            "controller_type", default_type,
            ParameterDescriptor(description=f"Control law: one of {', '.join(CONTROLLER_TYPES)}", read_only=True),
        )
        ctype = self.get_parameter("controller_type").value
        if ctype not in CONFIG_CLASSES:
            raise ConfigError("controller_type", f"got {ctype!r}; expected one of {', '.join(CONTROLLER_TYPES)}")
        self.config_class = CONFIG_CLASSES[ctype]
        defaults: dict[str, Any] = {}
        if preload:
            path = config_dir() / f"{ctype}.yaml"
            defaults = params.read_parameter_file(path, "controller")
            defaults.pop("controller_type", None)
        defaults["controller_type"] = ctype
        ros_params.declare(self, self.config_class, defaults, read_only=frozenset({"controller_type"}))
        self._configure(ros_params.read(self, self.config_class))
        ros_params.validate_on_set(self, self.config_class, self._reconfigure)

        self.done = False
        self.exit_code = 0
        self.refused = 0
        self.answered = 0
        self._last_stamp: int | None = None
        self._last_command = b""
        self._type = ctype
        self._commands = JointStateCodec(self.config.joint_names)
        self._states = ControllerStateCodec(ctype, self.config.joint_names)
        # Raw CDR both ways (arm_controller.cdr): no message-object conversion per step.
        self.command_pub = self.create_publisher(JointState, "robot_joint_commands", LOCKSTEP_QOS)
        self.state_pub = self.create_publisher(ControllerState, "controller_state", LOCKSTEP_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, LOCKSTEP_QOS, raw=True)
        self.get_logger().info(
            f"controller '{ctype}' ready on trajectory '{self.config.trajectory}'"
        )

    def _configure(self, config: ControllerConfig) -> None:
        self.config = config
        self.law: Controller = make_controller(config)
        self.reference: Reference = make_reference(config.trajectory)
        self._index: list[int] | None = None

    def _reconfigure(self, config: ControllerConfig) -> None:
        self.get_logger().warning("parameters changed: the controller restarts with the new configuration")
        self._configure(config)
        self._last_stamp = None

    def _joint_order(self, names: Sequence[str]) -> list[int] | None:
        try:
            return [list(names).index(n) for n in self.config.joint_names]
        except ValueError:
            return None

    def _refuse(self, reason: str) -> None:
        self.refused += 1
        self.get_logger().warning(f"refused state #{self.refused}: {reason}", throttle_duration_sec=1.0)

    def _on_state(self, data: bytes) -> None:
        try:
            msg = self._commands.decode(data)
        except CdrError as exc:
            self._refuse(f"undecodable JointState: {exc}")
            return
        stamp = msg["stamp"]
        if self._last_stamp is not None and stamp <= self._last_stamp:
            if stamp == self._last_stamp:
                self.command_pub.publish(self._last_command)  # a re-sent state: answer it again
            else:
                self._refuse(f"stamp {stamp} ns is older than the last one ({self._last_stamp} ns)")
            return
        names = msg["name"]
        if self._index is None:
            self._index = self._joint_order(names) if names else [0, 1]
            if self._index is None:
                self._refuse(f"joint names {list(names)} do not contain {list(self.config.joint_names)}")
                return
        position = msg["position"]
        if len(position) < 2:
            self._refuse(f"{len(position)} positions for 2 joints")
            return
        i, j = self._index
        q = (position[i], position[j])
        if not (math.isfinite(q[0]) and math.isfinite(q[1])):
            self._refuse(f"non-finite position [{q[0]}, {q[1]}]")
            return
        ref = self.reference.sample(stamp * 1e-9)
        out = self.law.step(stamp, q, ref)
        self._last_stamp = stamp

        command = self._commands.encode(stamp, (), (), out.effort)
        self.command_pub.publish(command)
        self._last_command = command
        v = out.velocity
        weights = self.law.nn_weights()
        self.state_pub.publish(self._states.encode({
            "stamp": stamp, "controller_type": self._type, "step": self.answered, "dt": out.dt,
            "joint_names": self.config.joint_names, "position": q, "velocity": v,
            "reference_position": ref.position, "reference_velocity": ref.velocity,
            "reference_acceleration": ref.acceleration,
            "error": (q[0] - ref.position[0], q[1] - ref.position[1]),
            "velocity_error": (v[0] - ref.velocity[0], v[1] - ref.velocity[1]),
            "sliding_surface": out.sliding_surface, "effort": out.effort, "u_eq": out.u_eq, "u_nn": out.u_nn,
            "u_tde": out.u_tde, "u_r": out.u_r, "tde_estimate": out.tde_estimate, "nn_output": out.nn_output,
            "nn_weight_norm": weight_norm(weights), "nn_weights": weights,
        }))
        self.answered += 1

    def close(self) -> None:
        self.get_logger().info(f"answered {self.answered} state(s), refused {self.refused}")


def _main(default_type: str, preload: bool) -> None:
    code = run_node(lambda: ControllerNode(default_type, preload), None)
    sys.exit(code)


def main() -> None:
    """``controller``: the law named by the ``controller_type`` parameter."""
    _main("nftsmc_arbnn", preload=False)


def main_pid() -> None:
    _main("pid", preload=True)


def main_nftsmc() -> None:
    _main("nftsmc", preload=True)


def main_nftsmc_tde() -> None:
    _main("nftsmc_tde", preload=True)


def main_nftsmc_arbnn() -> None:
    _main("nftsmc_arbnn", preload=True)


if __name__ == "__main__":
    main()
