"""arm_controller.controllers.blocks.sliding_surface: Eqs. 28-31 and the non-singular O2^-1 e' term."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_controller.controllers.blocks.sliding_surface import o1, o2, o2_inverse_times, sig, sliding_surface

RATIO = 9 / 7
C2 = 25.0


@pytest.mark.parametrize(("x", "a", "expected"), [
    (2.0, 1.5, 2.0 * math.sqrt(2.0)),
    (-2.0, 1.5, -2.0 * math.sqrt(2.0)),
    (0.25, 0.5, 0.5),
    (-0.25, 0.5, -0.5),
    (-8.0, 1.0 / 3.0, -2.0),
    (0.0, 1.5, 0.0),
    (-0.0, 0.5, 0.0),
    (3.0, 0.0, 1.0),
    (-3.0, 0.0, -1.0),
])
def test_sig_is_signed_power(x, a, expected):
    assert sig(x, a) == pytest.approx(expected, rel=1e-15)


def test_sig_odd_and_finite_for_fractional_exponents():
    for x in np.linspace(-3, 3, 61):
        for a in (RATIO, 2 - RATIO, 1.5):
            v = sig(float(x), a)
            assert math.isfinite(v)
            assert v == pytest.approx(-sig(float(-x), a), abs=0)
            assert v == pytest.approx(np.sign(x) * abs(x) ** a, rel=1e-14, abs=0)


@pytest.mark.parametrize("ed", [1e-12, -1e-12, 1e-6, -3e-4, 0.01, -0.2, 1.0, -7.5])
@pytest.mark.parametrize("c2", [C2, 15.0, 0.3])
@pytest.mark.parametrize("ratio", [RATIO, 11 / 9, 5 / 3])
def test_o2_inverse_times_is_ed_over_o2(ed, c2, ratio):
    inv = o2_inverse_times(ed, c2, ratio)
    assert inv * o2(ed, c2, ratio) == pytest.approx(ed, rel=1e-13)
    assert inv == pytest.approx(ed / (ratio * c2 * abs(ed) ** (ratio - 1)), rel=1e-13)


def test_o2_inverse_times_is_finite_and_continuous_at_zero():
    assert o2(0.0, C2, RATIO) == 0.0  # the singular factor...
    assert o2_inverse_times(0.0, C2, RATIO) == 0.0  # ...never divided by
    # (l / (p c2)) |e'|^(2 - p/l) -> 0 as e' -> 0, from both sides.
    for ed in (1e-3, 1e-6, 1e-12, 1e-300):
        for sgn in (1.0, -1.0):
            v = o2_inverse_times(sgn * ed, C2, RATIO)
            assert math.isfinite(v)
            assert v * sgn > 0
            assert abs(v) == pytest.approx(ed ** (2 - RATIO) / (RATIO * C2), rel=1e-13)


def test_o1_hand():
    assert o1(0.04, 1120.0, 1.5) == pytest.approx(1.5 * 1120.0 * 0.2, rel=1e-15)
    assert o1(-0.04, 1120.0, 1.5) == pytest.approx(1.5 * 1120.0 * 0.2, rel=1e-15)
    assert o1(0.0, 1120.0, 1.5) == 0.0


def test_o1_o2_are_derivatives_of_the_surface_terms():
    # O1 = d/de [c1 sig(e)^alpha], O2 = d/de' [c2 sig(e')^(p/l)] (Eq. 29).
    h = 1e-7
    for x in (-0.3, -0.01, 0.02, 0.5):
        d1 = (1120 * sig(x + h, 1.5) - 1120 * sig(x - h, 1.5)) / (2 * h)
        d2 = (C2 * sig(x + h, RATIO) - C2 * sig(x - h, RATIO)) / (2 * h)
        assert o1(x, 1120.0, 1.5) == pytest.approx(d1, rel=1e-6)
        assert o2(x, C2, RATIO) == pytest.approx(d2, rel=1e-6)


@pytest.mark.parametrize(("e", "ed"), [(0.01, -0.2), (-0.003, 0.05), (0.0, 0.1), (0.02, 0.0), (0.0, 0.0)])
def test_surface_eq_28_by_hand(e, ed):
    c1, c2, alpha = 1120.0, 25.0, 1.5
    s = e + c1 * np.sign(e) * abs(e) ** alpha + c2 * np.sign(ed) * abs(ed) ** RATIO
    assert sliding_surface(e, ed, c1, c2, alpha, RATIO) == pytest.approx(s, rel=1e-14, abs=1e-300)


def test_surface_numbers():
    # e = 0.01, e' = -0.2: 0.01 + 1120 * 0.001 - 25 * 0.2^(9/7)
    expected = 0.01 + 1.12 - 25.0 * math.exp(9 / 7 * math.log(0.2))
    assert sliding_surface(0.01, -0.2, 1120.0, 25.0, 1.5, RATIO) == pytest.approx(expected, rel=1e-14)
    assert expected == pytest.approx(-2.0269, abs=1e-4)  # 0.2^(9/7) = 0.12627 by hand


@pytest.mark.parametrize("e", [0.0, 1e-9, -3e-4, 0.02, -0.7])
@pytest.mark.parametrize("ed", [0.0, 2e-9, -5e-3, 0.4, -1.3])
def test_surface_terms_match_the_separate_functions(e: float, ed: float) -> None:
    from arm_controller.controllers.blocks.sliding_surface import (
        o1,
        o2,
        o2_inverse_times,
        sliding_surface,
        surface_terms,
    )

    c1, c2, alpha, ratio = 1120.0, 25.0, 1.5, 9 / 7
    s, term, o2_value = surface_terms(e, ed, c1, c2, alpha, ratio)
    assert s == pytest.approx(sliding_surface(e, ed, c1, c2, alpha, ratio), rel=1e-12, abs=1e-300)
    assert term == pytest.approx(o2_inverse_times(ed, c2, ratio) * (1.0 + o1(e, c1, alpha)), rel=1e-12, abs=1e-300)
    assert o2_value == pytest.approx(o2(ed, c2, ratio), rel=1e-12, abs=1e-300)
