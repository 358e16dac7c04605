"""The lockstep plant: one step of simulated time per command, at the plant's dt (10 kHz).

It publishes the state of step k on ``joint_states`` (``sensor_msgs/JointState``,
header.stamp = k dt in sim time, effort = the torque applied after backlash over the
previous step) and advances to k+1 only when the command with that same stamp arrives
on ``robot_joint_commands`` (``sensor_msgs/JointState`` efforts, the
topic_based_ros2_control convention); a command with another stamp is refused
(``future``, ``repeated``, ``out_of_order``), and an unstamped ``Float64MultiArray`` on
``effort_controller/commands`` too (``unstamped``). ``/clock`` follows every
``clock_period_steps`` steps. A command that does not come within ``command_timeout``
wall seconds ends the run (policy ``abort``, exit status 3, an ERROR on /diagnostics) or
is waited for (``wait``). With ``max_lead_steps`` the plant starts once the recorder
announced itself on ``recorder_progress`` and stays at most that many steps ahead of it
(flow control: the recorder is lossless).
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import UInt64

from arm_controller import wire
from arm_controller.nodes import ros_params
from arm_controller.nodes.plant.common import PlantNodeBase
from arm_controller.nodes.plant.config import LOCKSTEP, LockstepConfig
from arm_controller.nodes.plant.guard import lockstep_stamp
from arm_controller.wire.cdr import CLOCK, encode
from arm_controller.wire.qos import LOCKSTEP_QOS
from arm_sim.plant import SimulationDiverged


class LockstepPlantNode(PlantNodeBase):
    """``plant`` with ``mode: lockstep``: the state of step k, then its command, then step k+1."""

    MODE = LOCKSTEP

    def __init__(self, **node_options: Any) -> None:
        """``node_options`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__(**node_options)
        cfg = self.lockstep
        self.clock_pub = self.create_publisher(ClockMsg, wire.node_topic(wire.CLOCK), LOCKSTEP_QOS)
        self.acked.insert(1, self.clock_pub)
        self._last_progress = time.monotonic()
        self._last_send = 0.0
        self.recorded = -1  # complete steps the recorder holds (flow control); -1: not ready
        self._held = False  # a state is ready but waits for the recorder
        if cfg.max_lead_steps:
            self.create_subscription(UInt64, wire.node_topic(wire.RECORDER_PROGRESS), self._on_recorder_progress, 10)
        self._announce()

    def _read_mode(self) -> tuple[QoSProfile, QoSProfile]:
        self.lockstep = ros_params.read(self, LockstepConfig)
        self.ack_wait = self.lockstep.command_timeout
        return LOCKSTEP_QOS, LOCKSTEP_QOS

    def _current_stamp(self) -> int:
        return self.plant.stamp_ns

    def _publish_state(self) -> None:
        ns = self.plant.stamp_ns
        state, n = self.plant.state, self.plant.joints  # [q, q'], n joints each
        self.state_pub.publish(self._states.encode(ns, state[:n], state[n:], self.plant.applied))
        period = self.lockstep.clock_period_steps
        if period and self.plant.step_index % period == 0:
            self.clock_pub.publish(encode(CLOCK, {"stamp": ns}))
        self._last_send = time.monotonic()

    def _on_command_data(self, data: bytes) -> None:
        guard = self.guard
        msg = guard.decode(data)
        if msg is None:
            return
        refusal = lockstep_stamp(msg["stamp"], self.plant.stamp_ns, self.config.dt_ns)
        if refusal is not None:
            guard.refuse(*refusal)
            return
        u = guard.check(msg["name"], msg["effort"])
        if u is None:
            return
        try:
            self.plant.step(u)
        except SimulationDiverged as exc:
            self._abort(wire.EXIT_DIVERGED, str(exc))
            return
        self._last_progress = time.monotonic()
        k = self.plant.step_index
        if self._progress_every and k % self._progress_every == 0:
            self._log_progress()
        if k >= self.steps:
            if not self._check_graph(time.monotonic(), final=True):
                self._complete()
            return
        lead = self.lockstep.max_lead_steps
        if lead and k - self.recorded > lead:
            self._held = True  # resumed by _on_recorder_progress
            return
        self._publish_state()

    def _on_array_data(self, data: bytes) -> None:
        self.guard.refuse("unstamped", "Float64MultiArray commands need mode realtime (lockstep needs stamps: "
                                        "use command_interface joint_state)")

    def _on_recorder_progress(self, msg: UInt64) -> None:
        self.recorded = int(msg.data)
        if self._held and self.plant.step_index - self.recorded <= self.lockstep.max_lead_steps:
            self._held = False
            self._last_progress = time.monotonic()
            self._publish_state()

    # -- start-up and the wall-clock watchdog ----------------------------------------------------

    def _start_blocker(self) -> str:
        if self.lockstep.max_lead_steps and self.recorded < 0:  # the recorder has not said it is ready
            return "no ready recorder"
        return ""

    def _extra_foreign(self) -> list[str]:
        commanders = self.command_sub.get_publisher_count()
        if commanders > 1:
            return [f"{commanders} publishers on {self.command_sub.topic_name} (expected 1)"]
        return []

    def _begin(self, now: float) -> None:
        self._last_progress = now
        self._publish_state()

    def _watch(self, now: float) -> None:
        cfg = self.lockstep
        if self.plant.step_index == 0 and now - self._last_send > cfg.resend_period:
            # The first sample can be lost while discovery settles; re-send it until answered.
            self._publish_state()
            return
        waited = now - self._last_progress
        if self._held:
            if waited > cfg.command_timeout:
                self.get_logger().warning(
                    f"waiting for the recorder: it holds {self.recorded} steps, the plant is at "
                    f"{self.plant.step_index}", throttle_duration_sec=5.0,
                )
            return
        if waited > cfg.command_timeout:
            k = self.plant.step_index
            if cfg.timeout_policy == "abort":
                self._abort(wire.EXIT_TIMEOUT, f"no command for step {k} (stamp {self.plant.stamp_ns} ns) "
                                               f"within {cfg.command_timeout:g} s")
            else:
                self.get_logger().warning(
                    f"still waiting for the command of step {k} ({waited:.1f} s)", throttle_duration_sec=5.0
                )
