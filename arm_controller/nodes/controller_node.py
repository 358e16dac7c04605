"""``controller`` (and ``pid``, ``nftsmc``, ``nftsmc_tde``, ``nftsmc_arbnn``): a control law as a node.

Computes on each incoming ``/joint_states`` at its stamp (not on a timer), with the
reference trajectory sampled at that stamp, and publishes the effort command on
``/robot_joint_commands`` (``sensor_msgs/JointState``, same stamp) and the internals on
``/controller_state`` (``arm_msgs/ControllerState``). dt comes from the stamps, so a
real-time source works as well as the simulated plant.

``controller_type`` picks the law. The per-type executables preload the installed
``config/<type>.yaml`` as defaults; ``--ros-args --params-file`` and ``-p`` override.

Facing a free-running plant or a real driver (:class:`ControllerNodeConfig`, defaults
keep lockstep runs as they were): ``command_interface`` chooses between the JointState
command and ros2_control's ``std_msgs/Float64MultiArray`` on
``/effort_controller/commands`` (ordered by ``command_joints``); ``qos_profile realtime``
takes /joint_states best effort, newest only; ``effort_limit`` clamps (and counts) the
torque sent; ``tde_delay_time`` defines the TDE delay in time instead of samples; a gap
between stamps longer than ``max_sample_gap`` resets the differentiator and the TDE
history instead of differencing across it (logged); ``reference_time first_sample``
samples the reference from the first stamp on (for drivers that stamp in system time).
``reference topic`` takes the reference from a planner (``trajectory_msgs/JointTrajectory``
on ``joint_trajectory``, followed as ros2_control's joint_trajectory_controller follows it,
:mod:`arm_controller.joint_trajectory`). ``standby hot``: while inactive, the law follows
the run another controller commands (it also takes ``robot_joint_commands``), so that an
activation takes over bumplessly (docs/hardware.md, "Switching laws while the arm moves").

A managed (lifecycle) node, as ros2_control's controllers are: ``configure``,
``activate``, ``deactivate``, ``cleanup``, ``shutdown``. ``autostart`` (default true:
``ros2 run`` and the lockstep runs) configures and activates at start-up; false leaves it
unconfigured for ``change_state`` (``ros2 lifecycle set``). A law that fails ends the node
with the line ``controller: law failed: ...`` and exit status 7
(:data:`arm_controller.wire.EXIT_LAW_FAILED`); a non-finite command is never sent.

This node is the adapter: parameters -> configs, topics <-> raw CDR bytes. What the
transitions do and what a message is answered with is
:class:`~arm_controller.nodes.controller_lifecycle.ControllerLifecycle`'s (the codecs,
:mod:`arm_controller.nodes.controller_messages`; the checks, reference, law, limits and
counters, :class:`~arm_controller.nodes.control_loop.ControlLoop`), all ROS-free.
"""

from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from arm_controller import scheduling, wire
from arm_controller.controllers import registry
from arm_controller.controllers.config import ControllerConfig
from arm_controller.controllers.node_config import ControllerNodeConfig, joint_defaults
from arm_controller.nodes import ros_params
from arm_controller.nodes.control_loop import LAW_READ_ONLY, NODE_READ_ONLY, ControlLoop
from arm_controller.nodes.controller_lifecycle import TAKE_OVER_QUIET, ControllerLifecycle, Outgoing
from arm_controller.nodes.node_log import QuickLog
from arm_controller.nodes.runtime import run_node
from arm_controller.paths import config_dir
from arm_controller.scheduling import SCHEDULING_FIELDS, SchedulingConfig
from arm_controller.wire import diagnostics
from arm_controller.wire.qos import COMMAND_PUBLISH_QOS, DIAGNOSTICS_QOS, LOCKSTEP_QOS, SENSOR_QOS, TRAJECTORY_QOS
from arm_msgs.msg import ControllerState
from arm_sim import params
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError

