"""What goes on the wire and out of the tools, each defined once (no rclpy).

- the topics of a run, by their absolute names (as a bag of a graph without namespace
  records them); the nodes create them by the name :func:`node_topic` gives: relative, so
  a namespace (``__ns``) and remaps move them, except ``/clock`` and ``/diagnostics``,
  absolute as ROS conventions have it (:data:`GLOBAL_TOPICS`); :func:`split_namespace`
  takes a recorded name (``/arm/joint_states``) back to its namespace and run topic;
- the message type of each topic;
- the arm's topics (:data:`ARM_TOPICS`): ``robot_description`` and ``/tf``, which every
  bag and the live view carry beside the run's (:mod:`arm_controller.wire.tf`);
- the exit statuses of the tools and the nodes.

The QoS profiles need rclpy, so they live in :mod:`arm_controller.wire.qos`.
"""

from __future__ import annotations

import re

from arm_sim.params import ConfigError

__all__ = [
    "ARM_TOPICS",
    "CLOCK",
    "CLOCK_TYPE",
    "COMMANDS",
    "CONTROLLER_STATE",
    "CONTROLLER_STATE_TYPE",
    "DIAGNOSTICS",
    "DIAGNOSTIC_ARRAY_TYPE",
    "EFFORT_COMMANDS",
    "EVENT_TOPICS",
    "EXIT_BAD_INPUT",
    "EXIT_CHECK_FAILED",
    "EXIT_DIVERGED",
    "EXIT_FOREIGN",
    "EXIT_LAW_FAILED",
    "EXIT_MEANINGS",
    "EXIT_OK",
    "EXIT_RUN_FAILED",
    "EXIT_TIMEOUT",
    "EXIT_WRITE_FAILED",
    "FLOAT64_MULTI_ARRAY_TYPE",
    "GLOBAL_TOPICS",
    "JOINT_STATES",
    "JOINT_STATE_TYPE",
    "JOINT_TRAJECTORY",
    "JOINT_TRAJECTORY_TYPE",
    "LAW_FAILED",
    "LOCKSTEP_TOPICS",
    "NAMESPACE_MAX_LENGTH",
    "RECORDER_PROGRESS",
    "REFERENCE_TOPICS",
    "ROBOT_DESCRIPTION",
    "RUN_TOPICS",
    "STRING_TYPE",
    "TF",
    "TF_MESSAGE_TYPE",
    "TOPIC_TYPES",
    "TRACEBACK_HERE",
    "UINT64_TYPE",
    "check_namespace",
    "live_topic",
    "node_topic",
    "relative",
    "run_topic",
    "split_namespace",
]

# Topics (absolute names).
JOINT_STATES = "/joint_states"  # plant -> controller, recorder
COMMANDS = "/robot_joint_commands"  # controller -> plant, recorder
CONTROLLER_STATE = "/controller_state"  # controller -> recorder
CLOCK = "/clock"  # plant -> everyone (simulated time)
DIAGNOSTICS = "/diagnostics"  # plant -> recorder
RECORDER_PROGRESS = "/recorder_progress"  # recorder -> plant (flow control)
EFFORT_COMMANDS = "/effort_controller/commands"  # controller -> plant (ros2_control's array form)
JOINT_TRAJECTORY = "/joint_trajectory"  # a planner -> controller (reference: topic), recorder
ROBOT_DESCRIPTION = "/robot_description"  # plant -> recorder, live (the URDF, latched as robot_state_publisher's)
TF = "/tf"  # the recorder -> the bag, the live view -> Foxglove (forward kinematics of /joint_states)

# Message types.
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
CONTROLLER_STATE_TYPE = "arm_msgs/msg/ControllerState"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
UINT64_TYPE = "std_msgs/msg/UInt64"
FLOAT64_MULTI_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"
JOINT_TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"
STRING_TYPE = "std_msgs/msg/String"
TF_MESSAGE_TYPE = "tf2_msgs/msg/TFMessage"  # no wheel on PyPI: encoded with the typestore's definition

TOPIC_TYPES = {
    JOINT_STATES: JOINT_STATE_TYPE,
    COMMANDS: JOINT_STATE_TYPE,
    CONTROLLER_STATE: CONTROLLER_STATE_TYPE,
    CLOCK: CLOCK_TYPE,
    DIAGNOSTICS: DIAGNOSTIC_ARRAY_TYPE,
    RECORDER_PROGRESS: UINT64_TYPE,
    EFFORT_COMMANDS: FLOAT64_MULTI_ARRAY_TYPE,
    JOINT_TRAJECTORY: JOINT_TRAJECTORY_TYPE,
}
# What a run records: topic -> message type.
RUN_TOPICS = {t: TOPIC_TYPES[t] for t in (JOINT_STATES, COMMANDS, CONTROLLER_STATE, CLOCK, DIAGNOSTICS,
                                          JOINT_TRAJECTORY)}
LOCKSTEP_TOPICS = (JOINT_STATES, COMMANDS, CONTROLLER_STATE)  # one message per step each
EVENT_TOPICS = (DIAGNOSTICS,)  # recorded as they come: no stamp de-duplication, no completion count
# The reference messages of a run driven by a planner (reference: topic): recorded as they
# come, like the event topics; a run with the built-in reference has none.
REFERENCE_TOPICS = (JOINT_TRAJECTORY,)
# The arm, made visible: the plant's robot_description (relative: it follows the namespace,
# as robot_state_publisher's does) and the transforms of its links (/tf, absolute as tf2
# has it). Not run topics: no reader of a run's results needs them, and /tf has no rclpy
# type here (written from its CDR).
ARM_TOPICS = {ROBOT_DESCRIPTION: STRING_TYPE, TF: TF_MESSAGE_TYPE}


