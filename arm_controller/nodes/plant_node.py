"""``plant``: the simulated arm behind ``/joint_states`` and the command topics.

Two modes (parameter ``mode``):

``lockstep`` (default): at the plant's dt (10 kHz of simulated time) it publishes the
state of step k (``sensor_msgs/JointState``, header.stamp = k dt in sim time, effort =
the torque applied after backlash over the previous step) and advances to k+1 only when
the command with that same stamp arrives on ``/robot_joint_commands``
(``sensor_msgs/JointState`` efforts, the topic_based_ros2_control convention).
``/clock`` follows every ``clock_period_steps`` steps. A command that does not come
within ``command_timeout`` wall seconds ends the run (policy ``abort``, exit status 3,
an ERROR on /diagnostics) or is waited for (``wait``); the log says which.

``realtime``: free-running like a hardware driver (arm_sim.realtime). It integrates at
dt against the wall clock (in batches of steps per timer tick: this is not a real-time
kernel), publishes ``/joint_states`` at ``publish_rate`` with best-effort QoS (optionally
with sampling jitter, dropped samples and quantisation) and holds the latest command
(zero-order hold). Commands come as ``sensor_msgs/JointState`` on
``/robot_joint_commands`` (stamp = the state answered) or as ``std_msgs/Float64MultiArray``
on ``/effort_controller/commands`` (ros2_control's JointGroupEffortController, ordered by
``joints``). The watchdog applies ``safe_action`` (zero torque or a damping brake) from
``watchdog_timeout`` after the last good command, and reports it on /diagnostics.

In both modes a command is refused, counted per reason and logged (at most one line per
reason and second), and never integrated, when it is undecodable, of the wrong length,
for unknown joint names, non-finite, or has a repeated, out-of-order, stale or future
stamp. Efforts beyond ``effort_limit`` are clamped and counted. A real hardware driver
replaces this node behind the same topics (docs/hardware.md).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, UInt64

from arm_controller import wire
from arm_controller.nodes import ros_params
from arm_controller.nodes.runtime import run_node
from arm_controller.safety import EffortLimiter, RateLimitedLog, Refusals, check_command
from arm_controller.wire import diagnostics
from arm_controller.wire.cdr import CLOCK, CdrError, Float64MultiArrayCodec, JointStateCodec, encode
from arm_controller.wire.qos import COMMAND_QOS, DIAGNOSTICS_QOS, LOCKSTEP_QOS, RELIABLE_SENSOR_QOS, SENSOR_QOS
from arm_sim.params import ConfigError, param
from arm_sim.plant import ArmPlant, PlantConfig, SimulationDiverged
from arm_sim.realtime import SAFE_ACTIONS, FreeRunningPlant, SensorModel

INTERRUPTED_ACK_WAIT = 0.3  # wall s: on a signal, how long close() waits for readers' acks in all
GRAPH_CHECK_PERIOD = 0.25  # wall s: how often a running plant looks for foreign nodes (discovery takes ~1-2 s)


@dataclass(frozen=True)
class PlantNodeConfig:
    """How the node runs the plant (the physics is PlantConfig)."""

    joint_names: tuple[str, ...] = field(default=("joint1", "joint2"), metadata=param("Joint names", length=2))
    clock_period_steps: int = field(default=10, metadata=param("Publish /clock every N steps (0: never)", minimum=0))
    expected_subscribers: int = field(
        default=1, metadata=param("Start once /joint_states has this many subscribers", minimum=0)
    )
    startup_timeout: float = field(
        default=60.0, metadata=param("Give up starting after [wall s]", minimum=0.0, minimum_open=True)
    )
    command_timeout: float = field(
        default=5.0,
        metadata=param("Lockstep: longest wait for the command of a step [wall s]", minimum=0.0, minimum_open=True),
    )
    timeout_policy: str = field(
        default="abort", metadata=param("Lockstep: when a command does not come, abort the run or wait",
                                        choices=("abort", "wait"))
    )
    resend_period: float = field(
        default=0.5,
        metadata=param("Re-send the first state until answered, every [wall s]", minimum=0.0, minimum_open=True),
    )
    max_lead_steps: int = field(
        default=0,
        metadata=param("Lockstep flow control: stay at most N steps ahead of /recorder_progress (0: off); "
                       "keep it below the history depth (1000)", minimum=0, maximum=999),
    )
    progress_period: float = field(default=1.0, metadata=param("Log progress every [sim s] (0: never)", minimum=0.0))
    graph_nodes: str = field(
        default="",
        metadata=param("Comma list of the node names of an exclusive graph: any other node on the domain, or a "
                       "second publisher of commands, aborts the run (exit 5) naming it and the domain "
                       "('': no check)"),
    )
    # -- safety (both modes) --
    effort_limit: tuple[float, float] = field(
        default=(0.0, 0.0),
        metadata=param("Largest |torque| per joint [N m]; a command beyond it is clamped and counted "
                       "(0: no limit, the simulation default)", minimum=0.0, length=2),
    )
    # -- free-running (hardware-like) mode --
    mode: str = field(
        default="lockstep",
        metadata=param("lockstep: advance one step per command (sim time); realtime: free-running at dt "
                       "against the wall clock, publishing at publish_rate", choices=("lockstep", "realtime")),
    )
    joints: tuple[str, ...] = field(
        default=("joint1", "joint2"),
        metadata=param("Realtime: order of the efforts in a Float64MultiArray on /effort_controller/commands "
                       "(JointGroupEffortController 'joints'); a permutation of joint_names", length=2),
    )
    publish_rate: float = field(
        default=1000.0, metadata=param("Realtime: /joint_states rate [Hz] on the wall clock", minimum=0.0,
                                       minimum_open=True, maximum=10000.0)
    )
    publish_jitter: float = field(
        default=0.0, metadata=param("Realtime: each sample is taken up to this long before its tick, uniformly "
                                    "[s]; below 1 / publish_rate", minimum=0.0)
    )
    drop_probability: float = field(
        default=0.0, metadata=param("Realtime: probability that a sample is dropped (not published)",
                                    minimum=0.0, maximum=1.0, maximum_open=True)
    )
    position_resolution: float = field(
        default=0.0, metadata=param("Realtime: position quantisation step [rad] (0: none)", minimum=0.0)
    )
    velocity_resolution: float = field(
        default=0.0, metadata=param("Realtime: velocity quantisation step [rad/s] (0: none)", minimum=0.0)
    )
    stamp_clock: str = field(
        default="sim",
        metadata=param("Realtime: stamps in time since the start (sim) or system time, as a driver stamps (system)",
                       choices=("sim", "system")),
    )
    state_reliability: str = field(
        default="best_effort",
        metadata=param("Realtime: /joint_states QoS reliability (best_effort as drivers; reliable to be recorded "
                       "by a reliable subscriber)", choices=("best_effort", "reliable")),
    )
    watchdog_timeout: float = field(
        default=0.05, metadata=param("Realtime: apply safe_action when no good command came for [wall s]",
                                     minimum=0.0, minimum_open=True)
    )
    safe_action: str = field(
        default="zero", metadata=param("Realtime: what the watchdog applies: zero torque, or brake "
                                       "(-brake_damping * q', limited by effort_limit)", choices=SAFE_ACTIONS)
    )
    brake_damping: tuple[float, float] = field(
        default=(5.0, 5.0),
        metadata=param("Realtime: damping of the brake per joint [N m s/rad]", minimum=0.0, length=2),
    )
    command_max_age: float = field(
        default=0.02, metadata=param("Realtime: refuse a JointState command answering a state older than [s] "
                                     "(stale); at least 1 / publish_rate", minimum=0.0, minimum_open=True)
    )
    diagnostics_period: float = field(
        default=1.0, metadata=param("Realtime: publish a status on /diagnostics every [wall s] (0: only on "
                                    "events); lockstep publishes only faults", minimum=0.0)
    )

    def validate(self) -> None:
        """Relations between fields: jitter and command age against the publish period, joint order."""
        period = 1.0 / self.publish_rate
        if self.publish_jitter >= period:
            raise ConfigError("publish_jitter",
                              f"got {self.publish_jitter!r}; expected < 1 / publish_rate = {period:g} s")
        if self.command_max_age < period:
            raise ConfigError("command_max_age",
                              f"got {self.command_max_age!r}; expected >= 1 / publish_rate = {period:g} s")
        if sorted(self.joints) != sorted(self.joint_names):
            raise ConfigError("joints", f"got {list(self.joints)}; expected a permutation of {list(self.joint_names)}")


class PlantNode(Node):
    """``plant``: the simulated arm as a node, in lockstep with the controller or free-running (realtime)."""

    def __init__(self, **node_options: Any) -> None:
        """``node_options`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("plant", **node_options)
        ros_params.declare(self, PlantConfig)
        ros_params.declare(self, PlantNodeConfig)
        self.config = ros_params.read(self, PlantConfig)
        self.node_config = cfg = ros_params.read(self, PlantNodeConfig)
        # The physics is fixed for a run: refuse changes instead of applying them half-way.
        ros_params.refuse_changes(self, "plant parameters are fixed during a run")
        self.plant = ArmPlant(self.config)
        self.steps = self.config.steps
        self.done = False
        self.exit_code = 0
        self.refusals = Refusals()
        self.limiter = EffortLimiter(cfg.effort_limit)
        self._log_refusal = RateLimitedLog(self.get_logger().warning, 1.0)
        self._log_event = RateLimitedLog(self.get_logger().warning, 1.0)
        self._diag_refusals = RateLimitedLog(lambda _m: None, 1.0)  # at most one refusal status per second
        self.started = False
        self.realtime = cfg.mode == "realtime"
        self._matched_at: float | None = None
        self._last_progress = time.monotonic()
        self._last_send = 0.0
        self._created = time.monotonic()
        self._next_graph_check = 0.0
        self.interrupted = False  # set by the spin loop before close() after a signal
        self._progress_every = (
            max(1, round(cfg.progress_period / self.config.dt)) if cfg.progress_period else 0
        )
        self._names = tuple(cfg.joint_names)
        self._states = JointStateCodec(self._names)
        self._arrays = Float64MultiArrayCodec(len(self._names))
        self._array_joints = tuple(cfg.joints)
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.relative(wire.DIAGNOSTICS), DIAGNOSTICS_QOS)
        if self.realtime:
            state_qos = SENSOR_QOS if cfg.state_reliability == "best_effort" else RELIABLE_SENSOR_QOS
            command_qos = COMMAND_QOS
        else:
            state_qos = command_qos = LOCKSTEP_QOS
        self.state_pub = self.create_publisher(JointState, wire.relative(wire.JOINT_STATES), state_qos)
        self.clock_pub = self.create_publisher(ClockMsg, wire.relative(wire.CLOCK), LOCKSTEP_QOS)
        # Raw CDR both ways (arm_controller.wire.cdr): no message-object conversion per step.
        self.command_sub = self.create_subscription(
            JointState, wire.relative(wire.COMMANDS), self._on_command, command_qos, raw=True
        )
        self.array_sub = self.create_subscription(
            Float64MultiArray, wire.relative(wire.EFFORT_COMMANDS), self._on_array_command, command_qos, raw=True
        )
        self.recorded = -1  # complete steps the recorder holds (flow control); -1: not ready
        self._held = False  # a state is ready but waits for the recorder
        if cfg.max_lead_steps and not self.realtime:
            self.create_subscription(UInt64, wire.relative(wire.RECORDER_PROGRESS), self._on_recorder_progress, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.watchdog = self.create_timer(0.05, self._on_watchdog, clock=steady)
        # Realtime state.
        self.free: FreeRunningPlant | None = None
        self._stamp_offset = 0
        self._last_published: int | None = None  # stamp of the newest published state
        self._last_command_stamp: int | None = None
        self.applied_commands = 0
        self.published = 0
        self._next_status = 0.0
        self._progress_mark = 0
        if self.realtime:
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
            self.ticker = self.create_timer(1.0 / cfg.publish_rate, self._on_tick, clock=steady)
        self.get_logger().info(
            f"plant ready ({cfg.mode}): dt = {self.config.dt:g} s, {self.steps} steps ({self.config.duration:g} s), "
            f"seed {self.config.seed}; waiting for {cfg.expected_subscribers} subscriber(s)"
        )

    @property
    def refused(self) -> int:
        """Commands refused so far (every reason)."""
        return self.refusals.total

    # -- refusals, limits and diagnostics -------------------------------------------------------

    def _refuse(self, reason: str, message: str) -> None:
        n = self.refusals.add(reason)
        self._log_refusal(reason, f"refused command #{n} ({reason}): {message}")
        # Lockstep: a repeated answer to the re-sent first state is benign and reports nothing.
        if reason != "repeated" and self._diag_refusals("refused", ""):
            self._publish_diagnostics(diagnostics.WARN, f"refused command ({reason}): {message}")

    def _limit(self, effort: tuple[float, ...]) -> tuple[float, float]:
        limited, clamped = self.limiter(effort)
        if clamped:
            self._log_event("clamped", f"command {list(effort)} clamped to {list(limited)} by effort_limit "
                                       f"{list(self.node_config.effort_limit)} ({self.limiter.clamped} so far)")
        return limited[0], limited[1]

    def _stamp(self, step: int) -> int:
        return self._stamp_offset + step * self.config.dt_ns

    def _status_values(self) -> dict[str, Any]:
        values: dict[str, Any] = {
            "mode": self.node_config.mode, "step": self.plant.step_index, "stamp_ns": self._current_stamp(),
            "refused": self.refusals.total, "clamped": self.limiter.clamped,
        }
        values.update({f"refused_{k}": v for k, v in sorted(self.refusals.counts.items())})
        if self.free is not None:
            values.update({
                "watchdog": "tripped" if self.free.tripped else "ok", "safe_action": self.free.safe_action,
                "watchdog_trips": self.free.trips, "safe_steps": self.free.safe_steps,
                "commands_applied": self.applied_commands, "samples_published": self.published,
                "samples_dropped": self.free.dropped,
                "command_silence_ms": round(self.free.silence_ns(time.monotonic_ns()) * 1e-6, 3),
            })
        return values

    def _current_stamp(self) -> int:
        return self._stamp(self.plant.step_index) if self.realtime else self.plant.stamp_ns

    def _publish_diagnostics(self, level: int, message: str) -> None:
        self.diag_pub.publish(diagnostics.encode(
            self._current_stamp(), diagnostics.plant_status(level, message, self._status_values())
        ))

    def _abort(self, code: int, message: str) -> None:
        """End the run; the ERROR on /diagnostics carries the run status and the sim time (for the bag)."""
        self.get_logger().error(f"run aborted: {message}")
        statuses = {wire.EXIT_DIVERGED: diagnostics.DIVERGED, wire.EXIT_TIMEOUT: diagnostics.TIMED_OUT}
        status = statuses.get(code, diagnostics.FAILED)
        values = diagnostics.abort_values(self._status_values(), status, self.plant.time)
        self.diag_pub.publish(diagnostics.encode(
            self._current_stamp(), diagnostics.plant_status(diagnostics.ERROR, f"run aborted: {message}", values)
        ))
        self._finish(code)

    # -- lockstep -------------------------------------------------------------------------

    def _publish_state(self) -> None:
        ns = self.plant.stamp_ns
        q1, q2, v1, v2 = self.plant.state
        self.state_pub.publish(self._states.encode(ns, (q1, q2), (v1, v2), self.plant.applied))
        period = self.node_config.clock_period_steps
        if period and self.plant.step_index % period == 0:
            self.clock_pub.publish(encode(CLOCK, {"stamp": ns}))
        self._last_send = time.monotonic()

    def _decode_command(self, data: bytes) -> dict[str, Any] | None:
        """The JointState command in ``data``, or None (refused as undecodable)."""
        try:
            return self._states.decode(data)
        except CdrError as exc:
            self._refuse("undecodable", f"undecodable JointState: {exc}")
            return None

    def _on_command(self, data: bytes) -> None:
        if not self.started or self.done:
            return
        if self.realtime:
            self._on_realtime_command(data)
            return
        msg = self._decode_command(data)
        if msg is None:
            return
        stamp = msg["stamp"]
        expected = self.plant.stamp_ns
        if stamp != expected:
            if stamp > expected:
                reason = "future"
            else:
                reason = "repeated" if stamp == expected - self.config.dt_ns else "out_of_order"
            self._refuse(reason, f"stamp {stamp} ns does not answer the current state ({expected} ns)")
            return
        refusal, checked = check_command(msg["name"], msg["effort"], self._names)
        if refusal is not None:
            self._refuse(refusal, str(checked))
            return
        u = self._limit(checked)  # type: ignore[arg-type]
        try:
            self.plant.step(u)
        except SimulationDiverged as exc:
            self._abort(wire.EXIT_DIVERGED, str(exc))
            return
        self._last_progress = time.monotonic()
        k = self.plant.step_index
        if self._progress_every and k % self._progress_every == 0:
            self.get_logger().info(f"sim t = {self.plant.time:.3f} s, step {k}/{self.steps}")
        if k >= self.steps:
            if not self._check_graph(time.monotonic(), final=True):
                self._complete()
            return
        lead = self.node_config.max_lead_steps
        if lead and k - self.recorded > lead:
            self._held = True  # resumed by _on_recorder_progress
            return
        self._publish_state()

    def _complete(self) -> None:
        extra = ""
        if self.refusals.total:
            extra += f" ({self.refusals.summary()})"
        if self.limiter.clamped:
            extra += f", {self.limiter.clamped} clamped"
        if self.free is not None:
            extra += f", {self.free.trips} watchdog trip(s), {self.free.safe_steps} safe step(s)"
        self.get_logger().info(
            f"run complete: {self.plant.step_index}/{self.steps} steps, {self.refusals.total} command(s) refused{extra}"
        )
        if self.realtime:
            self._publish_diagnostics(diagnostics.ERROR if self.free and self.free.tripped else diagnostics.OK,
                                      "run complete")
        self._finish(0)

    def _on_array_command(self, data: bytes) -> None:
        if not self.started or self.done:
            return
        if not self.realtime:
            self._refuse("unstamped", "Float64MultiArray commands need mode realtime (lockstep needs stamps: "
                                      "use command_interface joint_state)")
            return
        try:
            msg = self._arrays.decode(data)
        except CdrError as exc:
            self._refuse("undecodable", f"undecodable Float64MultiArray: {exc}")
            return
        reason, checked = check_command(self._array_joints, msg["data"], self._names)
        if reason is not None:
            self._refuse(reason, f"Float64MultiArray: {checked}")
            return
        self._apply(self._limit(checked))  # type: ignore[arg-type]

    def _on_recorder_progress(self, msg: UInt64) -> None:
        self.recorded = int(msg.data)
        if self._held and self.plant.step_index - self.recorded <= self.node_config.max_lead_steps:
            self._held = False
            self._last_progress = time.monotonic()
            self._publish_state()

    def _finish(self, code: int) -> None:
        self.done = True
        self.exit_code = code

    # -- realtime -------------------------------------------------------------------------------

    def _on_realtime_command(self, data: bytes) -> None:
        msg = self._decode_command(data)
        if msg is None:
            return
        stamp = msg["stamp"]
        newest = self._last_published
        last = self._last_command_stamp
        if newest is None or stamp > newest:
            self._refuse("future", f"stamp {stamp} ns answers no published state (newest {newest} ns)")
            return
        if last is not None and stamp <= last:
            reason = "repeated" if stamp == last else "out_of_order"
            self._refuse(reason, f"stamp {stamp} ns is not after the last command applied ({last} ns)")
            return
        assert self.free is not None
        now_stamp = self._stamp(self.free.due_step(time.monotonic_ns()))
        age = now_stamp - stamp
        if age > self.node_config.command_max_age * 1e9:
            self._refuse("stale", f"stamp {stamp} ns is {age * 1e-6:.1f} ms old "
                                  f"(command_max_age {self.node_config.command_max_age:g} s)")
            return
        refusal, checked = check_command(msg["name"], msg["effort"], self._names)
        if refusal is not None:
            self._refuse(refusal, str(checked))
            return
        self._last_command_stamp = stamp
        self._apply(self._limit(checked))  # type: ignore[arg-type]

    def _apply(self, effort: tuple[float, float]) -> None:
        assert self.free is not None
        try:
            self.free.command(effort, time.monotonic_ns())
        except SimulationDiverged as exc:
            self._abort(wire.EXIT_DIVERGED, str(exc))
            return
        self.applied_commands += 1
        self._report_events()

    def _report_events(self) -> None:
        assert self.free is not None
        for event in self.free.take_events():
            t = self._stamp(event.step) * 1e-9
            if event.kind == "trip":
                message = (f"watchdog: no command for {event.silence_ns * 1e-6:.1f} ms; applying "
                           f"{self.free.safe_action} from step {event.step} (t = {t:.4f} s)")
                self.get_logger().error(message)
                self._publish_diagnostics(diagnostics.ERROR, message)
            else:
                message = (f"watchdog: commands resumed after {event.silence_ns * 1e-6:.1f} ms at step {event.step} "
                           f"(t = {t:.4f} s)")
                self.get_logger().warning(message)
                self._publish_diagnostics(diagnostics.OK, message)

    def _on_tick(self) -> None:
        if not self.started or self.done:
            return
        assert self.free is not None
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
        period = self.node_config.diagnostics_period
        wall = time.monotonic()
        if period and wall >= self._next_status:
            self._next_status = wall + period
            tripped = self.free.tripped
            level = diagnostics.ERROR if tripped else (diagnostics.WARN if self.refusals.total else diagnostics.OK)
            self._publish_diagnostics(level, "watchdog tripped: safe action applied" if tripped else "running")
        k = self.plant.step_index
        if self._progress_every and k // self._progress_every != self._progress_mark:
            self._progress_mark = k // self._progress_every
            self.get_logger().info(f"sim t = {self.plant.time:.3f} s, step {k}/{self.steps}")
        if k >= self.steps:
            self._complete()

    # -- start-up and lockstep watchdog (wall clock) -----------------------------------------------

    def _on_watchdog(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        if not self.started:
            self._try_start(now)
            return
        if self._check_graph(now):
            return
        if self.realtime:
            return  # the tick runs the realtime watchdog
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
                self._abort(wire.EXIT_TIMEOUT, f"no command for step {k} (stamp {self.plant.stamp_ns} ns) "
                                          f"within {self.node_config.command_timeout:g} s")
            else:
                self.get_logger().warning(
                    f"still waiting for the command of step {k} ({waited:.1f} s)", throttle_duration_sec=5.0
                )

    def _foreign(self) -> str:
        """What of the domain is not this exclusive graph ('' when all is ours or unchecked)."""
        own = {n.strip() for n in self.node_config.graph_nodes.split(",") if n.strip()}
        if not own:
            return ""
        names = sorted(
            f"{ns.rstrip('/')}/{name}" for name, ns in self.get_node_names_and_namespaces() if name not in own
        )
        commanders = self.command_sub.get_publisher_count()
        found = []
        if names:
            found.append(f"foreign node(s) {', '.join(names)}")
        if not self.realtime and commanders > 1:
            found.append(f"{commanders} publishers on robot_joint_commands (expected 1)")
        if not found:
            return ""
        return (f"{' and '.join(found)} on ROS_DOMAIN_ID {self.context.get_domain_id()}: another graph or a "
                f"user's node shares this run's domain")

    def _check_graph(self, now: float, final: bool = False) -> bool:
        """Abort an exclusive graph that a foreign participant joined; True when it did.

        Checked at the start, every GRAPH_CHECK_PERIOD, and (``final``) before a run is
        declared complete, so a polluted run never ends as a good one."""
        if now < self._next_graph_check and not final:
            return False
        self._next_graph_check = now + GRAPH_CHECK_PERIOD
        foreign = self._foreign()
        if foreign:
            self._abort(wire.EXIT_FOREIGN, foreign)
            return True
        return False

    def _try_start(self, now: float) -> None:
        cfg = self.node_config
        commanders = self.command_sub.get_publisher_count() + (
            self.array_sub.get_publisher_count() if self.realtime else 0
        )
        matched = (
            self.state_pub.get_subscription_count() >= cfg.expected_subscribers
            and commanders >= 1
            and (self.realtime or not cfg.max_lead_steps or self.recorded >= 0)  # the recorder said it is ready
        )
        if not matched:
            self._matched_at = None
            if now - self._created > cfg.startup_timeout:
                effort = wire.relative(wire.EFFORT_COMMANDS)
                topics = wire.relative(wire.COMMANDS) + (f" or {effort}" if self.realtime else "")
                self._abort(
                    wire.EXIT_TIMEOUT,
                    f"no controller after {cfg.startup_timeout:g} s "
                    f"({self.state_pub.get_subscription_count()} subscriber(s) on joint_states, "
                    f"{commanders} publisher(s) on {topics}"
                    + (", no ready recorder" if cfg.max_lead_steps and self.recorded < 0 and not self.realtime else "")
                    + ")",
                )
            return
        if self._matched_at is None:
            self._matched_at = now
            return
        if now - self._matched_at >= 0.3:  # let both sides finish matching
            self._next_graph_check = 0.0
            if self._check_graph(now):
                return
            self.started = True
            self._last_progress = now
            nodes = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in self.get_node_names_and_namespaces())
            self.get_logger().info(f"graph matched: starting the run (nodes on ROS_DOMAIN_ID "
                                   f"{self.context.get_domain_id()}: {', '.join(nodes)})")
            if self.free is not None:
                if cfg.stamp_clock == "system":
                    self._stamp_offset = time.time_ns()
                self.free.start(time.monotonic_ns())
                self._on_tick()
            else:
                self._publish_state()

    def close(self) -> None:
        """Log where the run stopped and let reliable readers take the writers' last samples."""
        if not self.done:
            self.get_logger().info(f"stopped at step {self.plant.step_index}/{self.steps}")
        # Reliable readers (the recorder) may still be behind: the samples still in the
        # writers' history are lost if the process ends before they are acknowledged. On a
        # signal the whole graph is stopping: wait briefly, the node must exit within 1 s.
        budget = INTERRUPTED_ACK_WAIT if self.interrupted else 3 * self.node_config.command_timeout
        deadline = time.monotonic() + budget
        for pub in (self.state_pub, self.clock_pub, self.diag_pub):
            wait = min(self.node_config.command_timeout, max(0.0, deadline - time.monotonic()))
            if not pub.wait_for_all_acked(Duration(seconds=wait)):
                self.get_logger().warning(f"{pub.topic_name}: not every sample was acknowledged by its readers")


def main(args: Sequence[str] | None = None) -> int:
    """``plant`` executable: run the node until the run ends or a signal comes (exits with its status)."""
    code = run_node(PlantNode, args)
    if args is None:
        sys.exit(code)
    return code


if __name__ == "__main__":
    main()
