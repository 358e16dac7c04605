"""``plant``: the simulated arm behind ``/joint_states`` and ``/robot_joint_commands``.

Lockstep at the plant's dt (10 kHz of simulated time): it publishes the state of step k
(``sensor_msgs/JointState``, header.stamp = k dt in sim time, effort = the torque applied
after backlash over the previous step) and advances to k+1 only when the command with
that same stamp arrives (``sensor_msgs/JointState`` efforts, the topic_based_ros2_control
convention). ``/clock`` follows every ``clock_period_steps`` steps. A command that does
not come within ``command_timeout`` wall seconds ends the run (policy ``abort``, exit
status 3) or is waited for (``wait``); the log says which. Commands with another stamp,
the wrong size or non-finite efforts are refused, counted and logged, never integrated.
A real hardware driver replaces this node behind the same topics.
"""

from __future__ import annotations

from typing import Any

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt64

from arm_sim.params import param
from arm_sim.plant import ArmPlant, PlantConfig, SimulationDiverged

from arm_controller.cdr import CLOCK, CdrError, JointStateCodec, encode
from arm_controller.nodes import ros_params
from arm_controller.nodes.runtime import run_node

EXIT_TIMEOUT = 3
EXIT_DIVERGED = 4

# Lockstep traffic: reliable, and deep enough that a slower recorder never loses a sample.
LOCKSTEP_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class PlantNodeConfig:
    """How the node runs the plant (the physics is PlantConfig)."""

    joint_names: tuple[str, ...] = field(default=("joint1", "joint2"), metadata=param("Joint names", length=2))
    clock_period_steps: int = field(default=10, metadata=param("Publish /clock every N steps (0: never)", minimum=0))
    expected_subscribers: int = field(
        default=1, metadata=param("Start once /joint_states has this many subscribers", minimum=0)
    )
    startup_timeout: float = field(default=60.0, metadata=param("Give up starting after [wall s]", minimum=0.0, minimum_open=True))
    command_timeout: float = field(
        default=5.0, metadata=param("Longest wait for the command of a step [wall s]", minimum=0.0, minimum_open=True)
    )
    timeout_policy: str = field(
        default="abort", metadata=param("When a command does not come: abort the run or wait", choices=("abort", "wait"))
    )
    resend_period: float = field(
        default=0.5, metadata=param("Re-send the first state until answered, every [wall s]", minimum=0.0, minimum_open=True)
    )
    max_lead_steps: int = field(
        default=0,
        metadata=param("Flow control: stay at most N steps ahead of /recorder_progress (0: off); "
                       "keep it below the history depth (1000)", minimum=0, maximum=999),
    )
    progress_period: float = field(default=1.0, metadata=param("Log progress every [sim s] (0: never)", minimum=0.0))


