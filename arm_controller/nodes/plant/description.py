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
    """The node config on the URDF's joints, the arm, and the latched ``robot_description`` publisher.

    ``model``: the model the plant simulates (its parameters m1, l1, ..., or its ``model_urdf``)."""
    config = ros_params.read(node, ArmConfig)
    source = f"node '{node.get_name()}'"
    given = ros_params.given(node)
    try:
        # The model's URDF when set and no arm was given; the default arm is the paper's as the model
        # parameters configure it: its dynamics are compared with the URDF only when an arm was given.
        arm = arms.plant_arm(config, model, given)
        if "joint_names" in given:
            arms.check_joint_names(arm, node_config.joint_names, "joint_names")
        # The per-joint parameters on the arm's joints (effort_limit: no limit on each unless given).
        node_config = node_config.for_arm(arm.joint_names, given)
    except ConfigError as exc:
        raise ConfigError(exc.key, exc.message, source) from None
    publisher = node.create_publisher(String, wire.node_topic(wire.ROBOT_DESCRIPTION), DESCRIPTION_QOS)
    publisher.publish(String(data=arm.description))
    return node_config, arm, publisher
