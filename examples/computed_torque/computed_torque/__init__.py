"""Computed torque with the nominal model: an arm_controller plugin that is not in the paper.

    U = M0(q) (qd'' - Kp e - Kd e') + C0(q, v) v + G0(q),   e = q - qd, e' = v - qd'

with v the backward-difference velocity. It reports two terms, ``u_model`` (M0 qd'' +
C0 v + G0, the feed-forward from the nominal model) and ``u_feedback`` (-M0 (Kp e +
Kd e')); they add up to the effort. Installed, it is a law like the paper's four:
``arm-experiment --controllers computed_torque``, ``controller_type:=computed_torque``.

The math is written once, as :func:`step` over joint vectors in the subset of Python
numba compiles (:func:`arm_sim.jit.jit`): the law object the nodes and the in-process
engine call is a thin wrapper around it, and ``--engine batch`` compiles the same step
into its parallel loop.
"""

from __future__ import annotations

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
from arm_controller.controllers.base_config import ModelBasedConfig, controller_type_field
from arm_controller.controllers.blocks import measurement
from arm_sim import model
from arm_sim.jit import jit
from arm_sim.params import Tune, param

TERMS = ("u_model", "u_feedback")


@dataclass(frozen=True)
class ComputedTorqueConfig(ModelBasedConfig):
    """Gains of the outer PD loop; the nominal model comes from ModelBasedConfig."""

    controller_type: str = controller_type_field("computed_torque")
    # tune=Tune(low, high): arm-tune may search it (log scale, one value per joint).
    kp: tuple[float, ...] = field(default=(2500.0, 2500.0), metadata=param(
        "Kp per joint [1/s^2]", per_joint=True, minimum=0.0, tune=Tune(10.0, 1e5)))
    kd: tuple[float, ...] = field(default=(100.0, 100.0), metadata=param(
        "Kd per joint [1/s]", per_joint=True, minimum=0.0, tune=Tune(1.0, 1e3)))


# Params: [joints, initial velocity is the reference's, kp (joints), kd (joints), nominal model
# (arm_sim.model's vector: the paper's closed form, or the chain of the config's urdf)].
P_JOINTS, P_GUESS, P_GAINS = 0, 1, 2
U_MODEL, U_FEEDBACK = OUT_TERMS, OUT_TERMS + 1


def pack(config: ComputedTorqueConfig, joints: int) -> FloatArray:
    """The params of ``config`` for ``joints`` joints."""
    return np.array([joints, config.initial_velocity == "reference", *config.kp, *config.kd,
                     *model.pack(config, 1.0)], dtype=float)


State = tuple[np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


@jit
def initial(p: FloatArray) -> State:
    """Differentiator state, its acceleration, the outer loop's acceleration, M0 and C0 v + G0, the model's scratch."""
    n = int(p[P_JOINTS])
    return (np.zeros(2, dtype=np.int64), np.zeros(2 * n), np.zeros(n), np.zeros(n), np.zeros((n, n)), np.zeros(n),
            np.zeros(model.work_size(p[P_GAINS + 2 * n:])))


@jit
def sample_gap(p: FloatArray, state: State) -> None:
    """Forget the sample history (there is nothing else)."""
    measurement.forget(state[0])


@jit
def step(p: FloatArray, state: State, stamp_ns: int, q: FloatArray, reference: FloatArray, out: FloatArray) -> float:
    """U for the state measured at ``stamp_ns``; terms u_model, u_feedback."""
    counts, last, a, acc, mass, bias, work = state
    n = q.shape[0]
    v = out[OUT_VELOCITY]
    dt, _ = measurement.difference(counts, last, stamp_ns, q, reference[1], p[P_GUESS] != 0.0, v, a)
    if dt < 0.0:
        return dt
    qd, qd_dot, qdd = reference[0], reference[1], reference[2]
    for j in range(n):  # the outer PD loop: qd'' - Kp e - Kd e' without qd''
        acc[j] = -p[P_GAINS + j] * (q[j] - qd[j]) - p[P_GAINS + n + j] * (v[j] - qd_dot[j])
    model.mass_and_bias(p[P_GAINS + 2 * n:], q, v, mass, bias, work)  # M0(q), C0(q, v) v + G0(q)
    model.multiply(mass, qdd, out[U_MODEL], 1.0)
    model.multiply(mass, acc, out[U_FEEDBACK], 1.0)
    for j in range(n):
        out[U_MODEL, j] = out[U_MODEL, j] + bias[j]
        out[OUT_EFFORT, j] = out[U_MODEL, j] + out[U_FEEDBACK, j]
    return dt


KERNEL = LawKernel(pack, initial, step, sample_gap)


class ComputedTorque(CompiledController):
    """The law: a thin wrapper around :data:`KERNEL` (every hook its default)."""

    def __init__(self, config: ComputedTorqueConfig) -> None:
        super().__init__(config, KERNEL, TERMS)


PLUGIN = ControllerPlugin(
    "computed_torque", ComputedTorqueConfig, ComputedTorque, TERMS, label="Comp. torque",
    defaults=str(Path(__file__).with_name("computed_torque.yaml")), kernel=KERNEL,
)
