"""Payload torque Up(t) on the left-hand side of the dynamics (paper Section 4.1).

The paper's payload is Up = [0.5 sin t, 0.3 sin t] N m. A payload is a kind
(:data:`NONE`, :data:`SINUSOIDAL`, :data:`SWITCHED`) and four numbers, evaluated by
:func:`payload_torque` (compiled, the plant's and the batch engine's); the classes wrap
it for Python callers: :class:`SinusoidalPayload` is the paper's, and
:class:`SwitchedPayload` switches a constant-mass payload on at grasp and off at release
(a pick-and-place cycle after the paper's Fig. 2).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit

FloatArray = npt.NDArray[np.float64]

NONE, SINUSOIDAL, SWITCHED = 0, 1, 2
# Per joint a value (sinusoidal: amplitude; switched: torque), then two numbers
# (sinusoidal: frequency, 0; switched: grasp, release). The paper's arm: a1, a2, frequency, 0.
N_PARAMETERS = 4  # of the paper's two joints


@jit
def parameter_count(joints: int) -> int:
    """How many numbers a payload of ``joints`` joints is."""
    return joints + 2


@jit
def payload_torque(kind: int, p: FloatArray, t: float) -> tuple[float, float]:
    """Up(t) of two joints: ``a sin(frequency t)``, or the constant pair while ``grasp <= t < release``, or zero."""
    if kind == SINUSOIDAL:
        s = math.sin(p[2] * t)
        return p[0] * s, p[1] * s
    if kind == SWITCHED and p[2] <= t < p[3]:
        return p[0], p[1]
    return 0.0, 0.0


@jit
def payload_joint(kind: int, p: FloatArray, t: float, joint: int, joints: int) -> float:
    """Up(t) of one joint of ``joints`` (:func:`payload_torque`'s formulas, any number of joints)."""
    if kind == SINUSOIDAL:
        return p[joint] * math.sin(p[joints] * t)  # type: ignore[no-any-return]
    if kind == SWITCHED and p[joints] <= t < p[joints + 1]:
        return p[joint]  # type: ignore[no-any-return]
    return 0.0


class Payload:
    """A payload torque Up(t) per joint: ``kind`` and ``parameters`` for :func:`payload_torque`."""

    kind = NONE

    def __init__(self, parameters: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.parameters: FloatArray = np.array(parameters, dtype=float)
        self.joints = len(parameters) - 2

    def torque(self, t: float) -> tuple[float, ...]:
        """Up at time ``t`` [N m], one value per joint."""
        if self.joints == 2:
            return payload_torque(self.kind, self.parameters, t)  # type: ignore[no-any-return]
        return tuple(payload_joint(self.kind, self.parameters, t, j, self.joints) for j in range(self.joints))


class NoPayload(Payload):
    """No payload (``enable_payload`` false)."""

    def __init__(self, joints: int = 2) -> None:
        super().__init__((0.0,) * parameter_count(joints))


class SinusoidalPayload(Payload):
    """Up = scale * amplitude * sin(frequency * t)."""

    kind = SINUSOIDAL

    def __init__(
        self, amplitude: tuple[float, ...], frequency: float = 1.0, scale: float = 1.0
    ) -> None:
        super().__init__((*(scale * a for a in amplitude), frequency, 0.0))


class SwitchedPayload(Payload):
    """A constant torque per joint applied only while ``grasp <= t < release``."""

    kind = SWITCHED

    def __init__(self, torque: tuple[float, ...], grasp: float, release: float) -> None:
        super().__init__((*torque, grasp, release))
