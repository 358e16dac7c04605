"""A JointTrajectory checked and followed without ROS (arm_controller.joint_trajectory)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_controller.joint_trajectory import TrajectoryError, TrajectoryFollower, parse_trajectory
from arm_controller.safety import REASONS
from arm_controller.trajectories import PeriodicReference

JOINTS = ("joint1", "joint2")
S = 1_000_000_000  # ns per s


def _msg(names=JOINTS, start=0, times=(0, S // 2, S), pos=None, vel=None, acc=None):
    m = len(times)
    pos = [[0.1 * k, -0.1 * k] for k in range(m)] if pos is None else pos
    return dict(joint_names=names, start_ns=start, times_ns=times, positions=pos,
                velocities=vel if vel is not None else [[]] * m,
                accelerations=acc if acc is not None else [[]] * m)


def _parse(**kw):
    return parse_trajectory(JOINTS, **_msg(**kw))


@pytest.mark.parametrize(("kw", "reason", "text"), [
    (dict(names=("joint1", "elbow")), "unknown_joint", "unknown ['elbow']"),
    (dict(names=("joint1",), pos=[[0.0]] * 3), "unknown_joint", "missing ['joint2']"),
    (dict(names=("joint1", "joint1")), "unknown_joint", "repeated"),
    (dict(times=(0, S, S)), "non_monotonic", "point 2"),
    (dict(times=(0, S, S // 2)), "non_monotonic", "point 2"),
    (dict(times=(-1, S, 2 * S)), "non_monotonic", "negative"),
    (dict(pos=[[0.0, 0.0], [0.0], [0.0, 0.0]]), "wrong_length", "point 1: 1 positions"),
    (dict(vel=[[0.0, 0.0], [0.0, 0.0], [1.0, 2.0, 3.0]]), "wrong_length", "point 2: 3 velocities"),
    (dict(acc=[[0.0, 0.0]] * 3), "wrong_length", "accelerations without velocities"),
    (dict(pos=[[0.0, 0.0], [math.nan, 0.0], [0.0, 0.0]]), "non_finite", "point 1"),
    (dict(vel=[[0.0, math.inf]] * 3), "non_finite", "point 0"),
    (dict(times=(), pos=[]), "wrong_length", "no points"),
])
def test_a_malformed_message_is_refused_with_a_reason_and_a_line(kw, reason, text) -> None:
    with pytest.raises(TrajectoryError, match=None) as info:
        _parse(**kw)
    assert info.value.reason == reason and reason in REASONS
    assert text in str(info.value)
    assert "\n" not in str(info.value)


def test_joints_are_matched_by_name() -> None:
    t = parse_trajectory(JOINTS, ("joint2", "joint1"), 0, (0,), [[2.0, 1.0]], [[20.0, 10.0]], [[]])
    np.testing.assert_array_equal(t.points[0].position, [1.0, 2.0])
    np.testing.assert_array_equal(t.points[0].velocity, [10.0, 20.0])
    assert t.points[0].acceleration is None


def _periodic(step_s: float, end_s: float, start_ns: int = 0, accelerations: bool = True):
    ref = PeriodicReference()
    times = [round(k * step_s * S) for k in range(round(end_s / step_s) + 1)]
    samples = [ref.sample((start_ns + t) / S) for t in times]
    return parse_trajectory(JOINTS, JOINTS, start_ns, times, [s.position for s in samples],
                            [s.velocity for s in samples],
                            [s.acceleration if accelerations else () for s in samples])


def test_before_any_message_the_first_measured_position_is_held() -> None:
    f = TrajectoryFollower(2)
    assert f.sample(0, (0.3, -0.2)) == ((0.3, -0.2), (0.0, 0.0), (0.0, 0.0))
    assert f.sample(10_000, (9.0, 9.0)) == ((0.3, -0.2), (0.0, 0.0), (0.0, 0.0))


def test_a_sampled_periodic_trajectory_is_followed_within_the_quintic_error() -> None:
    # Quintic Hermite remainder with h = 10 ms on 0.5 sin: 0.5 / 720 (h/2)^6 ~ 1e-17 for the
    # position; the derivatives lose one power of h each (bounded loosely here).
    f = TrajectoryFollower(2)
    f.receive(_periodic(0.01, 2.0))
    ref = PeriodicReference()
    worst = np.zeros(3)
    for k in range(0, 20_000, 7):
        stamp = k * 100_000
        got = f.sample(stamp, (0.0, 0.5))
        want = ref.sample(stamp / S)
        worst = np.maximum(worst, [np.max(np.abs(np.subtract(g, w))) for g, w in zip(got, want, strict=True)])
    assert worst[0] < 1e-12 and worst[1] < 1e-9 and worst[2] < 1e-6, worst


def test_after_the_last_point_the_last_position_is_held_at_rest() -> None:
    f = TrajectoryFollower(2)
    f.receive(_parse(vel=[[1.0, 1.0]] * 3))
    f.sample(0, (0.0, 0.0))
    assert f.sample(3 * S, (0.0, 0.0)) == ((0.2, -0.2), (0.0, 0.0), (0.0, 0.0))


def test_a_new_message_replaces_the_rest_of_the_current_one_from_its_start_time() -> None:
    f = TrajectoryFollower(2)
    f.receive(_periodic(0.01, 4.0))
    f.sample(0, (0.0, 0.5))
    ref = PeriodicReference()
    # A move to (1, 1) at rest, starting at 1 s, first point at 1.5 s, received at 0.2 s.
    move = parse_trajectory(JOINTS, JOINTS, S, (S // 2, S), [[1.0, 1.0], [1.0, 1.0]], [[0.0, 0.0]] * 2,
                            [[0.0, 0.0]] * 2)
    f.sample(S // 5, (0.0, 0.0))
    f.receive(move)
    # Until its start the first trajectory goes on.
    t = S - 100_000
    np.testing.assert_allclose(f.sample(t, (0, 0)).position, ref.sample(t / S).position, atol=1e-12)
    # At its start the reference is continuous (position, velocity, acceleration) ...
    at = f.sample(S, (0, 0))
    want = ref.sample(1.0)
    for g, w in zip(at, want, strict=True):
        np.testing.assert_allclose(g, w, atol=1e-9)
    # ... and reaches the first point at 1.5 s, then the second.
    np.testing.assert_allclose(f.sample(3 * S // 2, (0, 0)).position, [1.0, 1.0], atol=1e-12)
    assert f.sample(5 * S, (0, 0)) == ((1.0, 1.0), (0.0, 0.0), (0.0, 0.0))


def test_a_message_stamped_zero_starts_at_the_next_sample() -> None:
    f = TrajectoryFollower(2)
    f.sample(0, (0.0, 0.0))
    f.sample(S, (0.0, 0.0))
    f.receive(parse_trajectory(JOINTS, JOINTS, 0, (S,), [[1.0, -1.0]], [[0.0, 0.0]], [[0.0, 0.0]]))
    assert f.sample(2 * S, (0, 0)).position == (0.0, 0.0)  # starts here, from the held position
    np.testing.assert_allclose(f.sample(5 * S // 2, (0, 0)).position, [0.5, -0.5], atol=1e-12)
    np.testing.assert_allclose(f.sample(3 * S, (0, 0)).position, [1.0, -1.0], atol=1e-12)


def test_a_start_in_the_past_takes_over_now_without_rewriting_the_past() -> None:
    f = TrajectoryFollower(1)
    f.sample(0, (0.0,))
    f.sample(2 * S, (0.0,))
    # Started at 1 s (already past), points at 1 s + (0, 2 s): the trajectory's time axis is kept.
    f.receive(parse_trajectory(("j",), ("j",), S, (0, 2 * S), [[0.0], [2.0]], [[], []], [[], []]))
    np.testing.assert_allclose(f.sample(2 * S, (0.0,)).position, [1.0])  # linear: halfway at 2 s
    np.testing.assert_allclose(f.sample(5 * S // 2, (0.0,)).position, [1.5])
