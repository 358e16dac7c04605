"""Velocity and acceleration from sampled position by backward differences (Section 4.2).

    v_k = (q_k - q_{k-1}) / dt_k,    a_k = (v_k - v_{k-1}) / dt_k

dt_k comes from the stamps of consecutive samples, so a real-time source with jitter
works too. a_k is centred on t_{k-1}: it is the measured acceleration of the previous
sample. Before a previous sample exists the velocity is the configured initial guess
(the paper is silent; the default is the reference velocity, as the arm starts on the
reference) and the acceleration is unknown until two true differences exist.

:func:`difference` is the math (compiled, over joint vectors), on a state of two arrays
made by :func:`initial`; :class:`BackwardDifference` holds that state for Python callers.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
JointValues = tuple[float, ...]  # one value per joint


def initial(joints: int) -> tuple[IntArray, FloatArray]:
    """The state before the first sample: ``[count, stamp]`` and ``[q_{k-1}, v_{k-1}]``."""
    return np.zeros(2, dtype=np.int64), np.zeros(2 * joints)


@jit
def forget(counts: IntArray) -> None:
    """The next sample is the first again."""
    counts[0] = 0
    counts[1] = 0


@jit
def difference(counts: IntArray, last: FloatArray, stamp_ns: int, q: FloatArray, guess: FloatArray,
               use_guess: bool, v: FloatArray, a: FloatArray) -> tuple[float, bool]:
    """Take sample ``q`` at ``stamp_ns``: v_k into ``v``, a_k into ``a``; return ``(dt, a_k known)``.

    dt is 0 for the first sample (v = ``guess`` if ``use_guess``, else 0). A stamp not
    after the previous one returns dt = -1 and changes nothing (the caller raises).
    """
    n = q.shape[0]
    count = counts[0]
    known = False
    if count == 0:
        dt = 0.0
        for j in range(n):
            v[j] = guess[j] if use_guess else 0.0
    else:
        if stamp_ns <= counts[1]:
            return -1.0, False
        dt = (stamp_ns - counts[1]) * 1e-9
        inv = 1.0 / dt
        for j in range(n):
            v[j] = (q[j] - last[j]) * inv
        if count >= 2:
            known = True
            for j in range(n):
                a[j] = (v[j] - last[n + j]) * inv
    counts[0] = count + 1
    counts[1] = stamp_ns
    for j in range(n):
        last[j] = q[j]
        last[n + j] = v[j]
    return dt, known


class BackwardDifference:
    """v_k and a_k of every joint from sampled positions (see the module docstring)."""

    __slots__ = ("_counts", "_last", "joints")

    def __init__(self, joints: int = 2) -> None:
        self.joints = joints
        self._counts, self._last = initial(joints)

    def reset(self) -> None:
        """Forget every sample: the next one is the first again."""
        forget(self._counts)

    def update(self, stamp_ns: int, q: JointValues,
               initial_velocity: JointValues) -> tuple[float, JointValues, JointValues | None]:
        """Take sample ``q`` at ``stamp_ns``; return ``(dt, v_k, a_k or None)``.

        dt is 0 for the first sample. A stamp not after the previous one is a ValueError.
        """
        v, a = np.empty(self.joints), np.empty(self.joints)
        dt, known = difference(self._counts, self._last, stamp_ns, np.asarray(q, dtype=float),
                               np.asarray(initial_velocity, dtype=float), True, v, a)
        if dt < 0.0:
            raise ValueError(f"stamp {stamp_ns} ns is not after the previous {self._counts[1]} ns")
        return dt, tuple(v.tolist()), tuple(a.tolist()) if known else None  # type: ignore[return-value]
