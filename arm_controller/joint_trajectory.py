"""A reference from a planner: trajectory_msgs/JointTrajectory as plain data, checked and followed (no ROS).

The controller node with ``reference: topic`` turns each message on ``joint_trajectory``
into :func:`parse_trajectory`'s arguments and hands the result to
:class:`TrajectoryFollower`, which the node samples at each state's stamp. What it does
is what ros2_control's joint_trajectory_controller does with the same message:

- joints are matched by name: the message's ``joint_names`` must be the controller's
  joints in any order; the points are reordered to the controller's order;
- start time: the header stamp, or, for a stamp of 0, the first sample after receipt;
- between points: the splines of :mod:`arm_controller.interpolation` (linear, cubic with
  velocities, quintic with accelerations);
- before the first point: a spline from the reference in force when the message takes
  over to the first point;
- a new message replaces the rest of the current one from its start time (the current
  one is followed until then);
- before any message the reference holds the first measured position at rest; after the
  last point it holds the last position at rest (joint_trajectory_controller keeps the
  last point's velocities; a reference at one position with a velocity is not one a
  tracking law can follow, so this follower ends at rest).

A malformed message (unknown or missing joint, a wrong number of values, NaN or
infinity, times not strictly increasing, no points) raises :class:`TrajectoryError`
with a reason among :data:`arm_controller.safety.REASONS` and one line saying why;
nothing of it is followed.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arm_controller.interpolation import Point, coefficients, evaluate
from arm_controller.trajectories import ReferenceSample

__all__ = ["PlannedTrajectory", "TrajectoryError", "TrajectoryFollower", "parse_trajectory"]


class TrajectoryError(ValueError):
    """A JointTrajectory refused: ``reason`` (a key of safety.REASONS) and one line saying why."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class PlannedTrajectory:
    """A checked JointTrajectory in the controller's joint order.

    ``start_ns`` is the header stamp (0: the first sample after receipt), ``times_ns`` the
    points' time_from_start (strictly increasing, >= 0), ``points`` the points.
    """

    start_ns: int
    times_ns: tuple[int, ...]
    points: tuple[Point, ...]


