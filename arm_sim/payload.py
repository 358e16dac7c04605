"""Payload torque Up(t) on the left-hand side of the dynamics (paper Section 4.1).

The paper's payload is Up = [0.5 sin t, 0.3 sin t] N m. A payload is any object with
``torque(t) -> (Up1, Up2)``; :class:`SinusoidalPayload` is the paper's, and
:class:`SwitchedPayload` switches a constant-mass payload on at grasp and off at
release (a pick-and-place cycle after the paper's Fig. 2).
"""

from __future__ import annotations

import math
from typing import Protocol


class Payload(Protocol):
    """A payload torque Up(t) per joint."""

    def torque(self, t: float) -> tuple[float, float]:
        """Up at time ``t`` [N m]."""
        ...


class NoPayload:
    """No payload (``enable_payload`` false)."""

    def torque(self, t: float) -> tuple[float, float]:
        """Zero at every ``t``."""
        return 0.0, 0.0


class SinusoidalPayload:
    """Up = scale * amplitude * sin(frequency * t)."""

    def __init__(
        self, amplitude: tuple[float, float], frequency: float = 1.0, scale: float = 1.0
    ) -> None:
        self.a1 = scale * amplitude[0]
        self.a2 = scale * amplitude[1]
        self.frequency = frequency

    def torque(self, t: float) -> tuple[float, float]:
        """Up(t) = a sin(frequency t) per joint."""
        s = math.sin(self.frequency * t)
        return self.a1 * s, self.a2 * s


class SwitchedPayload:
    """A constant torque pair applied only while ``grasp <= t < release``."""

    def __init__(self, torque: tuple[float, float], grasp: float, release: float) -> None:
        self._torque = torque
        self.grasp = grasp
        self.release = release

    def torque(self, t: float) -> tuple[float, float]:
        """The torque pair between grasp and release, zero outside."""
        return self._torque if self.grasp <= t < self.release else (0.0, 0.0)
