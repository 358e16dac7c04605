"""The splines of joint_trajectory_controller (arm_controller.interpolation), checked analytically."""

from __future__ import annotations

import numpy as np
import pytest

from arm_controller.interpolation import Point, coefficients, evaluate, interpolate, spline_kind


def _poly(c: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value and two derivatives of sum c[k] t^k (c of shape (K, n)), term by term."""
    k = np.arange(c.shape[0])[:, None]
    q = (c * t ** k).sum(axis=0)
    v = (c[1:] * k[1:] * t ** (k[1:] - 1)).sum(axis=0)
    a = (c[2:] * k[2:] * (k[2:] - 1) * t ** (k[2:] - 2)).sum(axis=0)
    return q, v, a


def test_the_kind_follows_what_both_points_give() -> None:
    p = np.zeros(3)
    assert spline_kind(Point(p), Point(p, p)) == "linear"
    assert spline_kind(Point(p, p), Point(p, p)) == "cubic"
    assert spline_kind(Point(p, p, p), Point(p, p)) == "cubic"
    assert spline_kind(Point(p, p, p), Point(p, p, p)) == "quintic"


def test_linear_without_velocities() -> None:
    a, b = Point(np.array([0.0, 1.0, -2.0])), Point(np.array([1.0, 1.0, 2.0]))
    q, v, acc = interpolate(0.5, 2.0, a, b)
    np.testing.assert_allclose(q, [0.25, 1.0, -1.0])
    np.testing.assert_allclose(v, [0.5, 0.0, 2.0])
    np.testing.assert_array_equal(acc, 0.0)


def test_a_cubic_passes_through_the_given_points_and_velocities() -> None:
    rng = np.random.default_rng(3)
    n, T = 4, 0.37
    a = Point(rng.normal(size=n), rng.normal(size=n))
    b = Point(rng.normal(size=n), rng.normal(size=n))
    for tau, point in ((0.0, a), (T, b)):
        q, v, _ = interpolate(tau, T, a, b)
        np.testing.assert_allclose(q, point.position, rtol=0, atol=1e-14)
        np.testing.assert_allclose(v, point.velocity, rtol=0, atol=1e-13)
    c = coefficients(T, a, b)
    np.testing.assert_array_equal(c[4:], 0.0)  # a cubic: no terms above tau^3


def test_a_cubic_reproduces_a_cubic_polynomial_exactly() -> None:
    c_true = np.array([[0.3, -1.0], [2.0, 0.5], [-1.5, 4.0], [0.7, -2.5]])
    T = 1.3
    q0, v0, _ = _poly(c_true, 0.0)
    q1, v1, _ = _poly(c_true, T)
    a, b = Point(q0, v0), Point(q1, v1)
    for tau in np.linspace(0.0, T, 11):
        got = interpolate(float(tau), T, a, b)
        want = _poly(c_true, float(tau))
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)


def test_a_quintic_reproduces_a_quintic_polynomial_exactly() -> None:
    rng = np.random.default_rng(7)
    c_true = rng.normal(size=(6, 3))
    T = 0.8
    q0, v0, a0 = _poly(c_true, 0.0)
    q1, v1, a1 = _poly(c_true, T)
    a, b = Point(q0, v0, a0), Point(q1, v1, a1)
    np.testing.assert_allclose(coefficients(T, a, b), c_true, rtol=0, atol=1e-11)
    for tau in np.linspace(0.0, T, 17):
        got = interpolate(float(tau), T, a, b)
        want = _poly(c_true, float(tau))
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-11)


def test_a_quintic_of_a_sine_is_within_the_hermite_remainder() -> None:
    # |f - p| <= max|f^(6)| / 6! * max |(t - a)^3 (t - b)^3| = M6 / 720 * (T / 2)^6
    T = 0.2
    t0 = 0.4
    f = lambda t: (np.sin(t), np.cos(t), -np.sin(t))  # noqa: E731
    a = Point(*(np.array([x]) for x in f(t0)))
    b = Point(*(np.array([x]) for x in f(t0 + T)))
    bound = 1.0 / 720 * (T / 2) ** 6
    worst = max(abs(interpolate(float(tau), T, a, b)[0][0] - np.sin(t0 + tau)) for tau in np.linspace(0, T, 41))
    assert 0.0 < worst <= bound


def test_tau_is_clamped_to_the_segment_and_a_zero_length_segment_gives_its_start() -> None:
    a, b = Point(np.array([1.0]), np.array([2.0])), Point(np.array([3.0]), np.array([0.0]))
    np.testing.assert_allclose(interpolate(-1.0, 1.0, a, b)[0], [1.0])
    np.testing.assert_allclose(interpolate(5.0, 1.0, a, b)[0], [3.0])
    q, v, _ = evaluate(coefficients(0.0, a, b), 0.0)
    assert q[0] == 1.0 and v[0] == 2.0


@pytest.mark.parametrize("n", [1, 2, 6])
def test_any_number_of_joints(n: int) -> None:
    p = np.arange(n, dtype=float)
    q, v, acc = interpolate(0.5, 1.0, Point(p, p, p), Point(p + 1, p, p))
    assert q.shape == v.shape == acc.shape == (n,)
