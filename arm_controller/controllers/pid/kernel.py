"""The PID law's math over n joints: U = -(P e + I int e + D e') per joint (Section 4.1).

No model terms. The integral is a rectangle sum of e_k dt_k; e' uses the backward-
difference velocity, like the other laws. :func:`step` is compiled
(:class:`~arm_controller.controllers.base.LawKernel`) and is the one code the wrapper,
the nodes and the batch engine run.
"""

from __future__ import annotations

import numpy as np

from arm_controller.controllers.base import (
    OUT_EFFORT,
    OUT_TERMS,
    OUT_VELOCITY,
    PAPER_TERMS,
    FloatArray,
    LawKernel,
)
from arm_controller.controllers.blocks import measurement
from arm_controller.controllers.pid.config import PIDConfig
from arm_sim.jit import jit

# Params: [joints, initial velocity is the reference's, kp (joints), ki (joints), kd (joints)].
P_JOINTS, P_GUESS, P_GAINS = 0, 1, 2
U_EQ = OUT_TERMS + PAPER_TERMS.index("u_eq")  # the whole PID torque; the other terms are zero


def pack(config: PIDConfig, joints: int) -> FloatArray:
    """The params of ``config`` for ``joints`` joints."""
    return np.array([joints, config.initial_velocity == "reference", *config.kp, *config.ki, *config.kd],
                    dtype=float)


@jit
def initial(p: FloatArray) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
    """Differentiator state, the integral of e, the acceleration scratch."""
    n = int(p[P_JOINTS])
    return np.zeros(2, dtype=np.int64), np.zeros(2 * n), np.zeros(n), np.zeros(n)


@jit
def sample_gap(p: FloatArray, state: tuple[np.ndarray, FloatArray, FloatArray, FloatArray]) -> None:
    """Forget the sample history; the integral stays."""
    measurement.forget(state[0])


@jit
def step(p: FloatArray, state: tuple[np.ndarray, FloatArray, FloatArray, FloatArray], stamp_ns: int,
         q: FloatArray, reference: FloatArray, out: FloatArray) -> float:
    """U for the state measured at ``stamp_ns``; terms in PAPER_TERMS order."""
    counts, last, integral, a = state
    n = q.shape[0]
    dt, _ = measurement.difference(counts, last, stamp_ns, q, reference[1], p[P_GUESS] != 0.0, out[OUT_VELOCITY], a)
    if dt < 0.0:
        return dt
    out[OUT_TERMS:] = 0.0
    for j in range(n):
        e = q[j] - reference[0, j]
        ed = out[OUT_VELOCITY, j] - reference[1, j]
        integral[j] = integral[j] + e * dt
        kp, ki, kd = p[P_GAINS + j], p[P_GAINS + n + j], p[P_GAINS + 2 * n + j]
        u = -(kp * e + ki * integral[j] + kd * ed)
        out[OUT_EFFORT, j] = u
        out[U_EQ, j] = u
    return dt


KERNEL = LawKernel(pack, initial, step, sample_gap)
