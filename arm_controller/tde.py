"""Time delay estimator, paper Eqs. 39-43.

The lumped uncertainty Delta = q'' - (M0^-1 U + F + N) (Eq. 39) changes little over a
short delay L (Eq. 40), so it is estimated from the samples L steps back (Eq. 41):

    Delta_hat_k = a(t_{k-L}) - g_{k-L},     g_j = M0^-1 U_j + F_j + N_hat_j

with U_j the commanded torque (before backlash) and a the measured acceleration.
``alignment`` chooses which measured acceleration stands for a(t_{k-L}):
- "central" (default): the second difference centred on t_{k-L}, available at step
  k-L+1 (for L = 1, the newest one). It pairs the acceleration with the input that
  produced it best.
- "backward": the backward difference taken at step k-L (a further step older), the
  most literal reading of "a(t - L)" with backward differencing.
Until enough history exists the estimate is zero (conventions.md).
"""

from __future__ import annotations

from collections import deque

Pair = tuple[float, float]
ALIGNMENTS = ("central", "backward")


class TimeDelayEstimator:
    """Ring buffers of the last L+1 measured accelerations and L model accelerations."""

    def __init__(self, delay: int = 1, alignment: str = "central") -> None:
        if delay < 1:
            raise ValueError(f"TDE delay must be >= 1 sample, got {delay}")
        if alignment not in ALIGNMENTS:
            raise ValueError(f"TDE alignment must be one of {ALIGNMENTS}, got {alignment!r}")
        self.delay = delay
        self.alignment = alignment
        self._index = 1 if alignment == "central" else 0
        self.reset()

    def reset(self) -> None:
        self._measured: deque[Pair | None] = deque(maxlen=self.delay + 1)  # a_{k-L} .. a_k
        self._model: deque[Pair] = deque(maxlen=self.delay)  # g_{k-L} .. g_{k-1}

    def estimate(self, measured: Pair | None) -> Pair:
        """Push a_k (None while unknown) and return Delta_hat_k (Eq. 42)."""
        self._measured.append(measured)
        if len(self._model) < self.delay or len(self._measured) <= self.delay:
            return 0.0, 0.0
        a = self._measured[self._index]
        if a is None:
            return 0.0, 0.0
        g = self._model[0]
        return a[0] - g[0], a[1] - g[1]

    def record(self, model_acceleration: Pair) -> None:
        """Push g_k = M0^-1 U_k + F_k + N_hat_k once U_k is known."""
        self._model.append(model_acceleration)
