"""The sliding-mode laws' math: NFTSMC, NFTSMC + TDE and the proposed NFTSMC + TDE + ARBNN (Eqs. 27-45, 52).

One law serves the three controllers; the estimators are optional parts. At the
acceleration level (then U = M0 u):

    u = qd'' - F - O2^-1 (1 + O1) e' - varpi s - N_hat - Delta_hat - k sign(s)

with F = -M0^-1 (C0 q' + G0) from the nominal model and the measured velocity.
- NFTSMC (Eqs. 31-33): varpi = 0, no N_hat, no Delta_hat, k = eta + delta.
- NFTSMC + TDE: Delta_hat (Eq. 42) only, k = delta + rho (the paper does not write it out).
- Proposed (Eq. 45): varpi s, N_hat (Eq. 35, adapted by Eq. 52) and Delta_hat,
  k = delta + varphi + rho.

The math is :func:`step` over joint vectors of any length n (compiled), with the
blocks' functions (:mod:`..blocks.measurement`, :mod:`..blocks.tde`, :mod:`..blocks.rbf`,
:mod:`..blocks.sliding_surface`) on the state :func:`initial` makes, and the nominal
model M0, C0, G0 of :mod:`arm_sim.model` (the paper's closed form, or a URDF's chain).
"""

from __future__ import annotations

import numpy as np

from arm_controller.controllers.base import (
    OUT_EFFORT,
    OUT_TERMS,
    OUT_VELOCITY,
    FloatArray,
    LawKernel,
)
from arm_controller.controllers.blocks import measurement, rbf, tde
from arm_controller.controllers.blocks.sliding_surface import surface_terms
from arm_controller.controllers.nftsmc.config import NFTSMCTDEConfig, ProposedConfig, SlidingModeConfig
from arm_sim import model
from arm_sim.jit import jit

# Fields whose change needs a new law: they size or switch its parts (TDE, network).
STRUCTURE = frozenset({"joint_names", "model_urdf", "tde_delay", "tde_alignment", "enable_nn", "nn_centres", "nn_width",
                       "nn_inputs"})

# Params: scalars, then per joint c1, c2, k, varpi, then the NN table (nodes x 2), then the
# nominal model (arm_sim.model's vector, from P_MODEL_AT).
(P_JOINTS, P_GUESS, P_SATURATE, P_INV_LAYER, P_ALPHA, P_RATIO, P_TDE, P_TDE_DELAY, P_TDE_CENTRAL, P_TDE_DELAY_NS,
 P_TDE_MAX_AGE_NS, P_TDE_CAPACITY, P_NN, P_NN_STATE, P_NN_NODES, P_NN_RATE, P_NN_LEAKAGE, P_NN_SCALE,
 P_MODEL_AT) = range(19)
P_JOINT = 19  # c1, c2, k, varpi: joints values each
J_C1, J_C2, J_GAIN, J_VARPI = range(4)
# Rows of the work array: O2 s, equivalent control, N_hat, Delta_hat, u_r, u, M0^-1 (C0 q' + G0) = -F,
# C0 q' + G0, NN input x2 (last: the input is rows W_X, W_X + 1 in a row).
W_O2, W_EQ, W_NN, W_DELTA, W_R, W_U, W_F, W_BIAS, W_X = range(9)
T_S, T_EQ, T_NN, T_TDE, T_R, T_DELTA, T_NN_OUT = (OUT_TERMS + i for i in range(7))  # PAPER_TERMS rows of out


