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
A non-finite command is never sent. What happens between the decoded state and the
command (checks, reference, law, limits, counters) is :class:`~arm_controller.nodes.control_loop.ControlLoop`'s,
ROS-free; this node is the adapter: parameters -> configs, messages -> loop -> messages.

A managed (lifecycle) node, as ros2_control's controllers are: ``configure`` reads and
validates the parameters and builds the law, publishers and subscriptions; ``activate``
resets the law's history, integrals and weights and starts the commands;
``deactivate`` stops them (the plant's watchdog takes over as on a lost controller);
``cleanup`` drops the law and the topics; ``shutdown`` ends the node. ``autostart``
(default true: ``ros2 run`` and the lockstep runs) configures and activates at start-up;
false leaves it unconfigured for ``change_state`` (``ros2 lifecycle set``).

``reference topic`` takes the reference from a planner instead of the built-in
``trajectory``: ``trajectory_msgs/JointTrajectory`` on ``joint_trajectory``, the topic
interface of ros2_control's joint_trajectory_controller, followed as that controller
follows it (:mod:`arm_controller.joint_trajectory`; the first measured position is held
until a message comes). A malformed message is refused with one log line and counted.

``standby hot``: while inactive, the law follows the run another controller commands (it
also takes ``robot_joint_commands``), so that an activation takes over bumplessly
(:meth:`~arm_controller.nodes.control_loop.ControlLoop.take_over`; docs/hardware.md, "Switching
laws while the arm moves").

A command the law got wrong is never sent: a step that raises, or returns what
:func:`arm_controller.controllers.base.output_problem` refuses (a non-finite or
wrong-length effort, ...), ends the node at once with the traceback (if any) in its log,
the line ``controller: law failed: <the message the in-process engine gives>`` and
exit status 7 (:data:`arm_controller.wire.EXIT_LAW_FAILED`).
"""

from __future__ import annotations

import sys
import time
import traceback
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from arm_controller import wire
from arm_controller.controllers import registry
from arm_controller.controllers.config import ControllerConfig
from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.joint_trajectory import TrajectoryError, parse_trajectory
from arm_controller.nodes import ros_params
from arm_controller.nodes.control_loop import LAW_READ_ONLY, NODE_READ_ONLY, RESEND, ControlLoop, LawFailed, Step
from arm_controller.nodes.runtime import run_node
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import CdrError, ControllerStateCodec, Float64MultiArrayCodec, JointStateCodec
from arm_controller.wire.qos import COMMAND_PUBLISH_QOS, LOCKSTEP_QOS, SENSOR_QOS, TRAJECTORY_QOS
from arm_msgs.msg import ControllerState
from arm_sim import params
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError

__all__ = ["ControllerNode", "ControllerNodeConfig", "main"]

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
# Lockstep take-over after a hot standby: the run waits for the new law once nothing came for this long [wall s].
TAKE_OVER_QUIET = 0.01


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
        self._type = ctype
        self._terms = plugin.term_names
        defaults: dict[str, Any] = {}
        if preload:
            path = registry.parameter_file(config_dir(), ctype)
            # The shared nominal model (config/model.yaml, the fields this law has), then its file.
            defaults = params.read_node_file(path, "controller", self.config_class, ArmParameters, config_dir())
            defaults.pop("controller_type", None)
        defaults["controller_type"] = ctype
        ros_params.declare(self, self.config_class, defaults, read_only=LAW_READ_ONLY)
        ros_params.declare(self, ControllerNodeConfig, defaults, read_only=NODE_READ_ONLY)
        ros_params.validate_on_set(self, self.config_class, self._reconfigure)
        ros_params.validate_on_set(self, ControllerNodeConfig, self._reconfigure_node)
        self.done = False
        self.exit_code = 0
        self.active = False
        self._taking_over = False  # activated after a hot standby, following on until the run waits
        self._heard = 0.0
        self.loop: ControlLoop | None = None
        self._topics: list[Any] = []
        self._last_command = b""
        self._autostarting = bool(self.get_parameter("autostart").value)
        if self._autostarting:
            self._configure_error: ConfigError | None = None
            if self.trigger_configure() != SUCCESS:
                raise self._configure_error or ConfigError("controller", "configure failed")
            self.trigger_activate()
            self._autostarting = False
        else:
            self.get_logger().info(f"controller '{ctype}' unconfigured: waiting for the configure transition")

    # -- lifecycle ------------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read and validate the parameters, build the law, the publishers and the subscriptions."""
        try:
            node_config = ros_params.read(self, ControllerNodeConfig)
            config = ros_params.read(self, self.config_class)
            log = self.get_logger()
            self.loop = ControlLoop(config, node_config, log.warning, log.info)
        except ConfigError as exc:
            if self._autostarting:
                self._configure_error = exc  # raised by the constructor: one line, exit status 2
            else:
                self.get_logger().error(f"configure failed: {exc}")
            return FAILURE
        names = config.joint_names
        realtime = node_config.qos_profile == "realtime"
        self._commands = JointStateCodec(names)
        self._states = ControllerStateCodec(self._type, names, self._terms)
        # Raw CDR both ways (arm_controller.wire.cdr): no message-object conversion per step.
        if node_config.command_interface == "joint_state":
            self.command_pub = self.create_publisher(
                JointState, wire.relative(wire.COMMANDS), COMMAND_PUBLISH_QOS if realtime else LOCKSTEP_QOS)
            self._arrays: Float64MultiArrayCodec | None = None
        else:
            self.command_pub = self.create_publisher(
                Float64MultiArray, wire.relative(wire.EFFORT_COMMANDS),
                COMMAND_PUBLISH_QOS if realtime else LOCKSTEP_QOS)
            self._arrays = Float64MultiArrayCodec(len(names))
        self._array_order = [list(names).index(j) for j in node_config.command_joints]
        self.state_pub = self.create_publisher(ControllerState, wire.relative(wire.CONTROLLER_STATE), LOCKSTEP_QOS)
        self._topics = [self.command_pub, self.state_pub, self.create_subscription(
            JointState, wire.relative(wire.JOINT_STATES), self._on_state,
            SENSOR_QOS if realtime else LOCKSTEP_QOS, raw=True)]
        if node_config.reference == "topic":
            self._topics.append(self.create_subscription(
                JointTrajectory, wire.relative(wire.JOINT_TRAJECTORY), self._on_trajectory, TRAJECTORY_QOS))
        if node_config.standby == "hot":  # the commands another controller sends, followed while inactive
            self._topics.append(self.create_subscription(
                JointState, wire.relative(wire.COMMANDS), self._on_command,
                SENSOR_QOS if realtime else LOCKSTEP_QOS, raw=True))
        self.get_logger().info(
            f"controller '{self._type}' configured on "
            + ("the trajectories on joint_trajectory" if node_config.reference == "topic"
               else f"trajectory '{config.trajectory}'")
            + (f" ({node_config.qos_profile} QoS, commands as {node_config.command_interface})"
               if realtime or self._arrays else "")
        )
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Reset the law's history, integrals and weights; answer states from now on.

        After a hot standby the law is not reset: it takes over from the run it followed,
        answers the states still unanswered at once, and its commands start from the last
        one sent (ControlLoop.take_over)."""
        loop = self.loop
        assert loop is not None
        self._last_command = b""
        self.active = True
        if loop.shadowing and loop.node_config.qos_profile == "lockstep":
            # It may still be behind the run: it follows on until the run waits for it (nothing came
            # for TAKE_OVER_QUIET), then answers the state the previous law left unanswered.
            self._taking_over = True
            self._heard = time.monotonic()
            self._take_over_timer = self.create_timer(TAKE_OVER_QUIET / 2, self._take_over,
                                                      clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.get_logger().info(f"controller '{self._type}' active: takes over bumplessly once the run waits")
        elif loop.shadowing:
            try:
                self._answer_waiting()
            except LawFailed as exc:
                self._law_failed(exc)
            self.get_logger().info(f"controller '{self._type}' active: takes over bumplessly")
        else:
            loop.reset()
            self.get_logger().info(f"controller '{self._type}' ready: active, commanding")
        return SUCCESS

    def _take_over(self) -> None:
        if not self._taking_over or time.monotonic() - self._heard < TAKE_OVER_QUIET:
            return
        self._taking_over = False
        self.destroy_timer(self._take_over_timer)
        try:
            self._answer_waiting()
        except LawFailed as exc:
            self._law_failed(exc)

    def _answer_waiting(self) -> None:
        loop = self.loop
        assert loop is not None
        for stamp, q in loop.take_over():
            step = loop.answer(stamp, loop.config.joint_names, q)
            if isinstance(step, Step):
                self._publish(step)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop commanding (the plant's watchdog takes over, as on a lost controller)."""
        self.active = False
        if self._taking_over:
            self._taking_over = False
            self.destroy_timer(self._take_over_timer)
        if self.loop is not None:
            self.loop.standby()
        hot = self.loop is not None and self.loop.node_config.standby == "hot"
        self.get_logger().info(f"controller '{self._type}' inactive: no commands"
                               + (" (hot standby: following the run)" if hot else ""))
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the law, the publishers and the subscriptions (back to unconfigured)."""
        self._drop()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop commanding and end the node."""
        self.active = False
        self.done = True
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: stop commanding, drop the topics, back to unconfigured."""
        self.get_logger().error(f"error in a transition from '{state.label}': back to unconfigured")
        self._drop()
        return SUCCESS

    def _drop(self) -> None:
        self.active = False
        if self.loop is not None:
            self.get_logger().info(self.loop.summary())
        for entity in self._topics:
            if hasattr(entity, "publish"):
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._topics = []
        self.loop = None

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

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        """Take a planner's trajectory, or refuse it (one log line, counted): never follow a malformed one."""
        loop = self.loop
        if loop is None:
            return
        points = msg.points
        try:
            trajectory = parse_trajectory(
                loop.config.joint_names, msg.joint_names,
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in points],
                [p.positions for p in points], [p.velocities for p in points], [p.accelerations for p in points])
        except TrajectoryError as exc:
            loop.refuse_trajectory(exc.reason, str(exc))
            return
        loop.follow(trajectory)

    def _on_command(self, data: bytes) -> None:
        """standby hot: the command another controller sent (ignored while this one commands)."""
        loop = self.loop
        if (self.active and not self._taking_over) or loop is None:
            return
        try:
            msg = self._commands.decode(data)
        except CdrError:
            return  # the plant refuses and counts it
        self._heard = time.monotonic()
        try:
            loop.shadow_command(msg["stamp"], msg["effort"])
        except LawFailed as exc:
            self._law_failed(exc)

    def _on_state(self, data: bytes) -> None:
        loop = self.loop
        if loop is None or self.done:  # done: the law failed, the node is ending
            return
        if not self.active or self._taking_over:
            if loop.node_config.standby == "hot":
                try:
                    msg = self._commands.decode(data)
                except CdrError:
                    return
                self._heard = time.monotonic()
                try:
                    loop.shadow_state(msg["stamp"], msg["name"], msg["position"])
                except LawFailed as exc:
                    self._law_failed(exc)
            return
        try:
            msg = self._commands.decode(data)
        except CdrError as exc:
            loop.refuse("undecodable", f"undecodable JointState: {exc}")
            return
        try:
            step = loop.answer(msg["stamp"], msg["name"], msg["position"])
        except LawFailed as exc:
            self._law_failed(exc)
            return
        if step is None:
            return  # refused, or not sent (the loop then answers no re-send of it either)
        if step is RESEND:
            self.command_pub.publish(self._last_command)  # a re-sent state: answer it again
            return
        assert not isinstance(step, str)
        self._publish(step)

    def _publish(self, step: Step) -> None:
        """The command and the /controller_state of one answered state."""
        loop = self.loop
        assert loop is not None
        stamp, effort, q, ref = step.stamp, step.effort, step.position, step.reference
        if self._arrays is None:
            command = self._commands.encode(stamp, (), (), effort)
        else:
            command = self._arrays.encode([effort[k] for k in self._array_order])
        self.command_pub.publish(command)
        self._last_command = command
        out = step.output
        v = out.velocity
        law = loop.law
        self.state_pub.publish(self._states.encode({
            "stamp": stamp, "controller_type": self._type, "step": step.step, "dt": out.dt,
            "joint_names": loop.config.joint_names, "position": q, "velocity": v,
            "reference_position": ref.position, "reference_velocity": ref.velocity,
            "reference_acceleration": ref.acceleration,
            "error": tuple([a - b for a, b in zip(q, ref.position, strict=True)]),
            "velocity_error": tuple([a - b for a, b in zip(v, ref.velocity, strict=True)]),
            "effort": effort, "term_names": self._terms, "terms": out.terms,
            "nn_weight_norm": law.weight_norm(), "nn_weights": law.weights(),
        }))

    def _law_failed(self, exc: LawFailed) -> None:
        """End the node: nothing more is sent, the last line says why (read by the graph engine)."""
        if exc.__cause__ is not None:
            traceback.print_exception(exc.__cause__)
        self._last_command = b""
        self.active = False
        self.done = True
        self.exit_code = wire.EXIT_LAW_FAILED
        print(f"{wire.LAW_FAILED}{exc}", file=sys.stderr, flush=True)

    def close(self) -> None:
        """Log what the node answered, refused, clamped and did not send."""
        if self.loop is not None:
            self.get_logger().info(self.loop.summary())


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
