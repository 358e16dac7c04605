"""The QoS profiles of the run's topics, each defined once (the topics are in :mod:`arm_controller.wire`)."""

from __future__ import annotations

from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

__all__ = [
    "COMMAND_PUBLISH_QOS",
    "COMMAND_QOS",
    "DESCRIPTION_QOS",
    "DIAGNOSTICS_QOS",
    "LOCKSTEP_QOS",
    "PROGRESS_QOS",
    "RELIABLE_SENSOR_QOS",
    "SENSOR_QOS",
    "TF_QOS",
    "TRAJECTORY_QOS",
]

# Lockstep traffic: reliable, and deep enough that a slower recorder never loses a sample.
LOCKSTEP_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)
# Free-running: sensor data as drivers publish it (best effort, newest only) ...
SENSOR_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1, reliability=QoSReliabilityPolicy.BEST_EFFORT)
RELIABLE_SENSOR_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000,
                                 reliability=QoSReliabilityPolicy.RELIABLE)
# ... and commands taken best effort by the plant (matches reliable and best-effort publishers;
# the stamps and the watchdog handle losses), a few deep so a burst is not cut to one.
COMMAND_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10, reliability=QoSReliabilityPolicy.BEST_EFFORT)
# Realtime commands as the controller publishes them: reliable (what ros2_control's
# controllers subscribe with), newest only.
COMMAND_PUBLISH_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1,
                                 reliability=QoSReliabilityPolicy.RELIABLE)
DIAGNOSTICS_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
# The recorder's flow control (/recorder_progress), as it publishes it.
PROGRESS_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
# A planner's trajectories (joint_trajectory), as joint_trajectory_controller takes them:
# reliable, volatile (the system default), a few deep.
TRAJECTORY_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
# robot_description, as robot_state_publisher publishes it (and a late subscriber still gets
# it): reliable, transient local, the one latest message.
DESCRIPTION_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
# /tf as tf2_ros's TransformBroadcaster publishes it: reliable, volatile, 100 deep.
TF_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
