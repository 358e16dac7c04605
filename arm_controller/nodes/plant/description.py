"""The plant's arm: its ``urdf`` / ``robot_description`` parameters, checked, and ``robot_description`` published.

A hook of :class:`~arm_controller.nodes.plant.common.PlantNodeBase` (kept apart from it):
:func:`declare` declares :class:`~arm_controller.arms.ArmConfig` with the node's other
parameters; :func:`attach` reads it, loads the arm (:mod:`arm_controller.arms`: a bad
URDF, an arm the plant cannot simulate yet, joint names that are not the URDF's are one
line, exit status 2), takes the plant's joint names from the URDF (a ``joint_names``
given must be the URDF's), and publishes the URDF on ``robot_description``
(``std_msgs/String``, reliable, transient local, as robot_state_publisher publishes it,
so a real ROS installation's robot_state_publisher, the recorder and the live view get it
whenever they join). The topic is relative: it follows the node's namespace.
"""

from __future__ import annotations

import dataclasses

from rclpy.node import Node
from rclpy.publisher import Publisher
from std_msgs.msg import String

from arm_controller import arms, wire
from arm_controller.arms import Arm, ArmConfig
from arm_controller.nodes import ros_params
from arm_controller.nodes.plant.config import PlantNodeConfig
from arm_controller.wire.qos import DESCRIPTION_QOS
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError

__all__ = ["attach", "declare"]


def declare(node: Node) -> None:
    """Declare the arm's parameters (before the node reads any of its parameters)."""
    ros_params.declare(node, ArmConfig)


def attach(node: Node, node_config: PlantNodeConfig, model: ArmParameters
           ) -> tuple[PlantNodeConfig, Arm, Publisher[String]]:
    """The node config with the URDF's joint names, the arm, and the latched ``robot_description`` publisher.

    ``model``: the closed-form model the plant simulates (its parameters m1, l1, ...)."""
    config = ros_params.read(node, ArmConfig)
    source = f"node '{node.get_name()}'"
    key = "robot_description" if config.robot_description.strip() else "urdf"
    given = ros_params.given(node)
    try:
        arm = arms.from_config(config)
        # The default arm is the paper's as the model parameters configure it: its dynamics are
        # compared with the URDF only when an arm was given (arm_controller.arms.check_runnable).
        arms.check_runnable(arm, model, key, dynamics="urdf" in given or "robot_description" in given)
    except ConfigError as exc:
        raise ConfigError(exc.key, exc.message, source) from None
    if "joint_names" in given:
        arms.check_joint_names(arm, node_config.joint_names, "joint_names", source)
    node_config = dataclasses.replace(node_config, joint_names=arm.joint_names)
    publisher = node.create_publisher(String, wire.node_topic(wire.ROBOT_DESCRIPTION), DESCRIPTION_QOS)
    publisher.publish(String(data=arm.description))
    return node_config, arm, publisher
