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

The math is compiled functions over a ring buffer of entries ``j`` (stamp, a centred on
t_j, a backward at t_j, g_j): :func:`estimate` (sample k in, Delta_hat_k out), :func:`record`
and :func:`amend`, on the state :func:`initial` makes. With the delay in samples the ring
holds L + 1 entries and the estimate reads the oldest once it is full; with a delay in
time it holds every entry back to the newest one at or before ``t_k - delay`` and grows
when full (:class:`TimeDelayEstimator` grows it; :func:`full` says when).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from arm_sim.jit import jit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
JointValues = tuple[float, ...]  # one value per joint
ALIGNMENTS = ("central", "backward")

# Columns of the ring's integer part: the stamp and whether a central a, a backward a, g are known.
R_STAMP, R_CENTRAL, R_BACKWARD, R_MODEL = 0, 1, 2, 3


def initial(joints: int, capacity: int) -> tuple[IntArray, IntArray, FloatArray]:
    """An empty history: ``[head, size]``, the ring's flags (capacity x 4) and values (capacity x 3n)."""
    return np.zeros(2, dtype=np.int64), np.zeros((capacity, 4), dtype=np.int64), np.zeros((capacity, 3 * joints))


@jit
def wrap(i: int, capacity: int) -> int:
    """``i % capacity`` for 0 <= i < 2 capacity, every index of the ring (a compare, not a division)."""
    return i - capacity if i >= capacity else i


@jit
def forget(ring: IntArray) -> None:
    """Forget the history of a and g: Delta_hat is zero until enough of it exists again."""
    ring[0] = 0
    ring[1] = 0


@jit
def full(ring: IntArray, flags: IntArray) -> bool:
    """Whether the ring holds as many entries as it can."""
    return bool(ring[1] == flags.shape[0])


@jit
def estimate(ring: IntArray, flags: IntArray, values: FloatArray, stamp_ns: int, a: FloatArray, known: bool,
             delay: int, delay_ns: int, max_age_ns: int, central: bool, out: FloatArray) -> None:
    """Take sample k, then Delta_hat_k = a(t_{k-L}) - g_{k-L} into ``out`` (Eq. 42), zero while the history is short.

    Sample k: a_k (``known``: whether it exists yet) is the central a of entry k-1 and
    the backward a of a new entry k; a full ring drops its oldest entry (the L + 1 entries
    of a delay in samples). ``delay_ns`` > 0: the delay is a time, the entry the newest one
    at or before ``t_k - delay_ns`` (older ones are dropped), not older than ``max_age_ns``
    past it (0: no limit); else the delay is ``delay`` samples. One pass, the ring's head
    and size in locals: this sits between the measurement and the command.
    """
    n = a.shape[0]
    capacity = flags.shape[0]
    head, size = ring[0], ring[1]
    mark = 1 if known else 0
    newest = -1  # the entry whose central a is a_k
    if size > 0:
        newest = wrap(head + size - 1, capacity)
        flags[newest, R_CENTRAL] = mark
        for j in range(n):
            values[newest, j] = a[j]
    if size == capacity:
        head = wrap(head + 1, capacity)
        size -= 1
    row = wrap(head + size, capacity)
    flags[row, R_STAMP] = stamp_ns
    flags[row, R_CENTRAL] = 0
    flags[row, R_BACKWARD] = mark
    flags[row, R_MODEL] = 0
    for j in range(n):
        values[row, n + j] = a[j]
    size += 1
    if delay_ns:
        target = stamp_ns - delay_ns
        while size > 1 and flags[wrap(head + 1, capacity), R_STAMP] <= target:
            head = wrap(head + 1, capacity)
            size -= 1
        t_j = flags[head, R_STAMP]
        usable = not (t_j > target or (max_age_ns and target - t_j > max_age_ns))
    else:
        usable = size > delay
    ring[0], ring[1] = head, size
    # a_k itself when the entry is the one it completes (L = 1, central): read from ``a``, not back
    # from the ring (the same number, one store and load fewer between the measurement and U).
    fresh = central and head == newest
    if central:
        usable = usable and (known if fresh else flags[head, R_CENTRAL] != 0)
    else:
        usable = usable and flags[head, R_BACKWARD] != 0
    if usable and flags[head, R_MODEL]:
        for j in range(n):
            taken = a[j] if fresh else values[head, (0 if central else n) + j]
            out[j] = taken - values[head, 2 * n + j]
    else:
        for j in range(n):
            out[j] = 0.0


