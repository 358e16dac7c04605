"""Super-twisting sliding-mode control: an arm_controller plugin that is not in the paper.

The super-twisting algorithm (Levant, "Sliding order and sliding accuracy in sliding
mode control", Int. J. Control 58(6), 1993; in the form of Moreno & Osorio, "Strict
Lyapunov functions for the super-twisting algorithm", IEEE TAC 57(4), 2012, Eq. 1), a
second-order sliding mode, on the linear surface of every joint, with the nominal model
as equivalent control:

    e = q - qd,  e' = v - qd',  s = e' + lambda e
    w = -k1 |s|^(1/2) sign(s) + z,  z' = -k2 sign(s)
    U = M0(q) (qd'' - lambda e' + w) + C0(q, v) v + G0(q)

with v the backward-difference velocity. For the nominal arm s' = w + rho, rho the
model error and the disturbances: the control is continuous (the discontinuity is in
z', integrated), and with |rho'| <= L it drives s and s' to zero in finite time for
k1 > 0, k2 > 3 L + 2 L^2 / k1^2 (Moreno & Osorio 2012, their delta_1 = 0, delta_2 = L).
z is integrated by explicit Euler over the sample's dt.

It reports the terms ``sliding_surface`` (s), ``u_eq`` (M0 (qd'' - lambda e') + C0 v +
G0) and ``u_sta`` (M0 w); ``u_eq + u_sta`` is the effort. Written once as a compiled
step over joint vectors (:data:`KERNEL`); the law object is a thin wrapper around it and
``--engine batch`` compiles the same step into its loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arm_controller.controllers.base import (
    OUT_EFFORT,
    OUT_TERMS,
    OUT_VELOCITY,
    CompiledController,
    ControllerPlugin,
    FloatArray,
    LawKernel,
)
from arm_controller.controllers.blocks import measurement
from arm_controller.controllers.config import ModelBasedConfig, controller_type_field
from arm_sim.dynamics import N_COEFFICIENTS, model_terms
from arm_sim.jit import jit
from arm_sim.params import Tune, param

TERMS = ("sliding_surface", "u_eq", "u_sta")


@dataclass(frozen=True)
class SuperTwistingConfig(ModelBasedConfig):
    """The surface's slope and the two super-twisting gains, per joint; the nominal model from ModelBasedConfig."""

    controller_type: str = controller_type_field("super_twisting")
    lam: tuple[float, float] = field(default=(20.0, 20.0), metadata=param(
        "lambda: slope of the surface s = e' + lambda e, per joint [1/s]", length=2, minimum=0.0,
        minimum_open=True, tune=Tune(1.0, 1e3, symbol="lambda")))
    k1: tuple[float, float] = field(default=(30.0, 30.0), metadata=param(
        "k1: gain of -k1 |s|^(1/2) sign(s), per joint [rad^(1/2) s^(-3/2)]", length=2, minimum=0.0,
        tune=Tune(0.1, 1e3)))
    k2: tuple[float, float] = field(default=(500.0, 500.0), metadata=param(
        "k2: gain of z' = -k2 sign(s), per joint [rad/s^3]", length=2, minimum=0.0,
        tune=Tune(1.0, 1e5)))


# Params: [joints, initial velocity is the reference's, lambda, k1, k2 (joints each), nominal model].
P_JOINTS, P_GUESS, P_GAINS = 0, 1, 2
SURFACE, U_EQ, U_STA = OUT_TERMS, OUT_TERMS + 1, OUT_TERMS + 2


def pack(config: SuperTwistingConfig, joints: int) -> FloatArray:
    """The params of ``config`` for ``joints`` joints."""
    return np.array([joints, config.initial_velocity == "reference", *config.lam, *config.k1, *config.k2,
                     *config.scaled(1.0).coefficients], dtype=float)


@jit
def initial(p: FloatArray) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Differentiator state, its acceleration, z, the equivalent and the super-twisting accelerations."""
    n = int(p[P_JOINTS])
    return np.zeros(2, dtype=np.int64), np.zeros(2 * n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)


@jit
def sample_gap(p: FloatArray, state: tuple[np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray,
                                           FloatArray]) -> None:
    """Forget the sample history; keep z (what the integral has learnt of the disturbance)."""
    measurement.forget(state[0])


@jit
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@jit
def step(p: FloatArray, state: tuple[np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
         stamp_ns: int, q: FloatArray, reference: FloatArray, out: FloatArray) -> float:
    """U for the state measured at ``stamp_ns``; terms sliding_surface, u_eq, u_sta."""
    counts, last, a, z, acc_eq, acc_sta = state
    n = q.shape[0]
    v = out[OUT_VELOCITY]
    dt, _ = measurement.difference(counts, last, stamp_ns, q, reference[1], p[P_GUESS] != 0.0, v, a)
    if dt < 0.0:
        return dt
    qd, qd_dot, qdd = reference[0], reference[1], reference[2]
    lam, k1, k2 = p[P_GAINS:P_GAINS + n], p[P_GAINS + n:P_GAINS + 2 * n], p[P_GAINS + 2 * n:P_GAINS + 3 * n]
    for j in range(n):
        e, e_dot = q[j] - qd[j], v[j] - qd_dot[j]
        s = e_dot + lam[j] * e
        sign_s = _sign(s)
        z[j] -= k2[j] * sign_s * dt  # z' = -k2 sign(s)
        acc_eq[j] = qdd[j] - lam[j] * e_dot
        acc_sta[j] = -k1[j] * math.sqrt(abs(s)) * sign_s + z[j]
        out[SURFACE, j] = s
    model = p[P_GAINS + 3 * n:P_GAINS + 3 * n + N_COEFFICIENTS]
    m11, m12, m22, n1, n2 = model_terms(model, q[0], q[1], v[0], v[1])
    out[U_EQ, 0], out[U_EQ, 1] = m11 * acc_eq[0] + m12 * acc_eq[1] + n1, m12 * acc_eq[0] + m22 * acc_eq[1] + n2
    out[U_STA, 0], out[U_STA, 1] = m11 * acc_sta[0] + m12 * acc_sta[1], m12 * acc_sta[0] + m22 * acc_sta[1]
    for j in range(n):
        out[OUT_EFFORT, j] = out[U_EQ, j] + out[U_STA, j]
    return dt


KERNEL = LawKernel(pack, initial, step, sample_gap)


class SuperTwisting(CompiledController):
    """The law: a thin wrapper around :data:`KERNEL` (every hook its default)."""

    def __init__(self, config: SuperTwistingConfig) -> None:
        super().__init__(config, KERNEL, TERMS)


PLUGIN = ControllerPlugin(
    "super_twisting", SuperTwistingConfig, SuperTwisting, TERMS, label="Super-twist.",
    defaults=str(Path(__file__).with_name("super_twisting.yaml")), kernel=KERNEL,
)
