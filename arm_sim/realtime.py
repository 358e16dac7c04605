"""The plant free-running against a clock, as a hardware arm does (no ROS here).

:class:`FreeRunningPlant` integrates an :class:`~arm_sim.plant.ArmPlant` at its own dt
(10 kHz) against a monotonic clock in nanoseconds, applies the latest command with a
zero-order hold, and samples the state as a sensor would. It is driven from outside:

- ``advance(now)`` integrates every step whose start time has passed. On a Python box
  without a real-time kernel the caller's timer fires late and irregularly; the plant
  then catches up in one batch of steps (about 6 us each), so the physics stays on its
  10 kHz grid and only *when* a sample or a command is handled moves with the host.
- ``command(effort, now)`` first integrates up to ``now`` with the previous command,
  then holds the new one, so a command takes effect at the step it arrived in.
- ``sample(now)`` integrates up to the sampling instant and returns the state there,
  quantised like an encoder; the sampling instant is ``now`` less a random jitter, and a
  sample may be dropped (``None``), as a lossy bus does.

Watchdog: when no command has come for ``watchdog_timeout_ns``, every step from
``last command + timeout`` on applies the safe action instead of the held command:
``zero`` torque, or ``brake``, a damping brake ``-brake_damping * q'`` (it takes the
motion out of the arm; it does not hold it against gravity). A fresh command lifts it.
The start counts as a zero command at ``start``. Trips and recoveries are queued as
events for the caller to report.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from arm_sim.plant import ArmPlant

Pair = tuple[float, float]
SAFE_ACTIONS = ("zero", "brake")


@dataclass(frozen=True)
class SensorModel:
    """How the arm's state is sampled and published."""

    period_ns: int  # nominal sampling period
    jitter_ns: int = 0  # sampling instant drawn uniformly from [tick - jitter, tick]
    drop_probability: float = 0.0  # a sample is lost with this probability
    position_resolution: float = 0.0  # [rad]; 0: no quantisation
    velocity_resolution: float = 0.0  # [rad/s]; 0: no quantisation
    seed: int = 0


@dataclass(frozen=True)
class Sample:
    """One sensor reading of the free-running arm, as the driver would publish it."""

    step: int  # plant step index of the sample
    position: Pair
    velocity: Pair
    effort: Pair  # torque applied over the previous step (after backlash)


@dataclass(frozen=True)
class WatchdogEvent:
    """The command watchdog tripped (safe action from here) or recovered (commands again)."""

    kind: str  # "trip" or "recover"
    step: int  # first step with the safe action (trip) or with the command again (recover)
    wall_ns: int  # clock time of that step
    silence_ns: int  # how long no command had come


class CommandLatency:
    """How old each applied command was when it arrived: its state's stamp to the step it came in.

    The plant is where a command's lateness matters (the arm holds the previous one until
    then), so the plant measures it, on its own step grid (resolution dt), for every
    command it applies; a command is late when it came more than one sample period after
    the state it answers.
    """

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.ages_ns: list[int] = []
        self.late = 0  # applied commands that came more than one sample period after their state

    def add(self, age_ns: int) -> None:
        """One applied command, ``age_ns`` after its state's stamp."""
        self.ages_ns.append(age_ns)
        if age_ns > self.period_ns:
            self.late += 1

    def summary(self) -> dict[str, float]:
        """Median, 99th and 99.9th percentile and max of the ages [ms] (nan without a command); it sorts
        every age, so it is for the end of a run."""
        ages = sorted(self.ages_ns)

        def q(p: float) -> float:  # nearest rank
            return ages[min(len(ages) - 1, max(0, math.ceil(p * len(ages)) - 1))] * 1e-6 if ages else math.nan

        return {"latency_median_ms": q(0.5), "latency_p99_ms": q(0.99), "latency_p999_ms": q(0.999),
                "latency_max_ms": ages[-1] * 1e-6 if ages else math.nan}


def _quantise(x: float, resolution: float) -> float:
    return round(x / resolution) * resolution if resolution > 0.0 else x


