"""Actuator backlash, paper Eq. 12 and Fig. 4: a play (hysteresis) operator on the torque.

With slope 1 and band width ``b`` the output V follows the input U only once U has moved
more than b/2 past it; inside the band V holds:

    V_k = max(U_k - b/2, min(U_k + b/2, V_{k-1})),   V_{-1} = initial (0 by default).
"""

from __future__ import annotations


class Backlash:
    """Play operator per joint. ``width = 0`` makes it the identity."""

    __slots__ = ("half_width", "initial", "output")

    def __init__(self, width: float, joints: int = 2, initial: float = 0.0) -> None:
        if not width >= 0.0:
            raise ValueError(f"backlash width must be >= 0, got {width!r}")
        self.half_width = 0.5 * width
        self.initial = initial
        self.output = [initial] * joints

    def reset(self) -> None:
        """Back to the initial output on every joint."""
        self.output = [self.initial] * len(self.output)

    def __call__(self, command: tuple[float, float]) -> tuple[float, float]:
        """Advance one sample: the torque the joints receive for ``command``."""
        hw = self.half_width
        out = self.output
        v1 = max(command[0] - hw, min(command[0] + hw, out[0]))
        v2 = max(command[1] - hw, min(command[1] + hw, out[1]))
        out[0] = v1
        out[1] = v2
        return v1, v2