@jit
def record(ring: IntArray, flags: IntArray, values: FloatArray, g: FloatArray) -> None:
    """g_k = M0^-1 U_k + F_k + N_hat_k of the newest entry, once U_k is known."""
    n = g.shape[0]
    if ring[1] == 0:
        return
    newest = wrap(ring[0] + ring[1] - 1, flags.shape[0])
    flags[newest, R_MODEL] = 1
    for j in range(n):
        values[newest, 2 * n + j] = g[j]


@jit
def amend(ring: IntArray, flags: IntArray, values: FloatArray, change: FloatArray) -> None:
    """Add ``change`` to the newest g (when the command sent differs from U_k, e.g. clamped)."""
    n = change.shape[0]
    if ring[1] == 0:
        return
    newest = wrap(ring[0] + ring[1] - 1, flags.shape[0])
    if flags[newest, R_MODEL]:
        for j in range(n):
            values[newest, 2 * n + j] = values[newest, 2 * n + j] + change[j]


def check(delay: int, alignment: str) -> None:
    """A ValueError for a delay under one sample or an unknown alignment."""
    if delay < 1:
        raise ValueError(f"TDE delay must be >= 1 sample, got {delay}")
    if alignment not in ALIGNMENTS:
        raise ValueError(f"TDE alignment must be one of {ALIGNMENTS}, got {alignment!r}")


def delay_times(seconds: float, max_age: float) -> tuple[int, int]:
    """The delay and the maximum age in ns; a ValueError unless both are finite and >= 0."""
    if not (math.isfinite(seconds) and seconds >= 0.0 and math.isfinite(max_age) and max_age >= 0.0):
        raise ValueError(f"TDE delay time and max age must be finite and >= 0, got {seconds}, {max_age}")
    return round(seconds * 1e9), round(max_age * 1e9)


def grown(state: tuple[IntArray, IntArray, FloatArray]) -> tuple[IntArray, IntArray, FloatArray]:
    """The history in a ring twice as large, oldest entry first."""
    ring, flags, values = state
    capacity = flags.shape[0]
    order = (ring[0] + np.arange(ring[1])) % capacity
    new = np.zeros((2 * capacity, 4), dtype=np.int64), np.zeros((2 * capacity, values.shape[1]))
    new[0][:ring[1]] = flags[order]
    new[1][:ring[1]] = values[order]
    return np.array([0, ring[1]], dtype=np.int64), new[0], new[1]


class TimeDelayEstimator:
    """The estimator's history for Python callers (see the module docstring)."""

    def __init__(self, delay: int = 1, alignment: str = "central", delay_time: float = 0.0, joints: int = 2) -> None:
        check(delay, alignment)
        self.delay = delay
        self.alignment = alignment
        self.joints = joints
        self._central = alignment == "central"
        self.delay_ns = 0
        self.max_age_ns = 0
        self.use_delay_time(delay_time)

    def use_delay_time(self, seconds: float, max_age: float = 0.0) -> None:
        """Define the delay in time (``seconds`` > 0) or in samples (0); clears the history.

        ``max_age`` > 0: a sample older than ``t_k - seconds - max_age`` is stale and not used.
        """
        self.delay_ns, self.max_age_ns = delay_times(seconds, max_age)
        self._state = initial(self.joints, 16 if self.delay_ns else self.delay + 1)

    def reset(self) -> None:
        """Forget the history of a and g: Delta_hat is zero until enough of it exists again."""
        forget(self._state[0])

    def estimate(self, measured: JointValues | None, stamp_ns: int | None = None) -> JointValues:
        """Push a_k (None while unknown) and return Delta_hat_k (Eq. 42).

        ``stamp_ns`` (the stamp of sample k) is needed when the delay is a time.
        """
        if stamp_ns is None:
            if self.delay_ns:
                raise ValueError("a TDE with a delay in time needs the stamp of each sample")
            stamp_ns = 0
        if self.delay_ns and full(self._state[0], self._state[1]):
            self._state = grown(self._state)
        a = np.zeros(self.joints) if measured is None else np.asarray(measured, dtype=float)
        out = np.empty(self.joints)
        estimate(*self._state, stamp_ns, a, measured is not None, self.delay, self.delay_ns, self.max_age_ns,
                 self._central, out)
        return tuple(out.tolist())  # type: ignore[return-value]

    def record(self, model_acceleration: JointValues) -> None:
        """Push g_k = M0^-1 U_k + F_k + N_hat_k once U_k is known."""
        record(*self._state, np.asarray(model_acceleration, dtype=float))

    def amend(self, change: JointValues) -> None:
        """Add ``change`` to the newest g (when the command sent differs from U_k, e.g. clamped)."""
        amend(*self._state, np.asarray(change, dtype=float))
