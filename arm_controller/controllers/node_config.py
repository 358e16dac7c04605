"""The controller node's own parameters, apart from its law's (no rclpy).

:class:`ControllerNodeConfig` is how the node talks to the arm; the node declares its
fields as ROS parameters next to the law's config fields, and rclpy declares
:data:`ROS_BUILTIN_PARAMETERS` on every node. :func:`node_parameters` is the set of all of
them: a law's config field of one of these names would be merged with the node's
parameter, so the registry refuses such a plugin when it loads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from arm_controller.scheduling import SchedulingConfig
from arm_sim.params import ConfigError, param

# Declared by rclpy itself on every node (Node, TypeDescriptionService); QoS overriding options
# come under the prefix.
ROS_BUILTIN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
ROS_BUILTIN_PREFIXES = ("qos_overrides.",)


@dataclass(frozen=True)
class ControllerNodeConfig:
    """How the node talks to the arm (the law is the controller_type's config)."""

    command_interface: str = field(
        default="joint_state",
        metadata=param("Command topic: joint_state (sensor_msgs/JointState on /robot_joint_commands, stamped "
                       "with the state answered; needed for lockstep) or effort_controller "
                       "(std_msgs/Float64MultiArray on /effort_controller/commands, ros2_control)",
                       choices=("joint_state", "effort_controller")),
    )
    command_joints: tuple[str, ...] = field(
        default=("joint1", "joint2"),
        metadata=param("effort_controller: joint order of the Float64MultiArray (the driver's 'joints'); "
                       "a permutation of joint_names (default: joint_names' order)", per_joint=True),
    )
    qos_profile: str = field(
        default="lockstep",
        metadata=param("lockstep: reliable, 1000 deep on every topic; realtime: /joint_states best effort, "
                       "newest only (matches best-effort and reliable drivers), commands reliable, newest only",
                       choices=("lockstep", "realtime")),
    )
    effort_limit: tuple[float, ...] = field(
        default=(0.0, 0.0),
        metadata=param("Largest |torque| sent per joint [N m]; larger commands are clamped and counted "
                       "(0: no limit, the default for every joint)", minimum=0.0, per_joint=True),
    )
    tde_delay_time: float = field(
        default=0.0,
        metadata=param("TDE delay L as a time [s]: the estimate uses the newest sample at or before t - L "
                       "(0: tde_delay samples, the lockstep default)", minimum=0.0, maximum=1.0),
    )
    max_sample_gap: float = field(
        default=0.05,
        metadata=param("A gap between state stamps longer than this [s] resets the differentiator and the "
                       "TDE history instead of using stale samples (0: never)", minimum=0.0),
    )
    reference_time: str = field(
        default="stamp",
        metadata=param("Reference sampled at the stamp (stamp: sim time from 0) or at the time since the "
                       "first sample (first_sample: drivers stamping in system time)",
                       choices=("stamp", "first_sample")),
    )
    reference: str = field(
        default="trajectory",
        metadata=param("Where the reference comes from: trajectory (the built-in one the 'trajectory' "
                       "parameter names) or topic (trajectory_msgs/JointTrajectory on joint_trajectory, as "
                       "ros2_control's joint_trajectory_controller takes it)", choices=("trajectory", "topic")),
    )
    standby: str = field(
        default="cold",
        metadata=param("While inactive: cold (nothing; activate starts the law afresh) or hot (the law follows "
                       "the states and the commands another controller sends, so that an activation takes over "
                       "bumplessly: warm history, its first command continuous)", choices=("cold", "hot")),
    )
    bumpless_time: float = field(
        default=0.05,
        metadata=param("standby hot: time constant [s] of the offset that makes the first command after an "
                       "activation equal the last one sent, decaying to the law's own", minimum=1e-4,
                       maximum=10.0),
    )
    autostart: bool = field(
        default=True,
        metadata=param("Configure and activate at start-up (ros2 run, the lockstep runs); false: wait "
                       "unconfigured for the lifecycle services (change_state), as a ros2_control controller"),
    )

    def check_joints(self, joint_names: Sequence[str]) -> None:
        """ConfigError unless ``command_joints`` is a permutation of the law's ``joint_names`` and
        ``effort_limit`` has one value per joint."""
        names = list(joint_names)
        if sorted(self.command_joints) != sorted(names):
            raise ConfigError("command_joints", f"got {list(self.command_joints)}; expected a permutation "
                                                f"of joint_names {names}")
        if len(self.effort_limit) != len(names):
            raise ConfigError("effort_limit", f"got {len(self.effort_limit)} values {list(self.effort_limit)}; "
                                              f"expected one per joint of joint_names {names}")


def joint_defaults(joint_names: Sequence[str]) -> dict[str, tuple[Any, ...]]:
    """The defaults of :class:`ControllerNodeConfig`'s per-joint fields for a law on ``joint_names``:
    the commands in that order, no effort limit (the dataclass's own are the paper's two joints')."""
    return {"command_joints": tuple(joint_names), "effort_limit": (0.0,) * len(joint_names)}


def node_parameters() -> dict[str, str]:
    """The parameters the controller node has besides its law's, each named with who declares it."""
    own = {f.name: f"the controller node's parameter {f.name!r}"
           for cls in (ControllerNodeConfig, SchedulingConfig) for f in fields(cls)}
    ros = {name: f"the parameter {name!r} rclpy declares on every node" for name in sorted(ROS_BUILTIN_PARAMETERS)}
    return {**own, **ros}