def _vector(values: Sequence[float], order: list[int], what: str, index: int, n: int,
            optional: bool) -> np.ndarray | None:
    if optional and len(values) == 0:
        return None
    if len(values) != n:
        allowed = f"0 or {n}" if optional else f"{n}"
        raise TrajectoryError("wrong_length", f"point {index}: {len(values)} {what} for {n} joints "
                                              f"(expected {allowed})")
    v = np.array([float(values[i]) for i in order], dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise TrajectoryError("non_finite", f"point {index}: non-finite {what} {v.tolist()}")
    return v


def parse_trajectory(joints: Sequence[str], joint_names: Sequence[str], start_ns: int,
                     times_ns: Sequence[int], positions: Sequence[Sequence[float]],
                     velocities: Sequence[Sequence[float]], accelerations: Sequence[Sequence[float]],
                     ) -> PlannedTrajectory:
    """Check one JointTrajectory (its fields, point by point) for the controller's ``joints``.

    Each point needs one position per joint; velocities and accelerations are optional
    (empty) or one per joint, accelerations only with velocities. Raises
    :class:`TrajectoryError` for anything else.
    """
    n = len(joints)
    names = list(joint_names)
    if len(set(names)) != len(names) or set(names) != set(joints):
        unknown = [j for j in names if j not in joints]
        missing = [j for j in joints if j not in names]
        parts = [f"unknown {unknown}"] if unknown else []
        parts += [f"missing {missing}"] if missing else []
        repeated = sorted({j for j in names if names.count(j) > 1})
        parts += [f"repeated {repeated}"] if repeated else []
        raise TrajectoryError("unknown_joint", f"joint_names {names}: {', '.join(parts)}; expected "
                                               f"{list(joints)} in any order")
    order = [names.index(j) for j in joints]
    m = len(times_ns)
    if m == 0:
        raise TrajectoryError("wrong_length", "no points")
    if not (len(positions) == len(velocities) == len(accelerations) == m):
        raise TrajectoryError("wrong_length", f"{m} times for {len(positions)} points")
    if start_ns < 0:
        raise TrajectoryError("non_monotonic", f"header stamp {start_ns} ns is negative")
    last = -1
    for i, t in enumerate(times_ns):
        if t < 0 or t <= last:
            raise TrajectoryError("non_monotonic", f"point {i}: time_from_start {t * 1e-9:.9g} s "
                                                   + ("is negative" if t < 0 else
                                                      f"is not after point {i - 1}'s {last * 1e-9:.9g} s"))
        last = t
    points = []
    for i in range(m):
        p = _vector(positions[i], order, "positions", i, n, optional=False)
        v = _vector(velocities[i], order, "velocities", i, n, optional=True)
        a = _vector(accelerations[i], order, "accelerations", i, n, optional=True)
        if a is not None and v is None:
            raise TrajectoryError("wrong_length", f"point {i}: accelerations without velocities")
        assert p is not None
        points.append(Point(p, v, a))
    return PlannedTrajectory(int(start_ns), tuple(int(t) for t in times_ns), tuple(points))


class _Active:
    """A trajectory in force from ``switch_ns`` on, entered from ``before`` (the reference then)."""

    def __init__(self, trajectory: PlannedTrajectory, start_ns: int, switch_ns: int, before: Point) -> None:
        self.switch_ns = switch_ns
        self.abs_ns = [start_ns + t for t in trajectory.times_ns]
        self.points = trajectory.points
        first = self.abs_ns[0]
        # The segment into the first point, when it lies after the switch.
        self.entry = (coefficients((first - switch_ns) * 1e-9, before, self.points[0])
                      if first > switch_ns else None)
        self._cache: dict[int, np.ndarray] = {}
        last = self.points[-1].position
        self.rest = (last, np.zeros_like(last), np.zeros_like(last))

    def segment(self, i: int) -> np.ndarray:
        c = self._cache.get(i)
        if c is None:
            c = self._cache[i] = coefficients((self.abs_ns[i + 1] - self.abs_ns[i]) * 1e-9,
                                              self.points[i], self.points[i + 1])
        return c

    def sample(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        abs_ns = self.abs_ns
        if t_ns < abs_ns[0]:
            assert self.entry is not None  # t >= switch, so the first point lies after the switch
            return evaluate(self.entry, (t_ns - self.switch_ns) * 1e-9)
        if t_ns >= abs_ns[-1]:
            return self.rest
        i = bisect.bisect_right(abs_ns, t_ns) - 1
        return evaluate(self.segment(i), (t_ns - abs_ns[i]) * 1e-9)


class TrajectoryFollower:
    """The reference from planned trajectories: :meth:`receive` them, :meth:`sample` at each stamp."""

    def __init__(self, n_joints: int) -> None:
        self.n = n_joints
        self.hold: Point | None = None  # before any trajectory: the first measured position, at rest
        self._active: list[_Active] = []  # by switch time
        self._pending: list[PlannedTrajectory] = []  # stamped 0: start at the next sample
        self._now: int | None = None  # the newest stamp sampled
        self.received = 0

    def receive(self, trajectory: PlannedTrajectory) -> None:
        """Take ``trajectory``: it replaces the rest of what is planned from its start time."""
        self.received += 1
        if trajectory.start_ns == 0 or self.hold is None:
            self._pending.append(trajectory)  # "now", or before any state: placed at the next sample
            return
        self._install(trajectory, trajectory.start_ns)

    def _install(self, trajectory: PlannedTrajectory, start_ns: int) -> None:
        # Taking over at the start time, or now if the start lies in the past (as the controller
        # cannot change what it already followed).
        switch = start_ns if self._now is None else max(start_ns, self._now)
        before = self._point(switch)
        self._active = [a for a in self._active if a.switch_ns < switch]
        self._active.append(_Active(trajectory, start_ns, switch, before))

    def _point(self, t_ns: int) -> Point:
        q, v, a = self._at(t_ns)
        return Point(q, v, a)

    def _at(self, t_ns: int, prune: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        active = self._active
        k = len(active) - 1
        while k >= 0 and active[k].switch_ns > t_ns:
            k -= 1
        if k < 0:
            if self.hold is None:
                raise RuntimeError("TrajectoryFollower: sampled before any position was measured")
            zero = np.zeros(self.n)
            return self.hold.position, zero, zero
        if prune and k > 0:
            del active[:k]  # what the past replaced is never sampled again (stamps only grow)
            k = 0
        return active[k].sample(t_ns)

    def sample(self, stamp_ns: int, measured: Sequence[float]) -> ReferenceSample:
        """qd, qd', qd'' at ``stamp_ns`` (``measured``: the position at that stamp, held until a trajectory)."""
        if self.hold is None:
            self.hold = Point(np.array(measured, dtype=np.float64))
        self._now = stamp_ns
        if self._pending:
            pending, self._pending = self._pending, []
            for trajectory in pending:
                self._install(trajectory, trajectory.start_ns or stamp_ns)
        q, v, a = self._at(stamp_ns, prune=True)
        return ReferenceSample(tuple(q.tolist()), tuple(v.tolist()), tuple(a.tolist()))  # type: ignore[arg-type]
