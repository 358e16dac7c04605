"""The real-time plant: free-running like a hardware driver (:mod:`arm_sim.realtime`).

It integrates at dt against the wall clock (in batches of steps per timer tick: this is
not a real-time kernel), publishes ``joint_states`` at ``publish_rate`` with best-effort
QoS (optionally with sampling jitter, dropped samples and quantisation) and holds the
latest command (zero-order hold). Commands come as ``sensor_msgs/JointState`` on
``robot_joint_commands`` (stamp = the state answered; refused when it answers no
published state, is not after the last one applied, or is older than
``command_max_age``) or as ``std_msgs/Float64MultiArray`` on ``effort_controller/commands``
(ros2_control's forward_command_controller with ``interface_name: effort``, ordered by
``joints``). The watchdog applies ``safe_action`` (zero torque or a damping brake) from
``watchdog_timeout`` after the last good command, and reports it on /diagnostics, with a
status every ``diagnostics_period``.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.qos import QoSProfile

from arm_controller import wire
from arm_controller.nodes import ros_params
from arm_controller.nodes.plant.common import PlantNodeBase
from arm_controller.nodes.plant.config import REALTIME, RealtimeConfig
from arm_controller.nodes.plant.guard import realtime_stamp
from arm_controller.wire import diagnostics
from arm_controller.wire.cdr import CdrError, Float64MultiArrayCodec
from arm_controller.wire.qos import COMMAND_QOS, RELIABLE_SENSOR_QOS, SENSOR_QOS
from arm_sim.params import ConfigError
from arm_sim.plant import SimulationDiverged
from arm_sim.realtime import CommandLatency, FreeRunningPlant, SensorModel


class RealtimePlantNode(PlantNodeBase):
    """``plant`` with ``mode: realtime``: free-running at dt on the wall clock, commands held."""

    MODE = REALTIME

    def __init__(self, **node_options: Any) -> None:
        """``node_options`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__(**node_options)
        cfg = self.realtime
        self._arrays = Float64MultiArrayCodec(len(self._names))
        self._array_joints = tuple(cfg.joints)
        self._stamp_offset = 0
        self._last_published: int | None = None  # stamp of the newest published state
        self._last_command_stamp: int | None = None
        self.applied_commands = 0
        self.latency = CommandLatency(round(1e9 / cfg.publish_rate))  # the commands' lateness, in the final status
        self._final = False
        self.published = 0
        self._next_status = 0.0
        self._progress_mark = 0
        self.free = FreeRunningPlant(
            self.plant,
            SensorModel(
                period_ns=round(1e9 / cfg.publish_rate), jitter_ns=round(cfg.publish_jitter * 1e9),
                drop_probability=cfg.drop_probability, position_resolution=cfg.position_resolution,
                velocity_resolution=cfg.velocity_resolution, seed=self.config.seed,
            ),
            watchdog_timeout_ns=round(cfg.watchdog_timeout * 1e9), safe_action=cfg.safe_action,
            brake_damping=cfg.brake_damping, limit=self.limiter, end_step=self.steps,
        )
        self.ticker = self.create_timer(1.0 / cfg.publish_rate, self._on_tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._announce()

    def _read_mode(self) -> tuple[QoSProfile, QoSProfile]:
        try:
            # On the arm's joints: joints in joint_names' order, the brake on each, unless given.
            self.realtime = cfg = ros_params.read(self, RealtimeConfig).for_arm(self.node_config.joint_names,
                                                                              ros_params.given(self))
        except ConfigError as exc:
            raise ConfigError(exc.key, exc.message, f"node '{self.get_name()}'") from None
        return (SENSOR_QOS if cfg.state_reliability == "best_effort" else RELIABLE_SENSOR_QOS), COMMAND_QOS

    def _joint_parameters(self) -> dict[str, Any]:
        return {"joints": self.realtime.joints, "brake_damping": self.realtime.brake_damping}

    def _stamp(self, step: int) -> int:
        return self._stamp_offset + step * self.config.dt_ns

    def _current_stamp(self) -> int:
        return self._stamp(self.plant.step_index)

    def _commanders(self) -> int:
        return self.command_sub.get_publisher_count() + self.array_sub.get_publisher_count()

    def _command_topics(self) -> str:
        return f"{self.command_sub.topic_name} or {self.array_sub.topic_name}"

    def _status_extra(self) -> dict[str, Any]:
        return {
            "watchdog": "tripped" if self.free.tripped else "ok", "safe_action": self.free.safe_action,
            "watchdog_trips": self.free.trips, "safe_steps": self.free.safe_steps,
            "commands_applied": self.applied_commands, "samples_published": self.published,
            "samples_dropped": self.free.dropped, "commands_late": self.latency.late,
            **(self.latency.summary() if self._final else {}),
            "command_silence_ms": round(self.free.silence_ns(time.monotonic_ns()) * 1e-6, 3),
        }

    def _summary_extra(self) -> str:
        return f", {self.free.trips} watchdog trip(s), {self.free.safe_steps} safe step(s)"

    def _abort(self, code: int, message: str) -> None:
        self._final = True  # an aborted run's status carries the latency percentiles too
        super()._abort(code, message)

    def _on_complete(self) -> None:
        self._final = True  # the last status carries the latency percentiles
        self._publish_diagnostics(diagnostics.ERROR if self.free.tripped else diagnostics.OK, "run complete")

    # -- commands ----------------------------------------------------------------------------------

    def _on_command_data(self, data: bytes) -> None:
        guard = self.guard
        msg = guard.decode(data)
        if msg is None:
            return
        stamp = msg["stamp"]
        now_stamp = self._stamp(self.free.due_step(time.monotonic_ns()))
        refusal = realtime_stamp(stamp, self._last_published, self._last_command_stamp, now_stamp,
                                 self.realtime.command_max_age)
        if refusal is not None:
            guard.refuse(*refusal)
            return
        effort = guard.check(msg["name"], msg["effort"])
        if effort is None:
            return
        self._last_command_stamp = stamp
        self.latency.add(now_stamp - stamp)  # its age on the plant's step grid
        self._apply(effort)

    def _on_array_data(self, data: bytes) -> None:
        try:
            msg = self._arrays.decode(data)
        except CdrError as exc:
            self.guard.refuse("undecodable", f"undecodable Float64MultiArray: {exc}")
            return
        effort = self.guard.check(self._array_joints, msg["data"], "Float64MultiArray: ")
        if effort is not None:
            self._apply(effort)

    def _apply(self, effort: tuple[float, ...]) -> None:
        try:
            self.free.command(effort, time.monotonic_ns())  # type: ignore[arg-type]  # the plant's joints
        except SimulationDiverged as exc:
            self._abort(wire.EXIT_DIVERGED, str(exc))
            return
        self.applied_commands += 1
        self._report_events()

    def _report_events(self) -> None:
        for event in self.free.take_events():
            t = self._stamp(event.step) * 1e-9
            if event.kind == "trip":
                message = (f"watchdog: no command for {event.silence_ns * 1e-6:.1f} ms; applying "
                           f"{self.free.safe_action} from step {event.step} (t = {t:.4f} s)")
                self.log.error(message)
                self._publish_diagnostics(diagnostics.ERROR, message)
            else:
                message = (f"watchdog: commands resumed after {event.silence_ns * 1e-6:.1f} ms at step {event.step} "
                           f"(t = {t:.4f} s)")
                self.log.warning(message)
                self._publish_diagnostics(diagnostics.OK, message)

    # -- the free-running loop -------------------------------------------------------------------

    def _begin(self, now: float) -> None:
        if self.realtime.stamp_clock == "system":
            self._stamp_offset = time.time_ns()
        self.free.start(time.monotonic_ns())
        self._on_tick()

    def _on_tick(self) -> None:
        if not self.started or self.done:
            return
        now = time.monotonic_ns()
        try:
            sample = self.free.sample(now)
        except SimulationDiverged as exc:
            self._abort(wire.EXIT_DIVERGED, str(exc))
            return
        self._report_events()
        if sample is not None:
            stamp = self._stamp(sample.step)
            self.state_pub.publish(self._states.encode(stamp, sample.position, sample.velocity, sample.effort))
            self._last_published = stamp
            self.published += 1
        period = self.realtime.diagnostics_period
        wall = time.monotonic()
        if period and wall >= self._next_status:
            self._next_status = wall + period
            tripped = self.free.tripped
            level = diagnostics.ERROR if tripped else (diagnostics.WARN if self.refusals.total else diagnostics.OK)
            self._publish_diagnostics(level, "watchdog tripped: safe action applied" if tripped else "running")
        k = self.plant.step_index
        if self._progress_every and k // self._progress_every != self._progress_mark:
            self._progress_mark = k // self._progress_every
            self._log_progress()
        if k >= self.steps:
            self._complete()
