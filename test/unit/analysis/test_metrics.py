"""arm_controller.analysis.metrics: the low-pass filter against its analytic responses, RMSE, score()."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_controller.analysis.metrics import PAPER_FILTER_TAU, lowpass, rmse, score


@pytest.mark.parametrize(("dt", "tau"), [(1e-4, 0.2), (1e-3, 0.05), (0.01, 1.0)])
def test_lowpass_step_response_is_one_minus_exp(dt, tau):
    n = round(5 * tau / dt)
    x = np.ones(n)
    x[0] = 0.0  # the state starts at the first sample (0); the step arrives at t = dt
    y = lowpass(x, dt, tau)
    t = np.arange(n) * dt
    # Step-invariant discretisation: exact at the samples.
    np.testing.assert_allclose(y, 1.0 - np.exp(-t / tau), rtol=0, atol=1e-12)
    assert y[-1] == pytest.approx(1 - math.exp(-5 * (n - 1) / n), abs=1e-12)


def test_lowpass_starts_at_first_sample():
    y = lowpass(np.full((100, 2), 3.5), 1e-3)
    np.testing.assert_allclose(y, 3.5, rtol=0, atol=1e-15)


@pytest.mark.parametrize("omega", [1.0, 5.0, 20.0, math.pi])
def test_lowpass_sinusoid_gain_and_phase(omega):
    dt, tau = 1e-4, PAPER_FILTER_TAU
    t = np.arange(0.0, 6.0, dt)
    x = np.column_stack([np.sin(omega * t), 2.0 * np.cos(omega * t)])
    y = lowpass(x, dt, tau)
    steady = t > 10 * tau  # transient exp(-t/tau) < 5e-5
    # Fit y = A sin(wt) + B cos(wt) on the steady part of column 0.
    basis = np.column_stack([np.sin(omega * t[steady]), np.cos(omega * t[steady])])
    (a, b), *_ = np.linalg.lstsq(basis, y[steady, 0], rcond=None)
    gain, phase = math.hypot(a, b), math.atan2(b, a)
    assert gain == pytest.approx(1 / math.sqrt(1 + (omega * tau) ** 2), rel=1e-3)
    # Discretisation shifts the phase by at most ~omega dt (tiny at 10 kHz).
    assert phase == pytest.approx(-math.atan(omega * tau), abs=omega * dt + 1e-4)
    # Column 1 is the same filter, independently.
    (a2, b2), *_ = np.linalg.lstsq(basis, y[steady, 1], rcond=None)
    assert math.hypot(a2, b2) == pytest.approx(2 * gain, rel=1e-4)


def test_lowpass_rejects_bad_dt_and_handles_empty():
    with pytest.raises(ValueError, match="dt"):
        lowpass([1.0, 2.0], 0.0)
    with pytest.raises(ValueError, match="tau"):
        lowpass([1.0, 2.0], 1e-3, tau=-1.0)
    assert lowpass(np.zeros((0, 2)), 1e-3).shape == (0, 2)


def test_rmse_of_known_arrays():
    assert rmse([[3.0, 1.0], [-4.0, 1.0]]) == pytest.approx((math.sqrt(12.5), 1.0))
    assert rmse([[0.0, 2.0]] * 7) == (0.0, 2.0)
    t = np.linspace(0, 2 * math.pi, 100_000, endpoint=False)
    # RMS of a sin(t) over whole periods is a / sqrt(2).
    assert rmse(np.column_stack([0.3 * np.sin(t), np.cos(t)])) == pytest.approx(
        (0.3 / math.sqrt(2), 1 / math.sqrt(2)), rel=1e-9)


def test_score_with_known_errors():
    n, dt = 4000, 1e-4
    time = np.arange(n) * dt
    ref_pos = np.column_stack([np.sin(time), np.cos(time)])
    signs = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    pos = ref_pos + np.column_stack([2e-3 * signs, np.full(n, -5e-4)])  # RMSE 2e-3 and 5e-4
    ref_vel = np.column_stack([np.full(n, 0.4), np.full(n, -0.1)])
    vel = ref_vel + np.array([0.03, -0.07])  # a constant passes the low-pass unchanged
    scores = score(time, pos, vel, ref_pos, ref_vel)
    assert scores.position == pytest.approx((2e-3, 5e-4), rel=1e-9)
    assert scores.velocity == pytest.approx((0.03, 0.07), rel=1e-9)
    assert scores.as_dict() == {"position": list(scores.position), "velocity": list(scores.velocity)}


def test_score_filters_velocity_noise():
    # White noise of std sigma through 1/(tau s + 1) at step dt keeps variance ~ sigma^2 dt / (2 tau).
    rng = np.random.default_rng(0)
    n, dt, sigma = 200_000, 1e-4, 0.5
    time = np.arange(n) * dt
    zeros = np.zeros((n, 2))
    noise = rng.normal(scale=sigma, size=(n, 2))
    noise[0] = 0.0
    scores = score(time, zeros, noise, zeros, zeros)
    gain = 1 - math.exp(-dt / PAPER_FILTER_TAU)
    expected = sigma * math.sqrt(gain / (2 - gain))  # exact stationary std of the AR(1) filter
    assert scores.velocity == pytest.approx((expected, expected), rel=0.05)
    assert scores.position == (0.0, 0.0)


def test_score_needs_two_samples():
    with pytest.raises(ValueError, match="two samples"):
        score([0.0], [[0, 0]], [[0, 0]], [[0, 0]], [[0, 0]])
