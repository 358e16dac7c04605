"""Splines between two trajectory points, as ros2_control's joint_trajectory_controller draws them.

Plain numpy over joint vectors (arrays of length n, one entry per joint), no ROS. The
kind of spline on a segment [t_a, t_b] follows from what both end points give, as in
``joint_trajectory_controller/src/trajectory.cpp`` (``interpolate_between_points``):

- positions only: linear (velocity the slope, acceleration 0);
- positions and velocities: the cubic Hermite spline through both positions and
  velocities;
- positions, velocities and accelerations: the quintic through all six boundary values.

With tau = t - t_a and T = t_b - t_a, the cubic is q(tau) = c0 + c1 tau + c2 tau^2 +
c3 tau^3 with c0 = q_a, c1 = v_a, c2 = (3 (q_b - q_a) - (2 v_a + v_b) T) / T^2,
c3 = (2 (q_a - q_b) + (v_a + v_b) T) / T^3; the quintic adds c2 = a_a / 2 and solves
c3..c5 from q, v, a at tau = T. A segment of zero length gives the start point's
position (and, where given, its velocity).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

Vector = npt.NDArray[np.float64]


class Point(NamedTuple):
    """A trajectory point: positions, and velocities / accelerations when given (else None)."""

    position: Vector
    velocity: Vector | None = None
    acceleration: Vector | None = None


def spline_kind(a: Point, b: Point) -> str:
    """``linear``, ``cubic`` or ``quintic``: what the two end points allow (both must give a derivative)."""
    if a.velocity is None or b.velocity is None:
        return "linear"
    if a.acceleration is None or b.acceleration is None:
        return "cubic"
    return "quintic"


def coefficients(duration: float, a: Point, b: Point) -> Vector:
    """Polynomial coefficients c[k] (shape (6, n): q(tau) = sum c[k] tau^k) of the segment a -> b."""
    qa, qb = a.position, b.position
    c = np.zeros((6, qa.shape[0]))
    c[0] = qa
    kind = spline_kind(a, b)
    T = duration
    if kind == "linear":
        if T > 0.0:
            c[1] = (qb - qa) / T
        return c
    assert a.velocity is not None and b.velocity is not None
    va, vb = a.velocity, b.velocity
    c[1] = va
    if kind == "cubic":
        if T > 0.0:
            c[2] = (3.0 * (qb - qa) - (2.0 * va + vb) * T) / T**2
            c[3] = (2.0 * (qa - qb) + (va + vb) * T) / T**3
        return c
    assert a.acceleration is not None and b.acceleration is not None
    aa, ab = a.acceleration, b.acceleration
    c[2] = 0.5 * aa
    if T > 0.0:
        T2 = T * T
        dq = qb - qa
        c[3] = (20.0 * dq - (8.0 * vb + 12.0 * va) * T - (3.0 * aa - ab) * T2) / (2.0 * T**3)
        c[4] = (-30.0 * dq + (14.0 * vb + 16.0 * va) * T + (3.0 * aa - 2.0 * ab) * T2) / (2.0 * T**4)
        c[5] = (12.0 * dq - 6.0 * (vb + va) * T - (aa - ab) * T2) / (2.0 * T**5)
    return c


def evaluate(c: Vector, tau: float) -> tuple[Vector, Vector, Vector]:
    """Position, velocity and acceleration of the polynomial ``c`` (from :func:`coefficients`) at ``tau``."""
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    t5 = t4 * tau
    q = c[0] + c[1] * tau + c[2] * t2 + c[3] * t3 + c[4] * t4 + c[5] * t5
    v = c[1] + 2.0 * c[2] * tau + 3.0 * c[3] * t2 + 4.0 * c[4] * t3 + 5.0 * c[5] * t4
    acc = 2.0 * c[2] + 6.0 * c[3] * tau + 12.0 * c[4] * t2 + 20.0 * c[5] * t3
    return q, v, acc


def interpolate(tau: float, duration: float, a: Point, b: Point) -> tuple[Vector, Vector, Vector]:
    """q, q', q'' at ``tau`` seconds into the segment a -> b of ``duration`` seconds (tau clamped to it)."""
    return evaluate(coefficients(duration, a, b), min(max(tau, 0.0), duration))