def pack(config: SlidingModeConfig, joints: int) -> FloatArray:
    """The params of ``config`` for ``joints`` joints (the TDE's delay in samples)."""
    scalars = np.zeros(P_JOINT)
    scalars[P_JOINTS] = joints
    scalars[P_GUESS] = config.initial_velocity == "reference"
    scalars[P_SATURATE] = config.switching == "saturation"
    scalars[P_INV_LAYER] = 1.0 / config.boundary_layer
    scalars[P_ALPHA], scalars[P_RATIO] = config.alpha, config.ratio
    scalars[P_TDE_DELAY] = 1
    if isinstance(config, NFTSMCTDEConfig):
        tde.check(config.tde_delay, config.tde_alignment)
        scalars[P_TDE], scalars[P_TDE_DELAY] = 1, config.tde_delay
        scalars[P_TDE_CENTRAL] = config.tde_alignment == "central"
    scalars[P_TDE_CAPACITY] = scalars[P_TDE_DELAY] + 1
    table = np.zeros((0, 2))
    varpi: tuple[float, ...] = (0.0,) * joints
    if isinstance(config, ProposedConfig):
        varpi = config.varpi
        scalars[P_NN_STATE] = config.nn_inputs == "state"
        if config.enable_nn:
            rbf.RadialBasisNetwork(rbf.grid_centres(config.nn_centres, 2 * joints), config.nn_width)  # its checks
            table = rbf.diagonal_table(config.nn_centres, 2 * joints, config.nn_width)
            scalars[P_NN], scalars[P_NN_NODES] = 1, table.shape[0]
            scalars[P_NN_RATE], scalars[P_NN_LEAKAGE] = config.nn_learning_rate, config.nn_leakage
            scalars[P_NN_SCALE] = -0.5 / (config.nn_width * config.nn_width)
    per_joint = (config.c1, config.c2, config.switching_gain(), varpi)
    scalars[P_MODEL_AT] = P_JOINT + 4 * joints + table.size
    return np.concatenate([scalars, *(np.asarray(v, dtype=float) for v in per_joint), table.ravel(),
                           model.pack(config, 1.0)])


State = tuple[np.ndarray, FloatArray, FloatArray, np.ndarray, np.ndarray, FloatArray, FloatArray, FloatArray,
              FloatArray, FloatArray, FloatArray]


@jit
def initial(p: FloatArray) -> State:
    """Differentiator, acceleration, TDE ring, NN weights (W_hat(0) = 0), mu, work rows, M0 (n x n), the
    nominal model's scratch (:func:`arm_sim.model.work_size`)."""
    n = int(p[P_JOINTS])
    nodes = int(p[P_NN_NODES])
    ring = np.zeros(2, dtype=np.int64)
    flags = np.zeros((int(p[P_TDE_CAPACITY]), 4), dtype=np.int64)
    values = np.zeros((int(p[P_TDE_CAPACITY]), 3 * n))
    scratch = np.zeros(model.work_size(p[int(p[P_MODEL_AT]):]))
    return (np.zeros(2, dtype=np.int64), np.zeros(2 * n), np.zeros(n), ring, flags, values, np.zeros((nodes, n)),
            np.zeros(nodes), np.zeros((W_X + 2, n)), np.zeros((n, n)), scratch)


@jit
def sample_gap(p: FloatArray, state: State) -> None:
    """Forget the sample history (differentiator, TDE); gains and NN weights stay."""
    measurement.forget(state[0])
    tde.forget(state[3])


@jit
def weights(p: FloatArray, state: State) -> FloatArray:
    """W_hat (nodes x joints); empty without a network."""
    return state[6]


@jit
def switch(saturate: bool, inv_layer: float, s: float) -> float:
    """sign(s), or sat(s / boundary_layer) (Python's min/max choices)."""
    if saturate:
        x = s * inv_layer
        inner = x if x < 1.0 else 1.0
        return inner if inner > -1.0 else -1.0
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


