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
Until enough history exists the estimate is zero (docs/paper-conventions.md).

The delay is L samples (``delay``, the lockstep default) or, with ``delay_time`` > 0, a
time: the estimate then uses the newest sample taken at or before ``t_k - delay_time``
(stamps in integer ns), so it stays right when samples come late, irregularly or not at
all. With regular stamps and ``delay_time = L dt`` both modes give bit-identical
estimates. A history older than the delay by more than ``max_age`` is not used: the
estimate is zero until fresh history exists (the controller node also resets the
estimator after a gap in the samples).
"""

from __future__ import annotations

import math
from collections import deque

Pair = tuple[float, float]
ALIGNMENTS = ("central", "backward")


class TimeDelayEstimator:
    """Ring buffers of the last L+1 measured accelerations and L model accelerations."""

    def __init__(self, delay: int = 1, alignment: str = "central", delay_time: float = 0.0) -> None:
        if delay < 1:
            raise ValueError(f"TDE delay must be >= 1 sample, got {delay}")
        if alignment not in ALIGNMENTS:
            raise ValueError(f"TDE alignment must be one of {ALIGNMENTS}, got {alignment!r}")
        self.delay = delay
        self.alignment = alignment
        self._index = 1 if alignment == "central" else 0
        self.delay_ns = 0
        self.max_age_ns = 0
        self.use_delay_time(delay_time)

    def use_delay_time(self, seconds: float, max_age: float = 0.0) -> None:
        """Define the delay in time (``seconds`` > 0) or in samples (0); clears the history.

        ``max_age`` > 0: a sample older than ``t_k - seconds - max_age`` is stale and not used.
        """
        if not (math.isfinite(seconds) and seconds >= 0.0 and math.isfinite(max_age) and max_age >= 0.0):
            raise ValueError(f"TDE delay time and max age must be finite and >= 0, got {seconds}, {max_age}")
        self.delay_ns = round(seconds * 1e9)
        self.max_age_ns = round(max_age * 1e9)
        self.reset()

    def reset(self) -> None:
        """Forget the history of a and g: Delta_hat is zero until enough of it exists again."""
        self._measured: deque[Pair | None] = deque(maxlen=self.delay + 1)  # a_{k-L} .. a_k
        self._model: deque[Pair] = deque(maxlen=self.delay)  # g_{k-L} .. g_{k-1}
        # Time mode: [t_j, a centred on t_j, a backward at t_j, g_j], oldest first.
        self._history: deque[list[object]] = deque()

    def estimate(self, measured: Pair | None, stamp_ns: int | None = None) -> Pair:
        """Push a_k (None while unknown) and return Delta_hat_k (Eq. 42).

        ``stamp_ns`` (the stamp of sample k) is needed when the delay is a time.
        """
        if self.delay_ns:
            return self._estimate_timed(measured, stamp_ns)
        self._measured.append(measured)
        if len(self._model) < self.delay or len(self._measured) <= self.delay:
            return 0.0, 0.0
        a = self._measured[self._index]
        if a is None:
            return 0.0, 0.0
        g = self._model[0]
        return a[0] - g[0], a[1] - g[1]

    def _estimate_timed(self, measured: Pair | None, stamp_ns: int | None) -> Pair:
        if stamp_ns is None:
            raise ValueError("a TDE with a delay in time needs the stamp of each sample")
        history = self._history
        if history:
            history[-1][1] = measured  # a_k is the second difference centred on t_{k-1}
        history.append([stamp_ns, None, measured, None])
        target = stamp_ns - self.delay_ns
        # Keep the newest entry at or before the target as the oldest one (targets only grow).
        while len(history) > 1 and history[1][0] <= target:  # type: ignore[operator]
            history.popleft()
        entry = history[0]
        t_j = entry[0]
        if t_j > target or (self.max_age_ns and target - t_j > self.max_age_ns):  # type: ignore[operator]
            return 0.0, 0.0
        a = entry[1] if self._index else entry[2]
        g = entry[3]
        if a is None or g is None:
            return 0.0, 0.0
        return a[0] - g[0], a[1] - g[1]  # type: ignore[index]

    def record(self, model_acceleration: Pair) -> None:
        """Push g_k = M0^-1 U_k + F_k + N_hat_k once U_k is known."""
        if self.delay_ns:
            if self._history:
                self._history[-1][3] = model_acceleration
            return
        self._model.append(model_acceleration)

    def amend(self, change: Pair) -> None:
        """Add ``change`` to the newest g (when the command sent differs from U_k, e.g. clamped)."""
        if self.delay_ns:
            if self._history and self._history[-1][3] is not None:
                g = self._history[-1][3]
                self._history[-1][3] = (g[0] + change[0], g[1] + change[1])  # type: ignore[index]
            return
        if self._model:
            g = self._model[-1]
            self._model[-1] = (g[0] + change[0], g[1] + change[1])