GLOBAL_TOPICS = (CLOCK, DIAGNOSTICS)  # absolute in every namespace (one clock, one diagnostics bus per domain)


def relative(topic: str) -> str:
    """``topic`` without the leading slash, so that it follows the node's namespace."""
    return topic.lstrip("/")


def live_topic(topic: str) -> str:
    """Where the recorder republishes a lockstep ``topic`` for the live view, decimated:
    ``live/joint_states`` (relative: under the node's namespace)."""
    return "live/" + relative(topic)


def node_topic(topic: str) -> str:
    """The name a node creates ``topic`` by: relative (it follows ``__ns``), absolute for :data:`GLOBAL_TOPICS`."""
    return topic if topic in GLOBAL_TOPICS else relative(topic)


_NAMESPACE_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
ROS_NAME_MAX_LENGTH = 247  # rmw: a topic or service name is at most 255 - 8 characters
# The longest name a run creates under its namespace: a parameter service of the controller
# node (ros2 lifecycle's get_available_transitions has the same length).
LONGEST_RUN_NAME = "/controller/set_parameters_atomically"
NAMESPACE_MAX_LENGTH = ROS_NAME_MAX_LENGTH - len(LONGEST_RUN_NAME)  # 210


def check_namespace(namespace: str, option: str = "--namespace") -> str:
    """``namespace`` as an absolute ROS namespace (``arm`` -> ``/arm``; ``""`` and ``/``: none).

    ConfigError naming ``option`` unless it is slash-separated tokens of letters, digits
    and underscores, none starting with a digit (rcl's rules), and leaves every name the
    run creates under it within ROS's length limit (:data:`NAMESPACE_MAX_LENGTH`)."""
    text = namespace.strip()
    if text in ("", "/"):
        return ""
    tokens = text.removeprefix("/").split("/")
    if not all(_NAMESPACE_TOKEN.fullmatch(t) for t in tokens):  # an empty token: // or a trailing /
        raise ConfigError(option, f"got {namespace!r}; expected a ROS namespace such as /arm or /cell1/arm "
                                  "(tokens of letters, digits and _, not starting with a digit)")
    full = "/" + "/".join(tokens)
    if len(full) > NAMESPACE_MAX_LENGTH:
        raise ConfigError(option, f"got a namespace of {len(full)} characters; at most {NAMESPACE_MAX_LENGTH} "
                                  f"(a ROS name has at most {ROS_NAME_MAX_LENGTH}, and the run creates "
                                  f"<namespace>{LONGEST_RUN_NAME})")
    return full


def split_namespace(name: str) -> tuple[str, str] | None:
    """``(namespace, topic)`` of a recorded topic ``name``: ``/arm/joint_states`` -> ``("/arm", "/joint_states")``.

    The namespace is ``""`` for a run without one (and always for :data:`GLOBAL_TOPICS`);
    None when ``name`` is none of the run's topics under any namespace."""
    for topic in TOPIC_TYPES:
        if name == topic:
            return "", topic
        if topic not in GLOBAL_TOPICS and name.endswith(topic) and name.startswith("/"):
            return name[: -len(topic)], topic
    return None


# Exit statuses.
EXIT_OK = 0
EXIT_RUN_FAILED = 1  # a tool: its work failed (a run diverged, timed out; a bag not recovered)
EXIT_CHECK_FAILED = 1  # arm-study --check: a check failed
EXIT_BAD_INPUT = 2  # bad parameters, files or arguments
EXIT_TIMEOUT = 3  # the plant: a command never came
EXIT_DIVERGED = 4  # the plant: the state diverged
EXIT_FOREIGN = 5  # the plant: another node shares the domain of an exclusive graph (graph_nodes)
EXIT_WRITE_FAILED = 6  # the recorder: a write error (full disk) ended the recording
EXIT_LAW_FAILED = 7  # the controller: the law's step raised or returned what may not be sent
# The controller's last line on stderr when its law failed: this prefix, then the one-line
# message the in-process engine gives too (arm_controller.controllers.base.law_failure);
# TRACEBACK_HERE in it stands for the node's log, where the traceback was written.
LAW_FAILED = "controller: law failed: "
TRACEBACK_HERE = "(traceback above in this log)"
# A node's exit status, as the graph explains it.
EXIT_MEANINGS = {
    EXIT_BAD_INPUT: "bad parameters", EXIT_TIMEOUT: "timeout (a command never came)",
    EXIT_DIVERGED: "the plant state diverged", EXIT_FOREIGN: "a foreign node on the run's domain",
    EXIT_WRITE_FAILED: "the recorder could not write the bag (disk full?)",
    EXIT_LAW_FAILED: "the control law failed",
}


def run_topic(name: str) -> str | None:
    """The run topic a recorded ``name`` is under any namespace (``/arm/joint_states`` -> ``/joint_states``)."""
    split = split_namespace(name)
    return None if split is None else split[1]
