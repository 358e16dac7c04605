"""The controller node's lifecycle without ROS: which state commands, which follows, and when it ends.

:class:`ControllerLifecycle` is what ros2_control's controllers do in their transitions
(``controller_interface``: configure, activate, deactivate, cleanup, shutdown), on one
:class:`~arm_controller.nodes.control_loop.ControlLoop` and its messages
(:class:`~arm_controller.nodes.controller_messages.ControllerMessages`):

- ``configure`` builds the loop from the validated configs (ConfigError for a bad pair);
- ``activate`` resets the law's history, integrals and weights, and commands from then
  on; after a hot standby (the law followed another one's run) it takes over instead,
  bumplessly (:meth:`ControlLoop.take_over`): at once on a free-running plant, or, on a
  lockstep plant, once the run waits for it (no state or command for
  :data:`TAKE_OVER_QUIET`), answering the state the previous law left unanswered;
- ``deactivate`` stops the commands (the plant's watchdog takes over, as on a lost
  controller); with ``standby hot`` the law follows the run on the states and the
  commands another controller sends;
- ``cleanup`` (and an error in a transition) drops the loop;
- a law that fails (:class:`~arm_controller.nodes.control_loop.LawFailed`) ends it: nothing
  more is sent, the traceback (if any) and the line ``controller: law failed: ...`` go to
  stderr, and the exit status is 7 (:data:`arm_controller.wire.EXIT_LAW_FAILED`).

Each message handler takes the raw CDR bytes and returns what to publish
(:class:`Outgoing`); the node (:mod:`arm_controller.nodes.controller_node`) only moves
bytes between the topics and these methods (the command first, then
:meth:`ControllerLifecycle.controller_state`), and runs the take-over poll on a timer.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import NamedTuple

from arm_controller import wire
from arm_controller.controllers.config import ControllerConfig
from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.joint_trajectory import TrajectoryError, parse_trajectory
from arm_controller.nodes.control_loop import RESEND, ControlLoop, LawFailed, Log, Step
from arm_controller.nodes.controller_messages import ControllerMessages
from arm_controller.wire import diagnostics
from arm_controller.wire.cdr import CdrError

__all__ = ["TAKE_OVER_QUIET", "ControllerLifecycle", "Outgoing"]

# Lockstep take-over after a hot standby: the run waits for the new law once nothing came for this long [wall s].
TAKE_OVER_QUIET = 0.01


class Outgoing(NamedTuple):
    """What one answered state publishes: the command, then its ``/controller_state``.

    The state message is built after the command is sent (:meth:`ControllerLifecycle.controller_state`),
    off the lockstep's critical path; the law does not step in between (one step per state)."""

    command: bytes
    step: Step | None  # the step answered; None for a command sent again (a re-sent state)


