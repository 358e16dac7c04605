"""What both plant nodes share: parameters, topics, diagnostics and start-up, as a ROS node.

:class:`PlantNodeBase` is the node named ``plant``: it declares the physics
(:class:`~arm_sim.plant.PlantConfig`), the common node parameters
(:class:`~arm_controller.nodes.plant.config.PlantNodeConfig`) and its mode's own ones,
and refuses the other mode's with one line. It is the adapter around ROS-free parts:

- the command guard (:class:`~arm_controller.nodes.plant.guard.CommandGuard`): a command
  is refused, counted per reason and logged, never integrated, when it is undecodable, of
  the wrong length, for unknown joint names or non-finite; the mode adds its stamp rules;
  efforts beyond ``effort_limit`` are clamped and counted;
- ``/diagnostics`` (absolute, as ROS has it: an aggregator finds every arm there) and the
  abort of a run with its status and sim time (:mod:`arm_controller.nodes.plant.report`);
- start-up: the run begins once ``/joint_states`` has ``expected_subscribers`` and the
  commands a publisher (plus what the mode waits for), and the check that no foreign
  node joined an exclusive graph (``graph_nodes``) (:mod:`arm_controller.nodes.plant.startup`);
- ``close()``: readers get the writers' last samples.

The topics follow the node's namespace and remaps (``joint_states``, ``robot_joint_commands``,
``effort_controller/commands``); ``/clock`` and ``/diagnostics`` stay absolute.
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm_controller import scheduling, wire
from arm_controller.nodes import ros_params
from arm_controller.nodes.node_log import QuickLog
from arm_controller.nodes.plant import description, report
from arm_controller.nodes.plant.config import MODE_CONFIGS, PlantNodeConfig, other_mode_message
from arm_controller.nodes.plant.guard import CommandGuard
from arm_controller.nodes.plant.startup import (
    START,
    WAIT,
    GraphCheck,
    StartupGate,
    foreign,
    own_nodes,
    qualified,
    warmed_plant,
)
from arm_controller.scheduling import SchedulingConfig
from arm_controller.wire import diagnostics
from arm_controller.wire.cdr import JointStateCodec
from arm_controller.wire.qos import DIAGNOSTICS_QOS
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig

NODE_NAME = "plant"
INTERRUPTED_ACK_WAIT = 0.3  # wall s: on a signal, how long close() waits for readers' acks in all


class PlantNodeBase(Node):
    """The ``plant`` node of one mode: the physics, the command guard, diagnostics and start-up.

    A subclass (one per mode) sets ``MODE``, reads its config (:meth:`_read_mode`), creates
    its timers and publishers beyond the common ones, and implements the ``_on_*_data``
    handlers, :meth:`_current_stamp` and :meth:`_begin`; the hooks with defaults say what
    else its start-up waits for and reports.
    """

    MODE = ""
    ack_wait = 5.0  # wall s: longest wait in close() for one writer's readers to acknowledge

    def __init__(self, **node_options: Any) -> None:
        """``node_options`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__(NODE_NAME, **node_options)
        try:
            ros_params.attach(self, node_options)
            self._set_up()
        except BaseException:  # a refused parameter: leave no half-built node in the context
            self.destroy_node()
            raise

    def _set_up(self) -> None:
        self.log = QuickLog(self.get_logger())  # the lines of a running loop (arm_controller.nodes.node_log)
        source = f"node '{self.get_name()}'"
        foreign_param = other_mode_message(self.MODE, ros_params.given(self))
        if foreign_param is not None:
            raise ConfigError(*foreign_param, source)
        ros_params.declare(self, PlantConfig)
        ros_params.declare(self, PlantNodeConfig, {"mode": self.MODE})
        ros_params.declare(self, MODE_CONFIGS[self.MODE])
        ros_params.declare(self, SchedulingConfig)
        description.declare(self)  # urdf, robot_description (arm_controller.nodes.plant.description)
        self.config = ros_params.read(self, PlantConfig)
        self.node_config = ros_params.read(self, PlantNodeConfig)
        sched = ros_params.read(self, SchedulingConfig)
        scheduling.apply(sched)  # the executor's thread: this one
        if sched != SchedulingConfig():
            self.get_logger().info(f"scheduling: {scheduling.describe()}")
        if self.node_config.mode != self.MODE:
            raise ConfigError("mode", f"got {self.node_config.mode!r}; this node is the {self.MODE} plant", source)
        # The arm (its joint names are the plant's) and its robot_description, latched.
        self.node_config, self.arm, self.description_pub = description.attach(self, self.node_config, self.config)
        cfg = self.node_config
        self.plant = warmed_plant(self.config)
        self.steps = self.config.steps
        self.done = False
        self.exit_code = 0
        self.started = False
        self.interrupted = False  # set by the spin loop before close() after a signal
        created = time.monotonic()
        self._names = tuple(cfg.joint_names)
        self.guard = CommandGuard(self._names, cfg.effort_limit, self.log.warning,
                                  lambda message: self._publish_diagnostics(diagnostics.WARN, message))
        self.refusals, self.limiter = self.guard.refusals, self.guard.limiter
        self._graph_check = GraphCheck()
        self._own = own_nodes(cfg.graph_nodes, self.get_namespace())  # an exclusive graph's nodes (none: unchecked)
        self._progress_every = max(1, round(cfg.progress_period / self.config.dt)) if cfg.progress_period else 0
        self._states = JointStateCodec(self._names)
        self.status_name = diagnostics.status_name(self.get_namespace())  # /diagnostics is shared by every arm
        state_qos, command_qos = self._read_mode()
        # The parameters read back as the node runs them: the arm's joints, the per-joint values sized to them.
        ros_params.store(self, {"joint_names": cfg.joint_names, "effort_limit": cfg.effort_limit,
                                **self._joint_parameters()})
        # The physics is fixed for a run: refuse changes instead of applying them half-way.
        ros_params.refuse_changes(self, "plant parameters are fixed during a run")
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.node_topic(wire.DIAGNOSTICS), DIAGNOSTICS_QOS)
        self.state_pub = self.create_publisher(JointState, wire.node_topic(wire.JOINT_STATES), state_qos)
        self.acked: list[Publisher[Any]] = [self.state_pub, self.diag_pub]  # close() waits for their readers
        # Raw CDR both ways (arm_controller.wire.cdr): no message-object conversion per step.
        self.command_sub = self.create_subscription(
            JointState, wire.node_topic(wire.COMMANDS), self._on_command, command_qos, raw=True
        )
        self.array_sub = self.create_subscription(
            Float64MultiArray, wire.node_topic(wire.EFFORT_COMMANDS), self._on_array_command, command_qos, raw=True
        )
        self._startup = StartupGate(cfg.expected_subscribers, cfg.startup_timeout, created,
                                    self.state_pub.topic_name, self._command_topics())
        self.watchdog = self.create_timer(0.05, self._on_watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _announce(self) -> None:
        """The start-up line, once the subclass is set up."""
        cfg = self.node_config
        self.get_logger().info(
            f"plant ready ({self.MODE}): dt = {self.config.dt:g} s, {self.steps} steps ({self.config.duration:g} s), "
            f"seed {self.config.seed}; waiting for {cfg.expected_subscribers} subscriber(s) on "
            f"{self.state_pub.topic_name}"
        )

    @property
    def refused(self) -> int:
        """Commands refused so far (every reason)."""
        return self.refusals.total

    # -- what a mode provides ---------------------------------------------------------------

    def _read_mode(self) -> tuple[QoSProfile, QoSProfile]:
        """Read the mode's own config (declared already); the QoS of /joint_states and of the commands."""
        raise NotImplementedError

    def _on_command_data(self, data: bytes) -> None:
        raise NotImplementedError

    def _on_array_data(self, data: bytes) -> None:
        raise NotImplementedError

    def _current_stamp(self) -> int:
        """The stamp of the newest state (for /diagnostics)."""
        raise NotImplementedError

    def _begin(self, now: float) -> None:
        """Start the run (the graph has matched)."""
        raise NotImplementedError

    def _joint_parameters(self) -> dict[str, Any]:
        """The mode's per-joint parameters as the node runs them (sized to the arm's joints)."""
        return {}

    def _commanders(self) -> int:
        """Publishers of commands the mode takes."""
        return self.command_sub.get_publisher_count()

    def _start_blocker(self) -> str:
        """What else start-up waits for ('' when nothing), as it reads in the start-up timeout."""
        return ""

    def _command_topics(self) -> str:
        """The command topics, as the start-up timeout names them."""
        return self.command_sub.topic_name

    def _extra_foreign(self) -> list[str]:
        """What else makes the graph not exclusive (e.g. a second commander)."""
        return []

    def _watch(self, now: float) -> None:
        """The mode's wall-clock checks of a running plant (every 50 ms)."""

    def _status_extra(self) -> dict[str, Any]:
        return {}

    def _summary_extra(self) -> str:
        return ""

    def _on_complete(self) -> None:
        """What the mode does once the run is complete (before the node ends)."""

    # -- commands ---------------------------------------------------------------------------------

    def _on_command(self, data: bytes) -> None:
        if self.started and not self.done:
            self._on_command_data(data)

    def _on_array_command(self, data: bytes) -> None:
        if self.started and not self.done:
            self._on_array_data(data)

    # -- diagnostics and the end of a run ------------------------------------------------------

    def _status_values(self) -> dict[str, Any]:
        return report.status_values(self.MODE, self.plant.step_index, self._current_stamp(), self.guard,
                                    self._status_extra())

    def _publish_diagnostics(self, level: int, message: str) -> None:
        self.diag_pub.publish(diagnostics.encode(
            self._current_stamp(), diagnostics.plant_status(level, message, self._status_values(), self.status_name)
        ))

    def _abort(self, code: int, message: str) -> None:
        """End the run; the ERROR on /diagnostics carries the run status and the sim time (for the bag)."""
        self.log.error(f"run aborted: {message}")
        values = diagnostics.abort_values(self._status_values(), report.abort_status(code), self.plant.time)
        self.diag_pub.publish(diagnostics.encode(
            self._current_stamp(), diagnostics.plant_status(diagnostics.ERROR, f"run aborted: {message}", values,
                                                           self.status_name)
        ))
        self._finish(code)

    def _complete(self) -> None:
        self.get_logger().info(report.complete_line(self.plant.step_index, self.steps, self.guard,
                                                    self._summary_extra()))
        self._on_complete()
        self._finish(0)

    def _finish(self, code: int) -> None:
        self.done = True
        self.exit_code = code

    def _log_progress(self) -> None:
        self.log.info(f"sim t = {self.plant.time:.3f} s, step {self.plant.step_index}/{self.steps}")

    # -- start-up and the exclusive graph (wall clock) -----------------------------------------------

    def _on_watchdog(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        if not self.started:
            self._try_start(now)
            return
        if self._check_graph(now):
            return
        self._watch(now)

    def _check_graph(self, now: float, final: bool = False) -> bool:
        """Abort an exclusive graph that a foreign participant joined; True when it did (startup.GraphCheck)."""
        if not self._graph_check.due(now, final) or not self._own:
            return False
        problem = foreign(self._own, self.get_node_names_and_namespaces(), self._extra_foreign(),
                          self.context.get_domain_id())
        if problem:
            self._abort(wire.EXIT_FOREIGN, problem)
            return True
        return False

    def _try_start(self, now: float) -> None:
        gate = self._startup.poll(now, self.state_pub.get_subscription_count(), self._commanders(),
                                  self._start_blocker())
        if gate == WAIT:
            return
        if gate != START:
            self._abort(wire.EXIT_TIMEOUT, gate)
            return
        self._graph_check.now_due()
        if self._check_graph(now):
            return
        self.started = True
        nodes = sorted(qualified(n, ns) for n, ns in self.get_node_names_and_namespaces())
        self.get_logger().info(f"graph matched: starting the run (nodes on ROS_DOMAIN_ID "
                               f"{self.context.get_domain_id()}: {', '.join(nodes)})")
        self._begin(now)

    def close(self) -> None:
        """Log where the run stopped and let reliable readers take the writers' last samples."""
        if not self.done:
            self.get_logger().info(f"stopped at step {self.plant.step_index}/{self.steps}")
        # Reliable readers (the recorder) may still be behind: the samples still in the
        # writers' history are lost if the process ends before they are acknowledged. On a
        # signal the whole graph is stopping: wait briefly, the node must exit within 1 s.
        budget = INTERRUPTED_ACK_WAIT if self.interrupted else 3 * self.ack_wait
        deadline = time.monotonic() + budget
        for pub in self.acked:
            wait = min(self.ack_wait, max(0.0, deadline - time.monotonic()))
            if not pub.wait_for_all_acked(Duration(seconds=wait)):
                self.get_logger().warning(f"{pub.topic_name}: not every sample was acknowledged by its readers")