__all__ = ["ControllerNode", "ControllerNodeConfig", "main"]

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class ControllerNode(LifecycleNode):
    """A control law from the registry as a lifecycle node: /joint_states in, commands and /controller_state out."""

    def __init__(self, default_type: str = "nftsmc_arbnn", preload: bool = False, **node_options: Any) -> None:
        super().__init__("controller", **node_options)
        ros_params.attach(self, node_options)
        self.declare_parameter(
            "controller_type", default_type,
            ParameterDescriptor(description="Control law: an installed plugin, one of "
                                            f"{', '.join(registry.controller_types())}", read_only=True),
        )
        ctype = self.get_parameter("controller_type").value
        plugin = registry.get(ctype)
        self.config_class: type[ControllerConfig] = plugin.config_class
        defaults: dict[str, Any] = {}
        if preload:
            path = registry.parameter_file(config_dir(), ctype)
            # The shared nominal model (config/model.yaml, the fields this law has), then its file.
            defaults = params.read_node_file(path, "controller", self.config_class, ArmParameters, config_dir())
            defaults.pop("controller_type", None)
        defaults["controller_type"] = ctype
        ros_params.declare(self, self.config_class, defaults, read_only=LAW_READ_ONLY)
        # The per-joint node parameters default to the law's joints (read-only: fixed for the node's life).
        joint_names = tuple(self.get_parameter("joint_names").value)
        ros_params.declare(self, ControllerNodeConfig, {**joint_defaults(joint_names), **defaults},
                           read_only=NODE_READ_ONLY)
        ros_params.declare(self, SchedulingConfig, defaults, read_only=SCHEDULING_FIELDS)
        ros_params.validate_on_set(self, self.config_class, self._reconfigure)
        ros_params.validate_on_set(self, ControllerNodeConfig, self._reconfigure_node,
                                   lambda node_config: node_config.check_joints(joint_names))
        log = QuickLog(self.get_logger())  # the law's lines come from the loop (arm_controller.nodes.node_log)
        sched = ros_params.read(self, SchedulingConfig)
        scheduling.apply(sched)  # the executor's thread: this one
        if sched != SchedulingConfig():
            log.info(f"scheduling: {scheduling.describe()}")
        # /diagnostics (absolute, shared): a failed law says so, and the recorder closes the bag as failed.
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.node_topic(wire.DIAGNOSTICS), DIAGNOSTICS_QOS)
        self.lifecycle = ControllerLifecycle(
            ctype, plugin.term_names, log.warning, log.info, report=self.diag_pub.publish,
            status_name=diagnostics.status_name(self.get_namespace(), diagnostics.CONTROLLER))
        self._topics: list[Any] = []
        self._take_over_timer: Timer | None = None
        self._autostarting = bool(self.get_parameter("autostart").value)
        if self._autostarting:
            self._configure_error: ConfigError | None = None
            if self.trigger_configure() != SUCCESS:
                raise self._configure_error or ConfigError("controller", "configure failed")
            self.trigger_activate()
            self._autostarting = False
        else:
            log.info(f"controller '{ctype}' unconfigured: waiting for the configure transition")

    @property
    def loop(self) -> ControlLoop | None:
        """The configured law and what surrounds it (None when unconfigured)."""
        return self.lifecycle.loop

    @property
    def done(self) -> bool:
        """The law failed or the node shut down (run_node ends it)."""
        return self.lifecycle.done

    @property
    def exit_code(self) -> int:
        """The node's exit status (7 when the law failed)."""
        return self.lifecycle.exit_code

    # -- lifecycle ------------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read and validate the parameters, build the law, the publishers and the subscriptions."""
        try:
            node_config = ros_params.read(self, ControllerNodeConfig)
            self.lifecycle.configure(ros_params.read(self, self.config_class), node_config)
        except ConfigError as exc:
            if self._autostarting:
                self._configure_error = exc  # raised by the constructor: one line, exit status 2
            else:
                self.get_logger().error(f"configure failed: {exc}")
            return FAILURE
        realtime = node_config.qos_profile == "realtime"
        state_qos = SENSOR_QOS if realtime else LOCKSTEP_QOS
        # Raw CDR both ways (arm_controller.wire.cdr): no message-object conversion per step.
        if node_config.command_interface == "joint_state":
            command_type, command_topic = JointState, wire.COMMANDS
        else:
            command_type, command_topic = Float64MultiArray, wire.EFFORT_COMMANDS
        self.command_pub = self.create_publisher(
            command_type, wire.relative(command_topic), COMMAND_PUBLISH_QOS if realtime else LOCKSTEP_QOS)
        self.state_pub = self.create_publisher(ControllerState, wire.relative(wire.CONTROLLER_STATE), LOCKSTEP_QOS)
        self._topics = [self.command_pub, self.state_pub, self.create_subscription(
            JointState, wire.relative(wire.JOINT_STATES), self._on_state, state_qos, raw=True)]
        if node_config.reference == "topic":
            self._topics.append(self.create_subscription(
                JointTrajectory, wire.relative(wire.JOINT_TRAJECTORY), self._on_trajectory, TRAJECTORY_QOS))
        if node_config.standby == "hot":  # the commands another controller sends, followed while inactive
            self._topics.append(self.create_subscription(
                JointState, wire.relative(wire.COMMANDS), self.lifecycle.on_command, state_qos, raw=True))
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Reset the law's history, integrals and weights, or take over after a hot standby; command from now on."""
        self._publish_all(self.lifecycle.activate())
        if self.lifecycle.taking_over:
            self._take_over_timer = self.create_timer(TAKE_OVER_QUIET / 2, self._poll_take_over,
                                                      clock=Clock(clock_type=ClockType.STEADY_TIME))
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop commanding (the plant's watchdog takes over, as on a lost controller)."""
        self._stop_take_over()
        self.lifecycle.deactivate()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the law, the publishers and the subscriptions (back to unconfigured)."""
        self._drop()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop commanding and end the node."""
        self.lifecycle.shutdown()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: stop commanding, drop the topics, back to unconfigured."""
        self.get_logger().error(f"error in a transition from '{state.label}': back to unconfigured")
        self._drop()
        return SUCCESS

    def _drop(self) -> None:
        self._stop_take_over()
        self.lifecycle.drop()
        for entity in self._topics:
            if hasattr(entity, "publish"):
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._topics = []

    def _poll_take_over(self) -> None:
        out = self.lifecycle.poll_take_over()
        if out is not None:
            self._stop_take_over()
            self._publish_all(out)

    def _stop_take_over(self) -> None:
        if self._take_over_timer is not None:
            self.destroy_timer(self._take_over_timer)
            self._take_over_timer = None

    # -- parameters at run time ------------------------------------------------------------------

    def _reconfigure(self, config: ControllerConfig, changed: frozenset[str]) -> None:
        """An accepted change of the law's parameters (post-set): to the loop, if configured."""
        if self.loop is not None:
            self.loop.reconfigure(config, changed)

    def _reconfigure_node(self, node_config: ControllerNodeConfig, changed: frozenset[str]) -> None:
        """An accepted change of the node's own parameters (post-set): to the loop, if configured."""
        if self.loop is not None:
            self.loop.reconfigure_node(node_config, changed)

    # -- messages ------------------------------------------------------------------------------

    def _on_state(self, data: bytes) -> None:
        out = self.lifecycle.on_state(data)
        if out is not None:
            self._publish(out)

    def _publish(self, out: Outgoing) -> None:
        self.command_pub.publish(out.command)  # first: the plant waits for it
        state = self.lifecycle.controller_state(out)
        if state is not None:
            self.state_pub.publish(state)

    def _publish_all(self, outgoing: list[Outgoing]) -> None:
        for out in outgoing:
            self._publish(out)

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        points = msg.points
        self.lifecycle.on_trajectory(
            msg.joint_names, _stamp_ns(msg.header.stamp), [_stamp_ns(p.time_from_start) for p in points],
            [p.positions for p in points], [p.velocities for p in points], [p.accelerations for p in points])

    def close(self) -> None:
        """Log what the node answered, refused, clamped and did not send."""
        summary = self.lifecycle.summary()
        if summary is not None:
            self.get_logger().info(summary)


def _main(default_type: str, preload: bool) -> None:
    code = run_node(lambda: ControllerNode(default_type, preload), None)
    sys.exit(code)


def main() -> None:
    """``controller``: the law named by the ``controller_type`` parameter."""
    _main("nftsmc_arbnn", preload=False)


def main_pid() -> None:
    """``pid``: the PID law with config/pid.yaml as defaults."""
    _main("pid", preload=True)


def main_nftsmc() -> None:
    """``nftsmc``: the NFTSMC law with config/nftsmc.yaml as defaults."""
    _main("nftsmc", preload=True)


def main_nftsmc_tde() -> None:
    """``nftsmc_tde``: NFTSMC + TDE with config/nftsmc_tde.yaml as defaults."""
    _main("nftsmc_tde", preload=True)


def main_nftsmc_arbnn() -> None:
    """``nftsmc_arbnn``: the proposed law with config/nftsmc_arbnn.yaml as defaults."""
    _main("nftsmc_arbnn", preload=True)


if __name__ == "__main__":
    main()
