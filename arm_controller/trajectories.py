"""Reference trajectories of the paper's Section 4.1, with analytic derivatives.

A reference is a class with ``sample(t) -> ReferenceSample``; register a new one with
``@register("name")`` and it is selectable by name everywhere (CLI, nodes, config).
It may also have ``table(steps, dt_ns)``: every sample at ``t = k dt_ns 1e-9`` at once, as a
(steps, 3, joints) array holding exactly what ``sample`` gives (the engines that run a
whole run at once take it: the periodic and aperiodic references compute it compiled,
100,000 samples in milliseconds instead of half a second).
The class is built with no argument for the paper's two joints and with the number of
joints for another arm (``cls(joints)``). The paper gives two joints' formulas; joint j
of a longer arm takes paper joint ``j mod 2``'s (the periodic reference with the sign
``(-1)^(j // 2)``: its phase advances by pi/2 per joint), see docs/arms.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit

FloatArray = npt.NDArray[np.float64]


class ReferenceSample(NamedTuple):
    """qd, qd', qd'' at one instant (each one value per joint)."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]


PAPER_JOINTS = 2


class Reference(Protocol):
    """A reference trajectory: anything with ``sample(t)``."""

    def sample(self, t: float) -> ReferenceSample:
        """qd, qd', qd'' at time ``t`` [s]."""
        ...


TRAJECTORIES: dict[str, Callable[[], Reference]] = {}


def register(name: str) -> Callable[[type], type]:
    """Class decorator: make the reference selectable as ``name`` (:data:`TRAJECTORIES`)."""
    def add(cls: type) -> type:
        TRAJECTORIES[name] = cls
        return cls

    return add


def make_reference(name: str, joints: int = PAPER_JOINTS) -> Reference:
    """The reference called ``name`` for ``joints`` joints; ValueError lists the known names."""
    try:
        cls = TRAJECTORIES[name]
    except KeyError:
        raise ValueError(
            f"unknown trajectory {name!r}; expected one of {', '.join(TRAJECTORIES)}"
        ) from None
    return cls() if joints == PAPER_JOINTS else cls(joints)  # type: ignore[call-arg]


def _extended(pair: tuple[float, float], joints: int) -> tuple[float, ...]:
    """Joint j takes ``pair[j % 2]``: the paper's two joints, extended (the periodic reference
    also flips the sign of every other pair: :func:`periodic_at`)."""
    if joints == PAPER_JOINTS:
        return pair
    return tuple(pair[j % 2] for j in range(joints))


@register("periodic")
class PeriodicReference:
    """qd = [0.5 sin t, 0.5 cos t] (Section 4.1); joint j: 0.5 sin(t + j pi/2)."""

    def __init__(self, joints: int = PAPER_JOINTS) -> None:
        self.joints = joints

    def sample(self, t: float) -> ReferenceSample:
        """qd, qd', qd'' at time ``t`` [s] (:func:`periodic_at`)."""
        out = np.empty((3, self.joints))
        periodic_at(t, out)
        return _sample(out)

    def table(self, steps: int, dt_ns: int) -> FloatArray:
        """Every sample of ``steps`` at ``k dt_ns`` ns, as :meth:`sample` gives them (:func:`periodic_table`)."""
        return periodic_table(steps, dt_ns, self.joints)  # type: ignore[no-any-return]


def _sample(rows: FloatArray) -> ReferenceSample:
    """The ReferenceSample of rows qd, qd', qd'' (3 x joints)."""
    q, v, a = rows.tolist()
    return ReferenceSample(tuple(q), tuple(v), tuple(a))