class FreeRunningPlant:
    """The arm advancing on the wall clock, whether or not commands come (the real-time mode)."""

    def __init__(
        self,
        plant: ArmPlant,
        sensor: SensorModel,
        watchdog_timeout_ns: int,
        safe_action: str = "zero",
        brake_damping: Sequence[float] = (5.0, 5.0),
        limit: Callable[[Pair], tuple[Sequence[float], bool]] | None = None,
        end_step: int | None = None,
    ) -> None:
        """``limit`` clamps the safe action too; integration stops at ``end_step`` (the run's end)."""
        if safe_action not in SAFE_ACTIONS:
            raise ValueError(f"safe_action must be one of {SAFE_ACTIONS}, got {safe_action!r}")
        if watchdog_timeout_ns <= 0:
            raise ValueError("watchdog_timeout_ns must be > 0")
        if not 0 <= sensor.jitter_ns < sensor.period_ns:
            raise ValueError("sensor jitter must be in [0, period)")
        self.plant = plant
        self.sensor = sensor
        self.dt_ns = plant.config.dt_ns
        self.watchdog_timeout_ns = watchdog_timeout_ns
        self.safe_action = safe_action
        self.brake_damping = (float(brake_damping[0]), float(brake_damping[1]))
        self.limit = limit
        self.end_step = end_step
        self._rng = random.Random(sensor.seed)
        self.start_ns: int | None = None
        self.held: Pair = (0.0, 0.0)
        self.last_command_ns = 0
        self.tripped = False
        self.trips = 0
        self.safe_steps = 0  # steps integrated with the safe action
        self.dropped = 0
        self.events: list[WatchdogEvent] = []

    # -- time -----------------------------------------------------------------------------

    def start(self, now_ns: int) -> None:
        """Step 0 is at ``now_ns`` (clock time); the start counts as the first command."""
        self.start_ns = now_ns
        self.last_command_ns = now_ns  # the start counts as a zero command

    def step_wall_ns(self, step: int) -> int:
        """Clock time at which plant step ``step`` is due."""
        assert self.start_ns is not None
        return self.start_ns + step * self.dt_ns

    def due_step(self, now_ns: int) -> int:
        """Index of the step whose interval contains ``now_ns``: steps before it are due."""
        assert self.start_ns is not None
        return max(0, (now_ns - self.start_ns) // self.dt_ns)

    # -- integration ------------------------------------------------------------------------

    def _safe(self) -> Pair:
        if self.safe_action == "zero":
            return (0.0, 0.0)
        _, _, v1, v2 = self.plant.state
        return (-self.brake_damping[0] * v1, -self.brake_damping[1] * v2)

    def advance(self, now_ns: int, max_step: int | None = None) -> int:
        """Integrate every step that started before ``now_ns`` (at most up to ``max_step``)."""
        target = self.due_step(now_ns)
        for cap in (max_step, self.end_step):
            if cap is not None:
                target = min(target, cap)
        plant = self.plant
        trip_ns = self.last_command_ns + self.watchdog_timeout_ns
        done = 0
        while plant.step_index < target:
            k = plant.step_index
            if not self.tripped and self.step_wall_ns(k) >= trip_ns:
                self.tripped = True
                self.trips += 1
                wall = self.step_wall_ns(k)
                self.events.append(WatchdogEvent("trip", k, wall, wall - self.last_command_ns))
            if self.tripped:
                u = self._safe()
                if self.limit is not None:
                    limited = self.limit(u)[0]
                    u = (limited[0], limited[1])
                self.safe_steps += 1
            else:
                u = self.held
            plant.step(u)  # SimulationDiverged propagates to the caller
            done += 1
        return done

    def command(self, effort: Pair, now_ns: int) -> None:
        """Hold ``effort`` (already validated and limited) from the step ``now_ns`` falls in."""
        self.advance(now_ns)
        if self.tripped:
            self.tripped = False
            k = self.plant.step_index
            self.events.append(WatchdogEvent("recover", k, self.step_wall_ns(k), now_ns - self.last_command_ns))
        self.held = effort
        self.last_command_ns = now_ns

    def silence_ns(self, now_ns: int) -> int:
        """How long no command has come, at clock time ``now_ns``."""
        return now_ns - self.last_command_ns

    # -- sensing ------------------------------------------------------------------------------

    def sample(self, now_ns: int) -> Sample | None:
        """The state at this tick's sampling instant, or None when the sample is dropped."""
        s = self.sensor
        instant = now_ns - (self._rng.randrange(s.jitter_ns + 1) if s.jitter_ns else 0)
        self.advance(instant)
        drop = s.drop_probability > 0.0 and self._rng.random() < s.drop_probability
        if drop:
            self.dropped += 1
            return None
        q1, q2, v1, v2 = self.plant.state
        pr, vr = s.position_resolution, s.velocity_resolution
        sample = Sample(
            self.plant.step_index,
            (_quantise(q1, pr), _quantise(q2, pr)),
            (_quantise(v1, vr), _quantise(v2, vr)),
            self.plant.applied,
        )
        if not all(math.isfinite(x) for x in (*sample.position, *sample.velocity)):
            raise ArithmeticError("non-finite sample")  # unreachable: ArmPlant.step refuses them
        return sample

    def take_events(self) -> list[WatchdogEvent]:
        """The watchdog events since the last call (each handed out once)."""
        events, self.events = self.events, []
        return events
