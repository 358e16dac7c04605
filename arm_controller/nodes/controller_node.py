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

A command the law got wrong is never sent: a step that raises, or returns what
:func:`arm_controller.controllers.base.output_problem` refuses (a non-finite or
wrong-length effort, ...), ends the node at once with the traceback (if any) in its log,
the line ``controller: law failed: <the message the in-process engine gives>`` and
exit status 7 (:data:`arm_controller.wire.EXIT_LAW_FAILED`).
"""

from __future__ import annotations

import math
import sys
import traceback
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm_controller import wire
from arm_controller.controllers import Controller, registry
from arm_controller.controllers.base import law_failure, law_raised, output_problem
from arm_controller.controllers.config import ControllerConfig
from arm_controller.nodes import ros_params
from arm_controller.nodes.controller_config import ControllerNodeConfig
from arm_controller.nodes.runtime import run_node
from arm_controller.paths import config_dir
from arm_controller.safety import EffortLimiter, RateLimitedLog, Refusals, joint_order
from arm_controller.trajectories import Reference, make_reference
from arm_controller.wire.cdr import CdrError, ControllerStateCodec, Float64MultiArrayCodec, JointStateCodec
from arm_controller.wire.qos import COMMAND_PUBLISH_QOS, LOCKSTEP_QOS, SENSOR_QOS
from arm_msgs.msg import ControllerState
from arm_sim import params
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError

# Fixed once the node runs: the codecs, publishers and QoS are built from them.
LAW_READ_ONLY = frozenset({"controller_type", "joint_names"})
NODE_READ_ONLY = frozenset({"command_interface", "command_joints", "qos_profile", "reference_time"})
REFERENCE_FIELDS = frozenset({"trajectory"})  # a change of these replaces the reference, not the law


class ControllerNode(Node):
    """A control law from the registry as a node: /joint_states in, commands and /controller_state out."""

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
        self.config_class = plugin.config_class
        defaults: dict[str, Any] = {}
        if preload:
            path = registry.parameter_file(config_dir(), ctype)
            # The shared nominal model (config/model.yaml, the fields this law has), then its file.
            defaults = params.read_node_file(path, "controller", self.config_class, ArmParameters, config_dir())
            defaults.pop("controller_type", None)
        defaults["controller_type"] = ctype
        ros_params.declare(self, self.config_class, defaults, read_only=LAW_READ_ONLY)
        ros_params.declare(self, ControllerNodeConfig, defaults, read_only=NODE_READ_ONLY)
        self.node_config = ros_params.read(self, ControllerNodeConfig)
        self._configure(ros_params.read(self, self.config_class))
        ros_params.validate_on_set(self, self.config_class, self._reconfigure)
        ros_params.validate_on_set(self, ControllerNodeConfig, self._reconfigure_node)

        self.done = False
        self.exit_code = 0
        self.refusals = Refusals()
        self.answered = 0
        self.gaps = 0  # estimator resets after a gap in the stamps
        self.limiter = EffortLimiter(self.node_config.effort_limit)
        self._log = RateLimitedLog(self.get_logger().warning, 1.0)
        self._last_stamp: int | None = None
        self._origin: int | None = None
        self._last_command = b""
        self._type = ctype
        self._commands = JointStateCodec(self.config.joint_names)
        self._terms = plugin.term_names
        self._term_count = 2 * len(plugin.term_names)
        self._states = ControllerStateCodec(ctype, self.config.joint_names, plugin.term_names)
        ncfg = self.node_config
        realtime = ncfg.qos_profile == "realtime"
        # Raw CDR both ways (arm_controller.wire.cdr): no message-object conversion per step.
        if ncfg.command_interface == "joint_state":
            self.command_pub = self.create_publisher(
                JointState, wire.relative(wire.COMMANDS), COMMAND_PUBLISH_QOS if realtime else LOCKSTEP_QOS)
            self._arrays: Float64MultiArrayCodec | None = None
        else:
            self.command_pub = self.create_publisher(
                Float64MultiArray, wire.relative(wire.EFFORT_COMMANDS),
                COMMAND_PUBLISH_QOS if realtime else LOCKSTEP_QOS)
            self._arrays = Float64MultiArrayCodec(len(self.config.joint_names))
        self.state_pub = self.create_publisher(ControllerState, wire.relative(wire.CONTROLLER_STATE), LOCKSTEP_QOS)
        self.create_subscription(JointState, wire.relative(wire.JOINT_STATES), self._on_state,
                                 SENSOR_QOS if realtime else LOCKSTEP_QOS, raw=True)
        self.get_logger().info(
            f"controller '{ctype}' ready on trajectory '{self.config.trajectory}'"
            + (f" ({ncfg.qos_profile} QoS, commands as {ncfg.command_interface})" if realtime or self._arrays else "")
        )

    def _configure(self, config: ControllerConfig) -> None:
        ncfg = self.node_config
        if sorted(ncfg.command_joints) != sorted(config.joint_names):
            raise ConfigError("command_joints", f"got {list(ncfg.command_joints)}; expected a permutation of "
                                                f"joint_names {list(config.joint_names)}")
        self.config = config
        self.law: Controller = registry.make_controller(config)
        self.reference: Reference = make_reference(config.trajectory)
        self._index: list[int] | None = None
        self._array_order = [list(config.joint_names).index(j) for j in ncfg.command_joints]
        self._gap_ns = round(ncfg.max_sample_gap * 1e9)
        if ncfg.tde_delay_time and not self.law.use_delay_time(ncfg.tde_delay_time, ncfg.max_sample_gap):
            self.get_logger().warning(f"tde_delay_time is ignored: '{config.controller_type}' has no TDE")

    def _reconfigure(self, config: ControllerConfig, changed: frozenset[str]) -> None:
        """Apply an accepted change of the law's parameters (post-set) to the part it concerns.

        A new ``trajectory`` replaces the reference. Other fields go to the law's
        ``reconfigure`` hook, which takes new gains, model or surface in place (integral,
        NN weights and TDE history stay); a law that cannot (a change of structure, such
        as the TDE delay or the NN's centres) is rebuilt from the new config, its state
        starting afresh, and the log says so. The node's own history (last stamp,
        reference origin, counters) stays.
        """
        names = ", ".join(sorted(changed))
        law_fields = changed - REFERENCE_FIELDS
        if law_fields and not self.law.reconfigure(config, law_fields):
            self._configure(config)
            self.get_logger().warning(f"{names} changed: the law is rebuilt with the new configuration (its "
                                      "integral, NN weights and TDE history start afresh)")
            return
        self.config = config
        if changed & REFERENCE_FIELDS:
            self.reference = make_reference(config.trajectory)
        what = f"reference '{config.trajectory}'; " if changed & REFERENCE_FIELDS else ""
        self.get_logger().info(f"{names} changed: {what}the law keeps its state")

    def _reconfigure_node(self, node_config: ControllerNodeConfig, changed: frozenset[str]) -> None:
        """Apply an accepted change of the node's own parameters (post-set) to the part it concerns.

        ``effort_limit`` replaces the limiter (the clamp count goes on); ``max_sample_gap``
        sets the gap threshold; ``tde_delay_time``, or ``max_sample_gap`` while a delay time
        is in use (the TDE's sample age), go to the law's ``use_delay_time`` hook: the TDE
        history starts afresh, the integral and the NN weights stay. The law is never rebuilt.
        """
        self.node_config = node_config
        names = ", ".join(sorted(changed))
        if "effort_limit" in changed:
            clamped = self.limiter.clamped
            self.limiter = EffortLimiter(node_config.effort_limit)
            self.limiter.clamped = clamped
        self._gap_ns = round(node_config.max_sample_gap * 1e9)
        delay = node_config.tde_delay_time
        if "tde_delay_time" in changed or ("max_sample_gap" in changed and delay):
            if self.law.use_delay_time(delay, node_config.max_sample_gap if delay else 0.0):
                self.get_logger().warning(f"{names} changed: the TDE delay is set anew (its history starts "
                                          "afresh; the rest of the law's state stays)")
                return
            if delay:
                self.get_logger().warning(f"tde_delay_time is ignored: '{self.config.controller_type}' has no TDE")
        self.get_logger().info(f"{names} changed; the law keeps its state")

    def _reset_estimators(self) -> None:
        """Forget the sample history (the law's sample-gap hook); what it learnt stays."""
        self.law.sample_gap()

    @property
    def refused(self) -> int:
        """States refused so far (all reasons)."""
        return self.refusals.total

    def _refuse(self, reason: str, message: str) -> None:
        n = self.refusals.add(reason)
        self._log(reason, f"refused state #{n} ({reason}): {message}")

    def _on_state(self, data: bytes) -> None:
        if self.done:  # the law failed: the node is ending
            return
        try:
            msg = self._commands.decode(data)
        except CdrError as exc:
            self._refuse("undecodable", f"undecodable JointState: {exc}")
            return
        stamp = msg["stamp"]
        last = self._last_stamp
        if last is not None and stamp <= last:
            if stamp == last:
                if self._last_command:
                    self.command_pub.publish(self._last_command)  # a re-sent state: answer it again
            else:
                self._refuse("out_of_order", f"stamp {stamp} ns is older than the last one ({last} ns)")
            return
        names = msg["name"]
        if self._index is None:
            self._index = joint_order(names, self.config.joint_names, exact=False) if names else [0, 1]
            if self._index is None:
                self._refuse("unknown_joint",
                             f"joint names {list(names)} do not contain {list(self.config.joint_names)}")
                return
        position = msg["position"]
        if len(position) < 2:
            self._refuse("wrong_length", f"{len(position)} positions for 2 joints")
            return
        i, j = self._index
        q = (position[i], position[j])
        if not (math.isfinite(q[0]) and math.isfinite(q[1])):
            self._refuse("non_finite", f"non-finite position [{q[0]}, {q[1]}]")
            return
        if last is not None and self._gap_ns and stamp - last > self._gap_ns:
            self.gaps += 1
            self._log("gap", f"{(stamp - last) * 1e-6:.1f} ms since the previous state (max_sample_gap "
                             f"{self.node_config.max_sample_gap:g} s): differentiator and TDE history reset "
                             f"({self.gaps} so far)")
            self._reset_estimators()
        if self._origin is None:
            self._origin = stamp if self.node_config.reference_time == "first_sample" else 0
        ref = self.reference.sample((stamp - self._origin) * 1e-9)
        try:
            out = self.law.step(stamp, q, ref)
        except Exception as exc:  # third-party code: its traceback in the log, the run ended in one line
            traceback.print_exc()
            self._law_failed(f"{law_raised(self._type, stamp, exc)} {wire.TRACEBACK_HERE}")
            return
        problem = output_problem(out, self._term_count)
        if problem is not None:
            self._law_failed(law_failure(self._type, stamp, problem))
            return
        self._last_stamp = stamp

        effort = out.effort
        if self.limiter.active:
            effort = self._clamp(effort, q, out.velocity)
        if self._arrays is None:
            command = self._commands.encode(stamp, (), (), effort)
        else:
            command = self._arrays.encode([effort[k] for k in self._array_order])
        self.command_pub.publish(command)
        self._last_command = command
        v = out.velocity
        weights = self.law.weights()
        self.state_pub.publish(self._states.encode({
            "stamp": stamp, "controller_type": self._type, "step": self.answered, "dt": out.dt,
            "joint_names": self.config.joint_names, "position": q, "velocity": v,
            "reference_position": ref.position, "reference_velocity": ref.velocity,
            "reference_acceleration": ref.acceleration,
            "error": (q[0] - ref.position[0], q[1] - ref.position[1]),
            "velocity_error": (v[0] - ref.velocity[0], v[1] - ref.velocity[1]),
            "effort": effort, "term_names": self._terms, "terms": out.terms,
            "nn_weight_norm": self.law.weight_norm(), "nn_weights": weights,
        }))
        self.answered += 1

    def _law_failed(self, message: str) -> None:
        """End the node: nothing more is sent, the last line says why (read by the graph engine)."""
        self._last_command = b""
        self.done = True
        self.exit_code = wire.EXIT_LAW_FAILED
        print(f"{wire.LAW_FAILED}{message}", file=sys.stderr, flush=True)

    def _clamp(self, effort: tuple[float, float], q: tuple[float, float],
               v: tuple[float, float]) -> tuple[float, float]:
        limited, clamped = self.limiter(effort)
        if not clamped:
            return effort
        self._log("clamped", f"command {list(effort)} clamped to {list(limited)} by effort_limit "
                             f"{list(self.node_config.effort_limit)} ({self.limiter.clamped} so far)")
        sent = (limited[0], limited[1])
        self.law.effort_limited(effort, sent, q, v)  # e.g. the TDE pairs the acceleration with what was sent
        return sent

    def close(self) -> None:
        """Log what the node answered, refused, clamped and did not send."""
        extra = f" ({self.refusals.summary()})" if self.refusals.total else ""
        if self.limiter.clamped:
            extra += f", {self.limiter.clamped} clamped"
        if self.gaps:
            extra += f", {self.gaps} gap reset(s)"
        self.get_logger().info(f"answered {self.answered} state(s), refused {self.refused}{extra}")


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
