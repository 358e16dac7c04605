"""Reference trajectories of the paper's Section 4.1, with analytic derivatives.

A reference is a class with ``sample(t) -> ReferenceSample``; register a new one with
``@register("name")`` and it is selectable by name everywhere (CLI, nodes, config).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol


class ReferenceSample(NamedTuple):
    """qd, qd', qd'' at one instant (each a per-joint pair)."""

    position: tuple[float, float]
    velocity: tuple[float, float]
    acceleration: tuple[float, float]


class Reference(Protocol):
    def sample(self, t: float) -> ReferenceSample: ...


TRAJECTORIES: dict[str, Callable[[], Reference]] = {}


def register(name: str) -> Callable[[type], type]:
    def add(cls: type) -> type:
        TRAJECTORIES[name] = cls
        return cls

    return add


def make_reference(name: str) -> Reference:
    """The reference called ``name``; ValueError lists the known names."""
    try:
        return TRAJECTORIES[name]()
    except KeyError:
        raise ValueError(
            f"unknown trajectory {name!r}; expected one of {', '.join(TRAJECTORIES)}"
        ) from None


@register("periodic")
class PeriodicReference:
    """qd = [0.5 sin t, 0.5 cos t] (Section 4.1)."""

    def sample(self, t: float) -> ReferenceSample:
        s, c = 0.5 * math.sin(t), 0.5 * math.cos(t)
        return ReferenceSample((s, c), (c, -s), (-s, -c))


def sinc_derivatives(x: float) -> tuple[float, float, float]:
    """f(x) = sin(x)/x and its first two derivatives, exact at and near x = 0.

    Near 0 the closed forms cancel catastrophically (f'' has an error ~ eps/x^3), so
    |x| < 0.5 uses the Taylor series f = sum (-1)^n x^2n / (2n+1)!, summed to 1e-17.
    """
    if abs(x) < 0.5:
        x2 = x * x
        f, d1, d2 = 1.0, 0.0, 0.0
        coeff = 1.0  # (-1)^n / (2n+1)!
        power = 1.0  # x^(2n-2)
        for n in range(1, 10):
            coeff *= -1.0 / ((2 * n) * (2 * n + 1))
            d2 += coeff * (2 * n) * (2 * n - 1) * power
            d1 += coeff * (2 * n) * power * x
            f += coeff * power * x2
            power *= x2
        return f, d1, d2
    s, c = math.sin(x), math.cos(x)
    return s / x, (x * c - s) / (x * x), ((2.0 - x * x) * s - 2.0 * x * c) / (x * x * x)


@register("aperiodic")
class AperiodicReference:
    """qd1 = 0.5 sin(pi t)/(pi t), qd2 = 0.3 sin(pi t)/(pi t), with qd(0) = [0.5, 0.3]."""

    amplitude = (0.5, 0.3)

    def sample(self, t: float) -> ReferenceSample:
        f, d1, d2 = sinc_derivatives(math.pi * t)
        a1, a2 = self.amplitude
        w, w2 = math.pi, math.pi * math.pi  # chain rule: d/dt = pi d/dx
        return ReferenceSample((a1 * f, a2 * f), (a1 * w * d1, a2 * w * d1), (a1 * w2 * d2, a2 * w2 * d2))
