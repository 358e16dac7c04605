"""Velocity and acceleration from sampled position by backward differences (Section 4.2).

    v_k = (q_k - q_{k-1}) / dt_k,    a_k = (v_k - v_{k-1}) / dt_k

dt_k comes from the stamps of consecutive samples, so a real-time source with jitter
works too. a_k is centred on t_{k-1}: it is the measured acceleration of the previous
sample. Before a previous sample exists the velocity is the configured initial guess
(the paper is silent; the default is the reference velocity, as the arm starts on the
reference) and the acceleration is unknown (None) until two true differences exist.
"""

from __future__ import annotations

Pair = tuple[float, float]


class BackwardDifference:
    """v_k and a_k of both joints from sampled positions (see the module docstring)."""

    __slots__ = ("_count", "_q", "_stamp_ns", "_v")

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget every sample: the next one is the first again."""
        self._count = 0
        self._stamp_ns = 0
        self._q: Pair = (0.0, 0.0)
        self._v: Pair = (0.0, 0.0)

    def update(self, stamp_ns: int, q: Pair, initial_velocity: Pair) -> tuple[float, Pair, Pair | None]:
        """Take sample ``q`` at ``stamp_ns``; return ``(dt, v_k, a_k or None)``.

        dt is 0 for the first sample. A stamp not after the previous one is a ValueError.
        """
        count = self._count
        if count == 0:
            dt, v, a = 0.0, initial_velocity, None
        else:
            if stamp_ns <= self._stamp_ns:
                raise ValueError(f"stamp {stamp_ns} ns is not after the previous {self._stamp_ns} ns")
            dt = (stamp_ns - self._stamp_ns) * 1e-9
            inv = 1.0 / dt
            v = ((q[0] - self._q[0]) * inv, (q[1] - self._q[1]) * inv)
            a = ((v[0] - self._v[0]) * inv, (v[1] - self._v[1]) * inv) if count >= 2 else None
        self._count = count + 1
        self._stamp_ns = stamp_ns
        self._q = q
        self._v = v
        return dt, v, a
