"""Tracking metrics of the paper's Section 4.2 (Tables 2 and 3).

- Position RMSE per joint over all samples: q - qd.
- Velocity RMSE per joint: LPF(v) - qd', where v is the reported (backward-difference)
  velocity and LPF the first-order low-pass 1/(tau s + 1), tau = 0.2 s, applied for the
  score only (it is never fed back). The filter is discretised step-invariantly,
  y_k = y_{k-1} + (1 - exp(-dt/tau)) (x_k - y_{k-1}), with y_0 = x_0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import accumulate

import numpy as np
import numpy.typing as npt

from arm_controller.result import RunResult

FloatArray = npt.NDArray[np.float64]
PAPER_FILTER_TAU = 0.2


@dataclass(frozen=True)
class Scores:
    """Per-joint RMSE: position [rad] and low-pass-filtered velocity [rad/s], one value per joint."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]

    def as_dict(self) -> dict[str, list[float]]:
        """``{"position": [J1, J2], "velocity": [J1, J2]}`` (JSON-ready)."""
        return {"position": list(self.position), "velocity": list(self.velocity)}


def filter_coefficients(dt: float, tau: float = PAPER_FILTER_TAU) -> tuple[float, float]:
    """``(gain, keep)`` of :func:`lowpass`: y_k = keep y_{k-1} + gain x_k."""
    if not (dt > 0.0 and tau > 0.0):
        raise ValueError(f"dt and tau must be > 0, got dt={dt!r}, tau={tau!r}")
    gain = 1.0 - math.exp(-dt / tau)
    return gain, 1.0 - gain


def sample_spacing(time: npt.ArrayLike) -> float:
    """dt of uniformly sampled ``time``, as :func:`score` takes it (t_1 - t_0)."""
    t = np.asarray(time, dtype=float)
    return float(t[1] - t[0])


def lowpass(x: npt.ArrayLike, dt: float, tau: float = PAPER_FILTER_TAU) -> FloatArray:
    """First-order low-pass of each column of ``x`` (samples along axis 0)."""
    data = np.asarray(x, dtype=float)
    gain, keep = filter_coefficients(dt, tau)
    out = np.empty_like(data)
    if data.shape[0] == 0:
        return out
    columns = data.reshape(data.shape[0], -1).T
    flat = out.reshape(out.shape[0], -1)

    def step(y: float, x: float) -> float:
        return keep * y + gain * x

    for j, column in enumerate(columns):
        values = column.tolist()
        # y_0 = x_0, then y_k = keep y_{k-1} + gain x_k: a scan, one column at a time.
        flat[:, j] = np.fromiter(accumulate(values, step), dtype=float, count=len(values))
    return out


def rmse(error: npt.ArrayLike) -> tuple[float, ...]:
    """Root mean square of each column."""
    e = np.asarray(error, dtype=float)
    return tuple(float(v) for v in np.sqrt(np.mean(e * e, axis=0)))


def score(
    time: npt.ArrayLike,
    position: npt.ArrayLike,
    velocity: npt.ArrayLike,
    reference_position: npt.ArrayLike,
    reference_velocity: npt.ArrayLike,
    tau: float = PAPER_FILTER_TAU,
) -> Scores:
    """Tables 2/3 metrics of one run sampled at uniform ``time`` (N) with (N, joints) arrays."""
    t = np.asarray(time, dtype=float)
    if t.shape[0] < 2:
        raise ValueError("need at least two samples to score a run")
    dt = sample_spacing(t)
    q = np.asarray(position, dtype=float)
    pos = rmse(q - np.asarray(reference_position, dtype=float))
    vel = rmse(lowpass(velocity, dt, tau) - np.asarray(reference_velocity, dtype=float))
    return Scores(pos, vel)


def score_run(run: RunResult) -> Scores:
    """RMSE of a run (position and low-passed velocity, per joint), from any engine or a bag."""
    s = run.signals
    return score(run.time, s["position"], s["velocity"], s["reference_position"], s["reference_velocity"])