@jit
def periodic_at(t: float, out: FloatArray) -> None:
    """qd = 0.5 sin t, 0.5 cos t (joint j of a longer arm: paper joint j mod 2, the sign (-1)^(j // 2)),
    qd' and qd'' into ``out`` (3 x joints)."""
    s, c = 0.5 * math.sin(t), 0.5 * math.cos(t)
    for j in range(out.shape[1]):
        q, v, a = (s, c, -s) if j % 2 == 0 else (c, -s, -c)
        if (j // 2) % 2:
            q, v, a = -q, -v, -a
        out[0, j], out[1, j], out[2, j] = q, v, a


@jit
def periodic_table(steps: int, dt_ns: int, joints: int) -> FloatArray:
    """:func:`periodic_at` at ``t = k dt_ns 1e-9`` for k < ``steps``, (steps, 3, joints)."""
    out = np.empty((steps, 3, joints))
    for k in range(steps):
        periodic_at(k * dt_ns * 1e-9, out[k])
    return out


@jit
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

    def __init__(self, joints: int = PAPER_JOINTS) -> None:
        self.amplitudes = _extended(self.amplitude, joints)
        self._amplitudes = np.array(self.amplitudes, dtype=float)

    def sample(self, t: float) -> ReferenceSample:
        """qd, qd', qd'' at time ``t`` [s] (:func:`aperiodic_at`; the sinc's derivatives exact at t = 0)."""
        out = np.empty((3, len(self.amplitudes)))
        aperiodic_at(t, self._amplitudes, out)
        return _sample(out)

    def table(self, steps: int, dt_ns: int) -> FloatArray:
        """Every sample of ``steps`` at ``k dt_ns`` ns, as :meth:`sample` gives them (:func:`aperiodic_table`)."""
        return aperiodic_table(steps, dt_ns, self._amplitudes)  # type: ignore[no-any-return]


@jit
def aperiodic_at(t: float, amplitudes: FloatArray, out: FloatArray) -> None:
    """qd = amplitude sin(pi t)/(pi t) per joint, qd' and qd'' (chain rule: d/dt = pi d/dx) into ``out``."""
    f, d1, d2 = sinc_derivatives(math.pi * t)
    w, w2 = math.pi, math.pi * math.pi
    for j in range(amplitudes.shape[0]):
        x = amplitudes[j]
        out[0, j], out[1, j], out[2, j] = x * f, x * w * d1, x * w2 * d2


@jit
def aperiodic_table(steps: int, dt_ns: int, amplitudes: FloatArray) -> FloatArray:
    """:func:`aperiodic_at` at ``t = k dt_ns 1e-9`` for k < ``steps``, (steps, 3, joints)."""
    out = np.empty((steps, 3, amplitudes.shape[0]))
    for k in range(steps):
        aperiodic_at(k * dt_ns * 1e-9, amplitudes, out[k])
    return out


def minimum_jerk(t: float, t0: float, t1: float, a: float, b: float) -> tuple[float, float, float]:
    """Position, velocity, acceleration of the minimum-jerk move a -> b over [t0, t1],
    x = a + (b - a)(10 u^3 - 15 u^4 + 6 u^5), u = (t - t0)/(t1 - t0); at rest outside."""
    if t <= t0:
        return a, 0.0, 0.0
    if t >= t1:
        return b, 0.0, 0.0
    T = t1 - t0
    u = (t - t0) / T
    d = b - a
    u2 = u * u
    return (a + d * u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
            d * 30.0 * u2 * (1.0 - 2.0 * u + u2) / T,
            d * 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (T * T))


@register("pick_and_place")
class PickAndPlaceReference:
    """A pick-and-place cycle after the paper's Fig. 2 (not in the paper's Section 4).

    At rest on ``pick`` until ``carry[0]``, a minimum-jerk move to ``place`` over
    ``carry``, at rest, a minimum-jerk move back over ``back``, at rest after it. The
    payload is grasped at ``grasp`` (at rest on the pick pose) and released at
    ``release`` (at rest on the place pose): the plant's ``payload_mode: switched``
    with ``payload_grasp``/``payload_release`` set to these times.
    """

    pick = (-0.4, 0.5)  # rad
    place = (0.4, -0.3)  # rad
    grasp = 1.0  # s
    carry = (1.5, 4.5)  # s
    release = 5.5  # s
    back = (6.0, 9.0)  # s

    def __init__(self, joints: int = PAPER_JOINTS) -> None:
        self.poses = _extended(self.pick, joints), _extended(self.place, joints)

    def sample(self, t: float) -> ReferenceSample:
        """qd, qd', qd'' at time ``t`` [s]: the carry move before ``back[0]``, the move back after."""
        pick, place = self.poses
        if t < self.back[0]:
            (t0, t1), a, b = self.carry, pick, place
        else:
            (t0, t1), a, b = self.back, place, pick
        moves = [minimum_jerk(t, t0, t1, a[j], b[j]) for j in range(len(a))]
        return ReferenceSample(tuple(m[0] for m in moves), tuple(m[1] for m in moves), tuple(m[2] for m in moves))