@jit
def step(p: FloatArray, state: State, stamp_ns: int, q: FloatArray, reference: FloatArray, out: FloatArray) -> float:
    """U for the state measured at ``stamp_ns`` (Eqs. 28-45); terms in PAPER_TERMS order.

    The parts that need every joint (the nominal model, N_hat, Delta_hat) come first; then
    one pass per joint keeps its surface and control in registers, stores only what later
    parts read, and U = M0 u closes the step: the command waits on few loads and stores."""
    counts, last, a, ring, flags, values, w_hat, mu, work, mass, scratch = state
    n = q.shape[0]
    v = out[OUT_VELOCITY]
    dt, known = measurement.difference(counts, last, stamp_ns, q, reference[1], p[P_GUESS] != 0.0, v, a)
    if dt < 0.0:
        return dt
    # Views only where a block takes an array (each view costs numba a reference-count pair);
    # the reference, the per-joint gains and the rows used here alone are read by index.
    alpha, ratio = p[P_ALPHA], p[P_RATIO]
    saturate, inv_layer = p[P_SATURATE] != 0.0, p[P_INV_LAYER]
    o2s, eq = work[W_O2], work[W_EQ]
    nn, delta, r, u = work[W_NN], work[W_DELTA], work[W_R], work[W_U]
    solved = work[W_F]
    m0 = p[int(p[P_MODEL_AT]):]
    model.mass_bias_solved(m0, q, v, mass, work[W_BIAS], solved, scratch)  # M0^-1 (C0 q' + G0) = -F
    use_nn = p[P_NN] != 0.0
    if use_nn:  # N_hat = W_hat^T mu(x), Eqs. 18 and 35; x = rows W_X, W_X + 1
        for j in range(n):
            if p[P_NN_STATE] != 0.0:
                work[W_X, j], work[W_X + 1, j] = q[j], v[j]
            else:
                work[W_X, j], work[W_X + 1, j] = q[j] - reference[0, j], v[j] - reference[1, j]
        rbf.hidden(p[P_JOINT + 4 * n:int(p[P_MODEL_AT])], p[P_NN_SCALE], work[W_X:], mu)
        rbf.output(w_hat, mu, nn)
    else:
        for j in range(n):
            nn[j] = 0.0
    use_tde = p[P_TDE] != 0.0
    if use_tde:  # Delta_hat, Eq. 42
        tde.estimate(ring, flags, values, stamp_ns, a, known, int(p[P_TDE_DELAY]), int(p[P_TDE_DELAY_NS]),
                     int(p[P_TDE_MAX_AGE_NS]), p[P_TDE_CENTRAL] != 0.0, delta)
    else:
        for j in range(n):
            delta[j] = 0.0
    for j in range(n):
        # Eq. 28 and the non-singular equivalent-control term of Eq. 31.
        s, t, o2 = surface_terms(q[j] - reference[0, j], v[j] - reference[1, j], p[P_JOINT + J_C1 * n + j],
                                 p[P_JOINT + J_C2 * n + j], alpha, ratio)
        # Equivalent control, Eqs. 31 and 45: qd'' - F - O2^-1 (1 + O1) e' - varpi s.
        eq_j = reference[2, j] + solved[j] - t - p[P_JOINT + J_VARPI * n + j] * s
        r_j = -p[P_JOINT + J_GAIN * n + j] * switch(saturate, inv_layer, s)
        u[j] = eq_j - nn[j] - delta[j] + r_j
        eq[j], r[j], o2s[j] = eq_j, r_j, o2 * s  # O2 s element-wise, for Eq. 52
        out[T_S, j], out[T_DELTA, j], out[T_NN_OUT, j] = s, delta[j], nn[j]  # PAPER_TERMS, term-major
    # U = M0 u and the terms M0 eq, -M0 N_hat, -M0 Delta_hat, M0 u_r in one pass over M0 (each
    # row summed left to right, as model.multiply).
    for i in range(n):
        m = mass[i, 0]
        tu, te, tn, td, tr = m * u[0], m * eq[0], m * nn[0], m * delta[0], m * r[0]
        for j in range(1, n):
            m = mass[i, j]
            tu += m * u[j]
            te += m * eq[j]
            tn += m * nn[j]
            td += m * delta[j]
            tr += m * r[j]
        out[OUT_EFFORT, i], out[T_EQ, i], out[T_NN, i], out[T_TDE, i], out[T_R, i] = tu, te, -tn, -td, tr
    if use_tde:
        # g_k = M0^-1 U_k + F_k + N_hat_k = u_k + F_k + N_hat_k (Eq. 41), for later estimates.
        for j in range(n):
            u[j] = u[j] - solved[j] + nn[j]
        tde.record(ring, flags, values, u)
    if use_nn:  # Eq. 52, integrated over the coming step
        rbf.adapt(w_hat, mu, o2s, p[P_NN_RATE], p[P_NN_LEAKAGE], dt)
    return dt


@jit
def effort_limited(p: FloatArray, state: State, q: FloatArray, v: FloatArray, commanded: FloatArray,
                   sent: FloatArray) -> None:
    """The TDE pairs the measured acceleration with the torque sent: g_k += M0^-1 (sent - commanded)."""
    n = q.shape[0]
    m0 = p[int(p[P_MODEL_AT]):]
    mass, bias = np.empty((n, n)), np.empty(n)
    model.mass_and_bias(m0, q, v, mass, bias, state[10])
    difference = np.empty(n)
    for j in range(n):
        difference[j] = sent[j] - commanded[j]
    change = np.empty(n)
    model.solve(m0, mass, difference, change, state[10])
    tde.amend(state[3], state[4], state[5], change)


KERNEL = LawKernel(pack, initial, step, sample_gap, weights, STRUCTURE)