class PlantNode(Node):
    def __init__(self, **node_options: Any) -> None:
        """``node_options`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("plant", **node_options)
        ros_params.declare(self, PlantConfig)
        ros_params.declare(self, PlantNodeConfig)
        self.config = ros_params.read(self, PlantConfig)
        self.node_config = ros_params.read(self, PlantNodeConfig)
        # The physics is fixed for a run: refuse changes instead of applying them half-way.
        self.add_on_set_parameters_callback(self._refuse_changes)
        self.plant = ArmPlant(self.config)
        self.steps = self.config.steps
        self.done = False
        self.exit_code = 0
        self.refused = 0
        self.started = False
        self._matched_at: float | None = None
        self._last_progress = time.monotonic()
        self._last_send = 0.0
        self._created = time.monotonic()
        self._progress_every = (
            max(1, round(self.node_config.progress_period / self.config.dt)) if self.node_config.progress_period else 0
        )

        self.state_pub = self.create_publisher(JointState, "joint_states", LOCKSTEP_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, "clock", LOCKSTEP_QOS)
        # Raw CDR both ways (arm_controller.cdr): no message-object conversion per step.
        self.command_sub = self.create_subscription(
            JointState, "robot_joint_commands", self._on_command, LOCKSTEP_QOS, raw=True
        )
        self.recorded = -1  # complete steps the recorder holds (flow control); -1: not ready
        self._held = False  # a state is ready but waits for the recorder
        if self.node_config.max_lead_steps:
            self.create_subscription(UInt64, "recorder_progress", self._on_recorder_progress, 10)
        self._names = tuple(self.node_config.joint_names)
        self._states = JointStateCodec(self._names)
        self.watchdog = self.create_timer(0.05, self._on_watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"plant ready: dt = {self.config.dt:g} s, {self.steps} steps ({self.config.duration:g} s), "
            f"seed {self.config.seed}; waiting for {self.node_config.expected_subscribers} subscriber(s)"
        )

    def _refuse_changes(self, changes: Sequence[object]) -> object:
        from rcl_interfaces.msg import SetParametersResult

        names = ", ".join(getattr(c, "name", "?") for c in changes)
        return SetParametersResult(successful=False, reason=f"plant parameters are fixed during a run ({names})")

    # -- lockstep -------------------------------------------------------------------------

    def _publish_state(self) -> None:
        ns = self.plant.stamp_ns
        q1, q2, v1, v2 = self.plant.state
        self.state_pub.publish(self._states.encode(ns, (q1, q2), (v1, v2), self.plant.applied))
        period = self.node_config.clock_period_steps
        if period and self.plant.step_index % period == 0:
            self.clock_pub.publish(encode(CLOCK, {"stamp": ns}))
        self._last_send = time.monotonic()

    def _refuse(self, reason: str) -> None:
        self.refused += 1
        self.get_logger().warning(f"refused command #{self.refused}: {reason}", throttle_duration_sec=1.0)

    def _on_command(self, data: bytes) -> None:
        if not self.started or self.done:
            return
        try:
            msg = self._states.decode(data)
        except CdrError as exc:
            self._refuse(f"undecodable JointState: {exc}")
            return
        stamp = msg["stamp"]
        expected = self.plant.stamp_ns
        if stamp != expected:
            self._refuse(f"stamp {stamp} ns does not answer the current state ({expected} ns)")
            return
        effort = msg["effort"]
        if len(effort) != 2:
            self._refuse(f"{len(effort)} efforts for 2 joints")
            return
        if msg["name"] and msg["name"] != self._names:
            self._refuse(f"joint names {list(msg['name'])} do not match {list(self._names)}")
            return
        u1, u2 = float(effort[0]), float(effort[1])
        if not (math.isfinite(u1) and math.isfinite(u2)):
            self._refuse(f"non-finite effort [{u1}, {u2}]")
            return
        try:
            self.plant.step((u1, u2))
        except SimulationDiverged as exc:
            self.get_logger().error(f"run aborted: {exc}")
            self._finish(EXIT_DIVERGED)
            return
        self._last_progress = time.monotonic()
        k = self.plant.step_index
        if self._progress_every and k % self._progress_every == 0:
            self.get_logger().info(f"sim t = {self.plant.time:.3f} s, step {k}/{self.steps}")
        if k >= self.steps:
            self.get_logger().info(
                f"run complete: {k}/{self.steps} steps, {self.refused} command(s) refused"
            )
            self._finish(0)
            return
        lead = self.node_config.max_lead_steps
        if lead and k - self.recorded > lead:
            self._held = True  # resumed by _on_recorder_progress
            return
        self._publish_state()

    def _on_recorder_progress(self, msg: UInt64) -> None:
        self.recorded = int(msg.data)
        if self._held and self.plant.step_index - self.recorded <= self.node_config.max_lead_steps:
            self._held = False
            self._last_progress = time.monotonic()
            self._publish_state()

    def _finish(self, code: int) -> None:
        self.done = True
        self.exit_code = code

    # -- start-up and watchdog (wall clock) ---------------------------------------------------

    def _on_watchdog(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        if not self.started:
            self._try_start(now)
            return
        if self.plant.step_index == 0 and now - self._last_send > self.node_config.resend_period:
            # The first sample can be lost while discovery settles; re-send it until answered.
            self._publish_state()
            return
        waited = now - self._last_progress
        if self._held:
            if waited > self.node_config.command_timeout:
                self.get_logger().warning(
                    f"waiting for the recorder: it holds {self.recorded} steps, the plant is at "
                    f"{self.plant.step_index}", throttle_duration_sec=5.0,
                )
            return
        if waited > self.node_config.command_timeout:
            k = self.plant.step_index
            if self.node_config.timeout_policy == "abort":
                self.get_logger().error(
                    f"run aborted: no command for step {k} (stamp {self.plant.stamp_ns} ns) "
                    f"within {self.node_config.command_timeout:g} s"
                )
                self._finish(EXIT_TIMEOUT)
            else:
                self.get_logger().warning(
                    f"still waiting for the command of step {k} ({waited:.1f} s)", throttle_duration_sec=5.0
                )

    def _try_start(self, now: float) -> None:
        cfg = self.node_config
        matched = (
            self.state_pub.get_subscription_count() >= cfg.expected_subscribers
            and self.command_sub.get_publisher_count() >= 1
            and (not cfg.max_lead_steps or self.recorded >= 0)  # the recorder said it is ready
        )
        if not matched:
            self._matched_at = None
            if now - self._created > cfg.startup_timeout:
                self.get_logger().error(
                    f"run aborted: no controller after {cfg.startup_timeout:g} s "
                    f"({self.state_pub.get_subscription_count()} subscriber(s) on joint_states, "
                    f"{self.command_sub.get_publisher_count()} publisher(s) on robot_joint_commands"
                    + (", no ready recorder" if cfg.max_lead_steps and self.recorded < 0 else "") + ")"
                )
                self._finish(EXIT_TIMEOUT)
            return
        if self._matched_at is None:
            self._matched_at = now
            return
        if now - self._matched_at >= 0.3:  # let both sides finish matching
            self.started = True
            self._last_progress = now
            self.get_logger().info("graph matched: starting the run")
            self._publish_state()

    def close(self) -> None:
        if not self.done:
            self.get_logger().info(f"stopped at step {self.plant.step_index}/{self.steps}")
        # Reliable readers (the recorder) may still be behind: the samples still in the
        # writers' history are lost if the process ends before they are acknowledged.
        for pub in (self.state_pub, self.clock_pub):
            if not pub.wait_for_all_acked(Duration(seconds=self.node_config.command_timeout)):
                self.get_logger().warning(f"{pub.topic_name}: not every sample was acknowledged by its readers")


def main(args: Sequence[str] | None = None) -> int:
    code = run_node(PlantNode, args)
    if args is None:
        sys.exit(code)
    return code



if __name__ == "__main__":
    main()