class ControllerLifecycle:
    """One law's lifecycle: unconfigured (``loop`` None), inactive, active, taking over, done.

    ``warn`` and ``info`` take one log line each; ``clock`` is the wall clock of the
    lockstep take-over (monotonic seconds).
    """

    def __init__(self, controller_type: str, term_names: Sequence[str], warn: Log, info: Log,
                 clock: Callable[[], float] = time.monotonic, report: Callable[[bytes], None] | None = None,
                 status_name: str = diagnostics.CONTROLLER) -> None:
        self.controller_type = controller_type
        self.report = report  # publishes a /diagnostics DiagnosticArray (the law's failure)
        self.status_name = status_name
        self.term_names = tuple(term_names)
        self.warn = warn
        self.info = info
        self.clock = clock
        self.loop: ControlLoop | None = None
        self.messages: ControllerMessages | None = None
        self.active = False
        self.taking_over = False  # activated after a hot standby, following on until the run waits
        self.done = False  # the law failed or the node shut down: nothing more is sent
        self.exit_code = 0
        self._heard = 0.0  # when the last state or command of the run followed came
        self._last_command = b""

    # -- transitions ----------------------------------------------------------------------------

    def configure(self, config: ControllerConfig, node_config: ControllerNodeConfig) -> None:
        """Build the loop and the codecs (ConfigError when the configs do not fit together)."""
        loop = ControlLoop(config, node_config, self.warn, self.info)
        self.messages = ControllerMessages(self.controller_type, config.joint_names, self.term_names, node_config)
        self.loop = loop
        ncfg = node_config
        self.info(
            f"controller '{self.controller_type}' configured on "
            + ("the trajectories on joint_trajectory" if ncfg.reference == "topic"
               else f"trajectory '{config.trajectory}'")
            + (f" ({ncfg.qos_profile} QoS, commands as {ncfg.command_interface})"
               if ncfg.qos_profile == "realtime" or self.messages.arrays else "")
        )

    def activate(self) -> list[Outgoing]:
        """Command from now on; what to publish at once (a hot take-over's waiting state).

        Afterwards ``taking_over`` says whether the node must call :meth:`poll_take_over`
        until it returns the take-over's commands."""
        loop = self._configured()
        self._last_command = b""
        self.active = True
        if loop.shadowing and loop.node_config.qos_profile == "lockstep":
            # It may still be behind the run: it follows on until the run waits for it.
            self.taking_over = True
            self._heard = self.clock()
            self.info(f"controller '{self.controller_type}' active: takes over bumplessly once the run waits")
            return []
        if loop.shadowing:
            out = self._answer_waiting()
            self.info(f"controller '{self.controller_type}' active: takes over bumplessly")
            return out
        loop.reset()
        self.info(f"controller '{self.controller_type}' ready: active, commanding")
        return []

    def poll_take_over(self) -> list[Outgoing] | None:
        """Lockstep take-over: None while the run still moves, then what to publish (once)."""
        if not self.taking_over or self.clock() - self._heard < TAKE_OVER_QUIET:
            return None
        self.taking_over = False
        return self._answer_waiting()

    def deactivate(self) -> None:
        """Stop commanding; a hot standby follows the run from here."""
        self.active = False
        self.taking_over = False
        loop = self.loop
        if loop is not None:
            loop.standby()
        hot = loop is not None and loop.node_config.standby == "hot"
        self.info(f"controller '{self.controller_type}' inactive: no commands"
                  + (" (hot standby: following the run)" if hot else ""))

    def drop(self) -> None:
        """Back to unconfigured (cleanup, or an error in a transition): the loop's summary, then no loop."""
        self.active = False
        if self.loop is not None:
            self.info(self.loop.summary())
        self.loop = None
        self.messages = None

    def shutdown(self) -> None:
        """Stop commanding for good."""
        self.active = False
        self.done = True

    def summary(self) -> str | None:
        """What the loop answered, refused, clamped and did not send (None when unconfigured)."""
        return self.loop.summary() if self.loop is not None else None

    # -- messages ---------------------------------------------------------------------------------

    def on_state(self, data: bytes) -> Outgoing | None:
        """A ``joint_states`` message: the answer to publish, or None (refused, inactive, followed only)."""
        loop = self.loop
        if loop is None or self.done:  # done: the law failed, the node is ending
            return None
        messages = self.messages
        assert messages is not None
        if not self.active or self.taking_over:
            if loop.node_config.standby == "hot":
                try:
                    msg = messages.decode(data)
                except CdrError:
                    return None
                self._heard = self.clock()
                try:
                    loop.shadow_state(msg["stamp"], msg["name"], msg["position"])
                except LawFailed as exc:
                    self._fail(exc)
            return None
        try:
            msg = messages.decode(data)
        except CdrError as exc:
            loop.refuse("undecodable", f"undecodable JointState: {exc}")
            return None
        try:
            step = loop.answer(msg["stamp"], msg["name"], msg["position"])
        except LawFailed as exc:
            self._fail(exc)
            return None
        if step is None:
            return None  # refused, or not sent (the loop then answers no re-send of it either)
        if step is RESEND:
            return Outgoing(self._last_command, None)  # a re-sent state: answer it again (no new state)
        assert isinstance(step, Step)
        return self._outgoing(step)

    def on_command(self, data: bytes) -> None:
        """standby hot: a ``robot_joint_commands`` message another controller sent (ignored while this one commands)."""
        loop = self.loop
        if (self.active and not self.taking_over) or loop is None or loop.node_config.standby != "hot":
            return
        assert self.messages is not None
        try:
            msg = self.messages.decode(data)
        except CdrError:
            return  # the plant refuses and counts it
        self._heard = self.clock()
        try:
            loop.shadow_command(msg["stamp"], msg["effort"])
        except LawFailed as exc:
            self._fail(exc)

    def on_trajectory(self, joint_names: Sequence[str], start_ns: int, times_ns: Sequence[int],
                      positions: Sequence[Sequence[float]], velocities: Sequence[Sequence[float]],
                      accelerations: Sequence[Sequence[float]]) -> None:
        """A planner's JointTrajectory (its fields): followed, or refused with one log line and counted."""
        loop = self.loop
        if loop is None:
            return
        try:
            trajectory = parse_trajectory(loop.config.joint_names, joint_names, start_ns, times_ns,
                                          positions, velocities, accelerations)
        except TrajectoryError as exc:
            loop.refuse_trajectory(exc.reason, str(exc))
            return
        loop.follow(trajectory)

    # -- inside -----------------------------------------------------------------------------------

    def _configured(self) -> ControlLoop:
        if self.loop is None:
            raise RuntimeError("ControllerLifecycle: not configured")
        return self.loop

    def _outgoing(self, step: Step) -> Outgoing:
        messages, loop = self.messages, self.loop
        assert messages is not None and loop is not None
        command = messages.command(step)
        self._last_command = command
        return Outgoing(command, step)

    def controller_state(self, out: Outgoing) -> bytes | None:
        """The ``/controller_state`` of an answer, once its command is sent (None for a re-sent command):
        reference, errors, effort as sent, the law's terms and its weights as this step left them."""
        if out.step is None or self.messages is None or self.loop is None:
            return None
        return self.messages.controller_state(out.step, self.loop.law)

    def _answer_waiting(self) -> list[Outgoing]:
        """The take-over: the offset of the first command, and the answer to the state left unanswered."""
        loop = self._configured()
        out: list[Outgoing] = []
        try:
            for stamp, q in loop.take_over():
                step = loop.answer(stamp, loop.config.joint_names, q)
                if isinstance(step, Step):
                    out.append(self._outgoing(step))
        except LawFailed as exc:
            self._fail(exc)
        return out

    def _fail(self, exc: LawFailed) -> None:
        """End: nothing more is sent, the last line says why (read by the graph engine)."""
        if exc.__cause__ is not None:
            traceback.print_exception(exc.__cause__)
        self._last_command = b""
        self.active = False
        self.done = True
        self.exit_code = wire.EXIT_LAW_FAILED
        if self.report is not None:  # the recorder closes the bag as failed (arm_controller.wire.diagnostics)
            values = diagnostics.abort_values({"controller_type": self.controller_type}, diagnostics.FAILED,
                                              exc.stamp_ns * 1e-9)
            self.report(diagnostics.encode(exc.stamp_ns, diagnostics.plant_status(
                diagnostics.ERROR, f"law failed: {exc}", values, self.status_name)))
        print(f"{wire.LAW_FAILED}{exc}", file=sys.stderr, flush=True)
