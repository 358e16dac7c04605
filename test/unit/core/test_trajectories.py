"""arm_controller.trajectories: references and their analytic derivatives (Section 4.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_controller.trajectories import (
    TRAJECTORIES,
    AperiodicReference,
    PeriodicReference,
    make_reference,
    sinc_derivatives,
)

SWITCH_T = 0.5 / math.pi  # x = pi t = 0.5: where sinc_derivatives changes branch
TIMES = [0.0, 1e-6, 1e-3, 0.05, 0.159, SWITCH_T - 1e-9, SWITCH_T, SWITCH_T + 1e-9, 0.16,
         0.3, 0.5, 1.0, 2.5, 3.3, 7.3, 10.0]
H = 1e-5  # central-difference step: truncation ~ H^2 |f'''| / 6 ~ 1e-10, round-off ~ 1e-11


def central(f, t: float) -> np.ndarray:
    return (np.array(f(t + H)) - np.array(f(t - H))) / (2 * H)


@pytest.mark.parametrize("name", ["periodic", "aperiodic"])
@pytest.mark.parametrize("t", TIMES)
def test_derivatives_match_central_differences(name, t):
    ref = make_reference(name)
    sample = ref.sample(t)
    # sample(t) is even in t for the aperiodic reference, so t - H < 0 is meaningful at t = 0.
    np.testing.assert_allclose(sample.velocity, central(lambda x: ref.sample(x).position, t), atol=1e-8)
    np.testing.assert_allclose(sample.acceleration, central(lambda x: ref.sample(x).velocity, t), atol=1e-8)


@pytest.mark.parametrize("t", TIMES)
def test_periodic_closed_form(t):
    # Exactly: the compiled formula calls the libm CPython's math.sin and math.cos call.
    s = PeriodicReference().sample(t)
    assert s.position == (0.5 * math.sin(t), 0.5 * math.cos(t))
    assert s.velocity == (0.5 * math.cos(t), -0.5 * math.sin(t))
    assert s.acceleration == (-0.5 * math.sin(t), -0.5 * math.cos(t))


def sinc_reference(x: float) -> tuple[float, float, float]:
    """f, f', f'' of sin(x)/x, independently: closed forms away from 0, Taylor near 0."""
    if abs(x) < 1e-2:  # Taylor to x^6: error < x^8 / 9! ~ 1e-22
        x2 = x * x
        f = 1 - x2 / 6 + x2 * x2 / 120 - x2**3 / 5040
        d1 = -x / 3 + x * x2 / 30 - x * x2 * x2 / 840
        d2 = -1 / 3 + x2 / 10 - x2 * x2 / 168
        return f, d1, d2
    s, c = math.sin(x), math.cos(x)
    return s / x, c / x - s / x**2, -s / x - 2 * c / x**2 + 2 * s / x**3


@pytest.mark.parametrize("t", TIMES)
def test_aperiodic_against_independent_sinc(t):
    x = math.pi * t
    f, d1, d2 = sinc_reference(x)
    s = AperiodicReference().sample(t)
    # Closed-form f'' loses ~eps/x^3 near the switch (x = 0.5): ~2e-15, hence the tolerance.
    assert s.position == pytest.approx((0.5 * f, 0.3 * f), abs=1e-14)
    assert s.velocity == pytest.approx((0.5 * math.pi * d1, 0.3 * math.pi * d1), abs=1e-13)
    assert s.acceleration == pytest.approx((0.5 * math.pi**2 * d2, 0.3 * math.pi**2 * d2), abs=1e-12)


def test_aperiodic_initial_values():
    s = AperiodicReference().sample(0.0)
    assert s.position == (0.5, 0.3)
    assert s.velocity == (0.0, 0.0)
    # f''(0) = -1/3: qd'' = -a pi^2 / 3
    assert s.acceleration == pytest.approx((-0.5 * math.pi**2 / 3, -0.3 * math.pi**2 / 3), rel=1e-15)


def test_sinc_continuous_across_branch_switch():
    for a, b in [(0.5 - 1e-12, 0.5 + 1e-12), (-0.5 - 1e-12, -0.5 + 1e-12)]:
        np.testing.assert_allclose(sinc_derivatives(a), sinc_derivatives(b), atol=1e-11)


def test_sinc_series_is_accurate_where_closed_form_is_not():
    # At x = 1e-5 the closed form of f'' has error ~eps/x^3 ~ 1e-1; the series must be exact.
    f, d1, d2 = sinc_derivatives(1e-5)
    rf, rd1, rd2 = sinc_reference(1e-5)
    assert (f, d1, d2) == pytest.approx((rf, rd1, rd2), abs=1e-16)


def test_sinc_is_even_odd_even():
    for x in (0.1, 0.4999, 0.7, 3.0):
        f, d1, d2 = sinc_derivatives(x)
        g, e1, e2 = sinc_derivatives(-x)
        assert (g, e1, e2) == pytest.approx((f, -d1, d2), abs=1e-15)


def test_make_reference_unknown_name_lists_names():
    with pytest.raises(ValueError, match="unknown trajectory 'circle'") as info:
        make_reference("circle")
    for name in ("periodic", "aperiodic"):
        assert name in str(info.value)
    assert set(TRAJECTORIES) >= {"periodic", "aperiodic"}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_more_joints_extend_the_paper_formulas_per_joint(name: str) -> None:
    """Joint j takes paper joint j mod 2's formula (periodic: sign (-1)^(j // 2)); joints 1-2 the paper's."""
    two, five = make_reference(name), make_reference(name, 5)
    for t in np.linspace(0.0, 10.0, 401):
        a, b = two.sample(float(t)), five.sample(float(t))
        for pa, pb in zip(a, b, strict=True):
            assert len(pa) == 2 and len(pb) == 5
            assert pb[:2] == pa
            sign = -1.0 if name == "periodic" else 1.0
            assert pb[2:4] == tuple(sign * x for x in pa) and pb[4] == pa[0]
