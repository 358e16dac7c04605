"""The plant node's own parameters (the physics is :class:`arm_sim.plant.PlantConfig`), per mode.

ROS-free. :class:`PlantNodeConfig` holds what both nodes take (the command guard, the
start-up, the exclusive-graph check); :class:`LockstepConfig` and :class:`RealtimeConfig`
what only one of them takes. Each node declares its mode's fields and refuses the other
mode's with a one-line error (:func:`other_mode_message`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from arm_sim.params import ConfigError, check_joint_lengths, param, schema
from arm_sim.realtime import SAFE_ACTIONS

__all__ = ["LOCKSTEP", "MODES", "MODE_CONFIGS", "REALTIME", "LockstepConfig", "PlantNodeConfig", "RealtimeConfig",
           "other_mode_message"]

LOCKSTEP = "lockstep"
REALTIME = "realtime"
MODES = (LOCKSTEP, REALTIME)
BRAKE_DAMPING = 5.0  # N m s/rad: the brake's default damping on every joint
_C = TypeVar("_C", "PlantNodeConfig", "RealtimeConfig")  # the node configs with per-joint fields


@dataclass(frozen=True)
class PlantNodeConfig:
    """What both plant nodes take: joints, the command guard, start-up and the exclusive-graph check."""

    mode: str = field(
        default=LOCKSTEP,
        metadata=param("lockstep: advance one step per command (sim time); realtime: free-running at dt "
                       "against the wall clock, publishing at publish_rate", choices=MODES),
    )
    joint_names: tuple[str, ...] = field(
        default=("joint1", "joint2"),
        metadata=param("Joint names: the arm's (its URDF's joints, base to tip); given, they must be those",
                       per_joint=True),
    )
    expected_subscribers: int = field(
        default=1, metadata=param("Start once /joint_states has this many subscribers", minimum=0)
    )
    startup_timeout: float = field(
        default=60.0, metadata=param("Give up starting after [wall s]", minimum=0.0, minimum_open=True)
    )
    progress_period: float = field(default=1.0, metadata=param("Log progress every [sim s] (0: never)", minimum=0.0))
    graph_nodes: str = field(
        default="",
        metadata=param("Comma list of the nodes of an exclusive graph, each a name in this node's namespace or a "
                       "fully qualified /ns/name: any other node on the domain, or a second publisher of "
                       "commands, aborts the run (exit 5) naming it and the domain ('': no check)"),
    )
    effort_limit: tuple[float, ...] = field(
        default=(0.0, 0.0),
        metadata=param("Largest |torque| per joint [N m]; a command beyond it is clamped and counted "
                       "(0: no limit, the simulation default for every joint)", minimum=0.0, per_joint=True),
    )

    def for_arm(self, joint_names: Sequence[str], given: Collection[str]) -> PlantNodeConfig:
        """The config on the arm's joints ``joint_names``: those names, and ``effort_limit`` one 0 (no
        limit) per joint unless it was ``given``; ConfigError when a given one has not one value per joint."""
        names = tuple(joint_names)
        return _sized(dataclasses.replace(self, joint_names=names), {"effort_limit": (0.0,) * len(names)}, given,
                      len(names))


@dataclass(frozen=True)
class LockstepConfig:
    """The lockstep plant's own parameters: /clock, the command timeout, re-sending, flow control."""

    clock_period_steps: int = field(default=10, metadata=param("Publish /clock every N steps (0: never)", minimum=0))
    command_timeout: float = field(
        default=5.0,
        metadata=param("Longest wait for the command of a step [wall s]", minimum=0.0, minimum_open=True),
    )
    timeout_policy: str = field(
        default="abort", metadata=param("When a command does not come, abort the run or wait",
                                        choices=("abort", "wait"))
    )
    resend_period: float = field(
        default=0.5,
        metadata=param("Re-send the first state until answered, every [wall s]", minimum=0.0, minimum_open=True),
    )
    max_lead_steps: int = field(
        default=0,
        metadata=param("Flow control: stay at most N steps ahead of /recorder_progress (0: off); "
                       "keep it below the history depth (1000)", minimum=0, maximum=999),
    )


