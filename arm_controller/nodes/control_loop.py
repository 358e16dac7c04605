"""What the controller node does between a decoded state and the command it sends (no ROS).

:class:`ControlLoop` holds one law and what surrounds it on a robot: the order of the
stamps (a re-sent state is answered again, an older one refused), the joints matched by
name, the input checks, the gap detector (a gap longer than ``max_sample_gap`` resets the
differentiator and the TDE history), the reference (built-in, or a planner's
trajectories, :mod:`arm_controller.joint_trajectory`), the effort limiter, the counters,
and the reconfiguration of each part at run time. The node
(:mod:`arm_controller.nodes.controller_node`) only turns parameters into the configs,
messages into :meth:`ControlLoop.answer`'s arguments and its :class:`Step` into
messages.

:class:`~arm_controller.controllers.node_config.ControllerNodeConfig` (ROS-free) is the
node's own parameters, the law's are its config class.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import NamedTuple

from arm_controller import wire
from arm_controller.controllers import Controller, registry
from arm_controller.controllers.base import ControlOutput, law_failure, law_raised, output_problem
from arm_controller.controllers.config import ControllerConfig
from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.joint_trajectory import PlannedTrajectory, TrajectoryFollower
from arm_controller.safety import EffortLimiter, RateLimitedLog, Refusals, joint_order
from arm_controller.trajectories import Reference, ReferenceSample, make_reference
from arm_sim.params import ConfigError

Log = Callable[[str], object]


# Fixed once the node runs (the codecs, publishers and QoS are built from them).
LAW_READ_ONLY = frozenset({"controller_type", "joint_names"})
NODE_READ_ONLY = frozenset({"command_interface", "command_joints", "qos_profile", "reference_time", "reference",
                            "autostart", "standby"})
REFERENCE_FIELDS = frozenset({"trajectory"})  # a change of these replaces the reference, not the law


class Step(NamedTuple):
    """One answered state: what the node publishes."""

    stamp: int
    step: int  # how many states were answered before this one
    position: tuple[float, ...]
    reference: ReferenceSample
    output: ControlOutput
    effort: tuple[float, ...]  # as sent (after the effort limit)


class LawFailed(Exception):
    """The law raised (the exception is the cause) or returned what ``output_problem`` refuses:
    nothing is sent, the node ends (exit 7, arm_controller.wire.EXIT_LAW_FAILED)."""

    def __init__(self, message: str, stamp_ns: int = 0) -> None:
        super().__init__(message)
        self.stamp_ns = stamp_ns  # the state the law failed on


RESEND = "resend"  # ControlLoop.answer: the state was answered already; send the same command again


class ControlLoop:
    """One law answering states, with the checks, reference, limits and counters around it.

    ``warn`` and ``info`` take one log line each; repeated warnings of one kind are
    rate-limited (one a second, with the count held back).
    """

    def __init__(self, config: ControllerConfig, node_config: ControllerNodeConfig, warn: Log, info: Log) -> None:
        node_config.check_joints(config.joint_names)
        if node_config.standby == "hot" and node_config.command_interface != "joint_state":
            raise ConfigError("standby", "hot needs command_interface joint_state (the stamped commands it follows)")
        self.warn = warn
        self.info = info
        self._log = RateLimitedLog(warn, 1.0)
        self.node_config = node_config
        self.refusals = Refusals()
        self.trajectory_refusals = Refusals()
        self.answered = 0
        self.followed = 0  # trajectories taken (reference: topic)
        self.gaps = 0  # estimator resets after a gap in the stamps
        self.limiter = EffortLimiter(node_config.effort_limit)
        self.n = len(config.joint_names)
        self.planned: TrajectoryFollower | None = None
        self._build(config)
        self.reset()

    def _build(self, config: ControllerConfig) -> None:
        ncfg = self.node_config
        self.config = config
        self.law: Controller = registry.make_controller(config)
        self._term_count = len(config.joint_names) * len(self.law.term_names)
        self.reference: Reference = make_reference(config.trajectory, len(config.joint_names))
        self._gap_ns = round(ncfg.max_sample_gap * 1e9)
        if ncfg.tde_delay_time and not self.law.use_delay_time(ncfg.tde_delay_time, ncfg.max_sample_gap):
            self.warn(f"tde_delay_time is ignored: '{config.controller_type}' has no TDE")
        # The law's compiled code loaded now (~0.3 s), not at the first sample; the reference's too
        # (a pure function of t): on a cold cache it compiled at the first sample, and in realtime
        # mode 0.3-0.7 s of states went unanswered (bench/realtime.py after `make setup`).
        preload = getattr(self.law, "preload", None)
        for what, load in (("law", preload), ("reference", lambda: self.reference.sample(0.0))):
            if load is None:
                continue
            try:
                load()
            except Exception as exc:  # third-party code: its first step says what is wrong, as a law failure
                self.warn(f"the {what}'s compiled code could not be loaded ahead ({type(exc).__name__}: {exc}); "
                          "it loads at the first sample")

    def reset(self) -> None:
        """Start afresh (lifecycle activate): the law's history, integrals and weights, the stamps, the
        reference's origin and the planner's trajectories; the counters go on."""
        self.law.reset()
        self.last_stamp: int | None = None
        self._origin: int | None = None
        self._index: list[int] | None = None
        self._in_order = False  # whether _index is 0, 1, ..., n-1
        self._sent = False  # whether the last state answered got a command
        if self.node_config.reference == "topic":
            self.planned = TrajectoryFollower(self.n)
        self.standby()
        self._bump: tuple[int, tuple[float, ...]] | None = None  # (from stamp, offset) after a hot take-over

    # -- hot standby: following another law's run -----------------------------------------------

    def standby(self) -> None:
        """Enter standby (lifecycle deactivate): the states and commands to follow start from here."""
        self._shadow_states: deque[tuple[int, tuple[float, ...]]] = deque()  # states not yet paired
        self._shadow_commands: dict[int, tuple[float, ...]] = {}  # the sent commands, by stamp
        self._shadowed: tuple[int, tuple[float, ...], tuple[float, ...]] | None = None  # (stamp, own, sent)
        self._newest_command: int | None = None

    def shadow_state(self, stamp: int, names: Sequence[str], position: Sequence[float]) -> None:
        """standby hot: a state another law answers; stepped once its command is known."""
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        q = self._measure(names, position)
        if q is not None and (not self._shadow_states or stamp > self._shadow_states[-1][0]):
            self._shadow_states.append((stamp, q))
            self._pair()

    def shadow_command(self, stamp: int, effort: Sequence[float]) -> None:
        """standby hot: the command another law sent for the state at ``stamp``."""
        if len(effort) == self.n and (self.last_stamp is None or stamp > self.last_stamp):
            self._shadow_commands[stamp] = tuple(effort)
            if self._newest_command is None or stamp > self._newest_command:
                self._newest_command = stamp
            self._pair()

    def _pair(self) -> None:
        """Step the law on every state whose command came, in order, as if its own command were sent:
        its TDE is told the torque that was (the effort_limited hook), its NN adapts to the real error.

        A state whose command will not come (a newer command came first: lost) is skipped; a
        command for a state this loop never saw is dropped."""
        states, commands = self._shadow_states, self._shadow_commands
        while states:
            stamp, q = states[0]
            sent = commands.pop(stamp, None)
            if sent is None:
                if self._newest_command is None or self._newest_command < stamp:
                    break  # its command may still come
                states.popleft()  # lost
                continue
            states.popleft()
            out = self._step(stamp, q)[1]
            own = out.effort
            if all(math.isfinite(u) for u in own):
                self.law.effort_limited(own, sent, q, out.velocity)  # type: ignore[arg-type]
                self._shadowed = (stamp, own, sent)
        # A command older than the oldest waiting state (or than the last state stepped) has no
        # state to come: states arrive in stamp order. A newer one may be ahead of its state.
        oldest = states[0][0] if states else (self.last_stamp if self.last_stamp is not None else -1) + 1
        if commands and min(commands) < oldest:
            for old in [t for t in commands if t < oldest]:
                del commands[old]
        while len(states) > 10_000:  # a standby far behind: keep the newest
            states.popleft()

    def take_over(self) -> list[tuple[int, tuple[float, ...]]]:
        """Activation after hot standby: the offset that makes the first command continuous with the last
        one sent; the state still unanswered, if any (the newest, newer than every command seen: the node
        answers it now; older ones unpaired are left out, their commands were sent)."""
        self._bump = None
        if self._shadowed is not None:
            stamp, own, sent = self._shadowed
            self._bump = (stamp, tuple([a - b for a, b in zip(sent, own, strict=True)]))
        self._tau_ns = self.node_config.bumpless_time * 1e9
        newest = self._newest_command
        waiting = [s for s in list(self._shadow_states)[-1:] if newest is None or s[0] > newest]
        self.standby()
        return waiting

    @property
    def shadowing(self) -> bool:
        """Whether the law has followed another one's run (hot standby), so activation must not reset it."""
        return self._shadowed is not None

    # -- the hot path ---------------------------------------------------------------------

    def refuse(self, reason: str, message: str) -> None:
        """Count a refused state (a key of safety.REASONS) and log it (rate-limited)."""
        n = self.refusals.add(reason)
        self._log(reason, f"refused state #{n} ({reason}): {message}")

    def answer(self, stamp: int, names: Sequence[str], position: Sequence[float]) -> Step | str | None:
        """The command for the state measured at ``stamp``: a :class:`Step`, :data:`RESEND` for a
        state answered already, or None (refused). :class:`LawFailed` when the law raised or returned
        what ``output_problem`` refuses."""
        last = self.last_stamp
        if last is not None and stamp <= last:
            if stamp == last:
                return RESEND if self._sent else None  # a re-sent state: answer it again
            self.refuse("out_of_order", f"stamp {stamp} ns is older than the last one ({last} ns)")
            return None
        q = self._measure(names, position)
        if q is None:
            return None
        ref, out = self._step(stamp, q)
        effort: tuple[float, ...] = out.effort
        if self._bump is not None:
            own, effort = effort, self._bumpless(stamp, effort)
            self.law.effort_limited(own, effort, q, out.velocity)  # type: ignore[arg-type]  # the TDE: what is sent
        if self.limiter.active:
            effort = self._clamp(effort, q, out.velocity)
        self._sent = True
        index = self.answered
        self.answered += 1
        return Step(stamp, index, q, ref, out, tuple(effort))

    def _measure(self, names: Sequence[str], position: Sequence[float]) -> tuple[float, ...] | None:
        """The positions in the law's joint order, or None (refused and counted)."""
        if self._index is None:
            joints = self.config.joint_names
            self._index = joint_order(names, joints, exact=False) if names else list(range(self.n))
            if self._index is None:
                self.refuse("unknown_joint", f"joint names {list(names)} do not contain {list(joints)}")
                return None
            self._in_order = self._index == list(range(self.n))
        if len(position) < self.n:
            self.refuse("wrong_length", f"{len(position)} positions for {self.n} joints")
            return None
        # The common case, the law's joints in its order, needs no copy (a tuple stays itself).
        in_order = self._in_order and len(position) == self.n
        q = tuple(position) if in_order else tuple([position[i] for i in self._index])
        if not all(map(math.isfinite, q)):
            self.refuse("non_finite", f"non-finite position {list(q)}")
            return None
        return q

    def _bumpless(self, stamp: int, effort: tuple[float, ...]) -> tuple[float, ...]:
        """The law's command plus the take-over offset, decaying as exp(-(t - t_switch) / bumpless_time)."""
        assert self._bump is not None
        since, offset = self._bump
        x = (stamp - since) / self._tau_ns
        if x > 30.0:  # below 1e-13 of the offset: gone
            self._bump = None
            return effort
        w = math.exp(-x)
        return tuple([u + w * d for u, d in zip(effort, offset, strict=True)])

    def _step(self, stamp: int, q: tuple[float, ...]) -> tuple[ReferenceSample, ControlOutput]:
        """The reference and the law's output at ``stamp`` (after a gap, the estimators start over)."""
        last = self.last_stamp
        if last is not None and self._gap_ns and stamp - last > self._gap_ns:
            self.gaps += 1
            self._log("gap", f"{(stamp - last) * 1e-6:.1f} ms since the previous state (max_sample_gap "
                             f"{self.node_config.max_sample_gap:g} s): differentiator and TDE history reset "
                             f"({self.gaps} so far)")
            self.law.sample_gap()  # forget the sample history; what the law learnt stays
        if self.planned is not None:
            ref = self.planned.sample(stamp, q)  # the planner's: in the stamps' own time
        else:
            if self._origin is None:
                self._origin = stamp if self.node_config.reference_time == "first_sample" else 0
            ref = self.reference.sample((stamp - self._origin) * 1e-9)
        try:
            out = self.law.step(stamp, q, ref)  # type: ignore[arg-type]
        except Exception as exc:  # third-party code: the node logs the traceback and ends in one line
            raise LawFailed(f"{law_raised(self.config.controller_type, stamp, exc)} {wire.TRACEBACK_HERE}",
                            stamp) from exc
        problem = output_problem(out, self._term_count, len(self.config.joint_names))
        if problem is not None:
            raise LawFailed(law_failure(self.config.controller_type, stamp, problem), stamp)
        self.last_stamp = stamp
        return ref, out

    def _clamp(self, effort: tuple[float, ...], q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, ...]:
        limited, clamped = self.limiter(effort)
        if not clamped:
            return effort
        self._log("clamped", f"command {list(effort)} clamped to {list(limited)} by effort_limit "
                             f"{list(self.node_config.effort_limit)} ({self.limiter.clamped} so far)")
        self.law.effort_limited(effort, limited, q, v)  # type: ignore[arg-type]  # the TDE pairs it with what was sent
        return limited

    # -- a planner's trajectories -----------------------------------------------------------

    def refuse_trajectory(self, reason: str, message: str) -> None:
        """Count a refused JointTrajectory and log it (one line each: they are rare)."""
        n = self.trajectory_refusals.add(reason)
        self.warn(f"refused trajectory #{n} ({reason}): {message}")

    def follow(self, trajectory: PlannedTrajectory) -> None:
        """Take a checked trajectory (reference: topic)."""
        if self.planned is None:
            raise RuntimeError("ControlLoop.follow: the reference is not 'topic'")
        self.planned.receive(trajectory)
        self.followed += 1
        self.info(f"trajectory #{self.followed} accepted: {len(trajectory.points)} point(s) over "
                  f"{trajectory.times_ns[-1] * 1e-9:g} s")

    # -- reconfiguration at run time ------------------------------------------------------------

    def reconfigure(self, config: ControllerConfig, changed: frozenset[str]) -> None:
        """Apply an accepted change of the law's parameters to the part it concerns.

        A new ``trajectory`` replaces the reference. Other fields go to the law's
        ``reconfigure`` hook, which takes new gains, model or surface in place (integral,
        NN weights and TDE history stay); a law that cannot (a change of structure, such
        as the TDE delay or the NN's centres) is rebuilt from the new config, its state
        starting afresh, and the log says so. The loop's own history (last stamp,
        reference origin, counters) stays.
        """
        names = ", ".join(sorted(changed))
        law_fields = changed - REFERENCE_FIELDS
        if law_fields and not self.law.reconfigure(config, law_fields):
            self._build(config)
            self.warn(f"{names} changed: the law is rebuilt with the new configuration (its "
                      "integral, NN weights and TDE history start afresh)")
            return
        self.config = config
        if changed & REFERENCE_FIELDS:
            self.reference = make_reference(config.trajectory, len(config.joint_names))
        what = f"reference '{config.trajectory}'; " if changed & REFERENCE_FIELDS else ""
        self.info(f"{names} changed: {what}the law keeps its state")

    def reconfigure_node(self, node_config: ControllerNodeConfig, changed: frozenset[str]) -> None:
        """Apply an accepted change of the node's own parameters to the part it concerns.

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
                self.warn(f"{names} changed: the TDE delay is set anew (its history starts "
                          "afresh; the rest of the law's state stays)")
                return
            if delay:
                self.warn(f"tde_delay_time is ignored: '{self.config.controller_type}' has no TDE")
        self.info(f"{names} changed; the law keeps its state")

    # -- the report -----------------------------------------------------------------------------

    def summary(self) -> str:
        """What the loop answered, refused, clamped and did not send, in one line."""
        extra = f" ({self.refusals.summary()})" if self.refusals.total else ""
        if self.limiter.clamped:
            extra += f", {self.limiter.clamped} clamped"
        if self.gaps:
            extra += f", {self.gaps} gap reset(s)"
        if self.node_config.reference == "topic":
            extra += f"; {self.followed} trajectory(ies) followed, {self.trajectory_refusals.total} refused"
            if self.trajectory_refusals.total:
                extra += f" ({self.trajectory_refusals.summary()})"
        return f"answered {self.answered} state(s), refused {self.refusals.total}{extra}"
