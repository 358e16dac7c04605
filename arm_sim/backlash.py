"""Actuator backlash, paper Eq. 12 and Fig. 4: a play (hysteresis) operator on the torque.

With slope 1 and band width ``b`` the output V follows the input U only once U has moved
more than b/2 past it; inside the band V holds:

    V_k = max(U_k - b/2, min(U_k + b/2, V_{k-1})),   V_{-1} = initial (0 by default).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit

FloatArray = npt.NDArray[np.float64]


@jit
def play(command: float, half_width: float, previous: float) -> float:
    """One joint, one sample: ``max(U - b/2, min(U + b/2, V_prev))`` (Python's min/max choices on ties and NaN)."""
    hi = command + half_width
    inner = previous if previous < hi else hi
    lo = command - half_width
    return inner if inner > lo else lo


@jit
def play_joints(command: FloatArray, half_width: float, output: FloatArray) -> None:
    """Every joint: ``output`` (V_{k-1}) becomes V_k for ``command`` (U_k)."""
    for j in range(output.shape[0]):
        output[j] = play(command[j], half_width, output[j])


class Backlash:
    """Play operator per joint. ``width = 0`` makes it the identity."""

    __slots__ = ("half_width", "initial", "output")

    def __init__(self, width: float, joints: int = 2, initial: float = 0.0) -> None:
        if not width >= 0.0:
            raise ValueError(f"backlash width must be >= 0, got {width!r}")
        self.half_width = 0.5 * width
        self.initial = initial
        self.output = np.full(joints, float(initial))

    def reset(self) -> None:
        """Back to the initial output on every joint."""
        self.output[:] = self.initial

    def __call__(self, command: npt.ArrayLike) -> tuple[float, ...]:
        """Advance one sample: the torque the joints receive for ``command``."""
        play_joints(np.asarray(command, dtype=float), self.half_width, self.output)
        return tuple(self.output.tolist())