@dataclass(frozen=True)
class RealtimeConfig:
    """The real-time plant's own parameters: publishing, the sensor model, the watchdog, staleness."""

    joints: tuple[str, ...] = field(
        default=("joint1", "joint2"),
        metadata=param("Order of the efforts in a Float64MultiArray on /effort_controller/commands "
                       "(forward_command_controller's 'joints'); a permutation of joint_names (default: "
                       "joint_names' order)", per_joint=True),
    )
    publish_rate: float = field(
        default=1000.0, metadata=param("/joint_states rate [Hz] on the wall clock", minimum=0.0,
                                       minimum_open=True, maximum=10000.0)
    )
    publish_jitter: float = field(
        default=0.0, metadata=param("Each sample is taken up to this long before its tick, uniformly "
                                    "[s]; below 1 / publish_rate", minimum=0.0)
    )
    drop_probability: float = field(
        default=0.0, metadata=param("Probability that a sample is dropped (not published)",
                                    minimum=0.0, maximum=1.0, maximum_open=True)
    )
    position_resolution: float = field(
        default=0.0, metadata=param("Position quantisation step [rad] (0: none)", minimum=0.0)
    )
    velocity_resolution: float = field(
        default=0.0, metadata=param("Velocity quantisation step [rad/s] (0: none)", minimum=0.0)
    )
    stamp_clock: str = field(
        default="sim",
        metadata=param("Stamps in time since the start (sim) or system time, as a driver stamps (system)",
                       choices=("sim", "system")),
    )
    state_reliability: str = field(
        default="best_effort",
        metadata=param("/joint_states QoS reliability (best_effort as drivers; reliable to be recorded "
                       "by a reliable subscriber)", choices=("best_effort", "reliable")),
    )
    watchdog_timeout: float = field(
        default=0.05, metadata=param("Apply safe_action when no good command came for [wall s]",
                                     minimum=0.0, minimum_open=True)
    )
    safe_action: str = field(
        default="zero", metadata=param("What the watchdog applies: zero torque, or brake "
                                       "(-brake_damping * q', limited by effort_limit)", choices=SAFE_ACTIONS)
    )
    brake_damping: tuple[float, ...] = field(
        default=(BRAKE_DAMPING, BRAKE_DAMPING),
        metadata=param("Damping of the brake per joint [N m s/rad] (default 5 for every joint)", minimum=0.0,
                       per_joint=True),
    )
    command_max_age: float = field(
        default=0.02, metadata=param("Refuse a JointState command answering a state older than [s] "
                                     "(stale); at least 1 / publish_rate", minimum=0.0, minimum_open=True)
    )
    diagnostics_period: float = field(
        default=1.0, metadata=param("Publish a status on /diagnostics every [wall s] (0: only on "
                                    "events; the lockstep plant publishes only faults)", minimum=0.0)
    )

    def validate(self) -> None:
        """Relations between fields: jitter and command age against the publish period."""
        period = 1.0 / self.publish_rate
        if self.publish_jitter >= period:
            raise ConfigError("publish_jitter",
                              f"got {self.publish_jitter!r}; expected < 1 / publish_rate = {period:g} s")
        if self.command_max_age < period:
            raise ConfigError("command_max_age",
                              f"got {self.command_max_age!r}; expected >= 1 / publish_rate = {period:g} s")

    def for_arm(self, joint_names: Sequence[str], given: Collection[str]) -> RealtimeConfig:
        """The config on the arm's joints ``joint_names``: ``joints`` in that order and ``brake_damping``
        5 per joint unless ``given``; ConfigError when a given one does not fit the joints."""
        names = tuple(joint_names)
        sized = _sized(self, {"joints": names, "brake_damping": (BRAKE_DAMPING,) * len(names)}, given, len(names))
        if sorted(sized.joints) != sorted(names):
            raise ConfigError("joints", f"got {list(sized.joints)}; expected a permutation of {list(names)}")
        return sized


def _sized(config: _C, defaults: Mapping[str, Any], given: Collection[str], joints: int) -> _C:
    """``config`` with the per-joint ``defaults`` for the fields not ``given``, then every per-joint field
    checked to hold ``joints`` values (the arm's: arm_sim.params.check_joint_lengths)."""
    sized = dataclasses.replace(config, **{k: v for k, v in defaults.items() if k not in given})
    check_joint_lengths(sized, joints)
    return sized


MODE_CONFIGS: dict[str, type[LockstepConfig] | type[RealtimeConfig]] = {
    LOCKSTEP: LockstepConfig, REALTIME: RealtimeConfig,
}


def other_mode_message(mode: str, names: Iterable[str]) -> tuple[str, str] | None:
    """(name, message) for the first of ``names`` that only the other mode's plant takes, else None."""
    given = set(names)
    for other, cls in MODE_CONFIGS.items():
        if other == mode:
            continue
        foreign = sorted(p.name for p in schema(cls) if p.name in given)
        if foreign:
            return foreign[0], (f"a parameter of the {other} plant only; this plant runs mode '{mode}' "
                                f"(set mode:={other} to use it)")
    return None
