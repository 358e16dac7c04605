"""NFTSMC, NFTSMC + TDE and the proposed NFTSMC + TDE + ARBNN (paper Eqs. 27-45, 52).

One law serves the three controllers; the estimators are optional parts. At the
acceleration level (then U = M0 u):

    u = qd'' - F - O2^-1 (1 + O1) e' - varpi s - N_hat - Delta_hat - k sign(s)

with F = -M0^-1 (C0 q' + G0) from the nominal model and the measured velocity.
- NFTSMC (Eqs. 31-33): varpi = 0, no N_hat, no Delta_hat, k = eta + delta.
- NFTSMC + TDE: Delta_hat (Eq. 42) only, k = delta + rho (the paper does not write it out).
- Proposed (Eq. 45): varpi s, N_hat (Eq. 35, adapted by Eq. 52) and Delta_hat,
  k = delta + varphi + rho.

The math is :func:`step` over joint vectors (compiled; the nominal model is the 2-link
arm's), with the blocks' functions (:mod:`.blocks.measurement`, :mod:`.blocks.tde`,
:mod:`.blocks.rbf`, :mod:`.blocks.sliding_surface`) on the state :func:`initial` makes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arm_controller.controllers.base import (
    OUT_EFFORT,
    OUT_TERMS,
    OUT_VELOCITY,
    PAPER_TERMS,
    CompiledController,
    ControllerPlugin,
    FloatArray,
    LawKernel,
    Pair,
)
from arm_controller.controllers.blocks import measurement, rbf, tde
from arm_controller.controllers.blocks.sliding_surface import surface_terms
from arm_controller.controllers.config import NFTSMCConfig, NFTSMCTDEConfig, ProposedConfig, SlidingModeConfig
from arm_sim.dynamics import N_COEFFICIENTS, model_terms, solve2
from arm_sim.jit import jit, preload

# Fields whose change needs a new law: they size or switch its parts (TDE, network).
STRUCTURE = frozenset({"joint_names", "tde_delay", "tde_alignment", "enable_nn", "nn_centres", "nn_width", "nn_inputs"})

# Params: scalars, the nominal model, then per joint c1, c2, k, varpi, then the NN table (nodes x 2).
(P_JOINTS, P_GUESS, P_SATURATE, P_INV_LAYER, P_ALPHA, P_RATIO, P_TDE, P_TDE_DELAY, P_TDE_CENTRAL, P_TDE_DELAY_NS,
 P_TDE_MAX_AGE_NS, P_TDE_CAPACITY, P_NN, P_NN_STATE, P_NN_NODES, P_NN_RATE, P_NN_LEAKAGE, P_NN_SCALE) = range(18)
P_MODEL = 18
P_JOINT = P_MODEL + N_COEFFICIENTS  # c1, c2, k, varpi: joints values each
J_C1, J_C2, J_GAIN, J_VARPI = range(4)
# Rows of the work array: s, O2^-1 (1 + O1) e', O2, equivalent control, N_hat, Delta_hat, u_r, u, NN input x2.
W_S, W_T, W_O2, W_EQ, W_NN, W_DELTA, W_R, W_U, W_X = range(9)
T_S, T_EQ, T_NN, T_TDE, T_R, T_DELTA, T_NN_OUT = (OUT_TERMS + i for i in range(7))  # PAPER_TERMS rows of out


def pack(config: SlidingModeConfig, joints: int) -> FloatArray:
    """The params of ``config`` for ``joints`` joints (the TDE's delay in samples)."""
    scalars = np.zeros(P_MODEL)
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
    varpi: Pair = (0.0, 0.0)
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
    return np.concatenate([scalars, config.scaled(1.0).coefficients, *(np.asarray(v, dtype=float) for v in per_joint),
                           table.ravel()])


State = tuple[np.ndarray, FloatArray, FloatArray, np.ndarray, np.ndarray, FloatArray, FloatArray, FloatArray,
              FloatArray]


@jit
def initial(p: FloatArray) -> State:
    """Differentiator, acceleration, TDE ring, NN weights (W_hat(0) = 0), mu, work rows."""
    n = int(p[P_JOINTS])
    nodes = int(p[P_NN_NODES])
    ring = np.zeros(2, dtype=np.int64)
    flags = np.zeros((int(p[P_TDE_CAPACITY]), 4), dtype=np.int64)
    values = np.zeros((int(p[P_TDE_CAPACITY]), 3 * n))
    return (np.zeros(2, dtype=np.int64), np.zeros(2 * n), np.zeros(n), ring, flags, values, np.zeros((nodes, n)),
            np.zeros(nodes), np.zeros((W_X + 2, n)))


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
    """U for the state measured at ``stamp_ns`` (Eqs. 28-45); terms in PAPER_TERMS order."""
    counts, last, a, ring, flags, values, w_hat, mu, work = state
    n = q.shape[0]
    v = out[OUT_VELOCITY]
    dt, known = measurement.difference(counts, last, stamp_ns, q, reference[1], p[P_GUESS] != 0.0, v, a)
    if dt < 0.0:
        return dt
    qd, qd_dot, qdd = reference[0], reference[1], reference[2]
    alpha, ratio = p[P_ALPHA], p[P_RATIO]
    c1, c2 = p[P_JOINT + J_C1 * n:], p[P_JOINT + J_C2 * n:]
    gain, varpi = p[P_JOINT + J_GAIN * n:], p[P_JOINT + J_VARPI * n:]
    s, t, o2, eq = work[W_S], work[W_T], work[W_O2], work[W_EQ]
    nn, delta, r, u, x = work[W_NN], work[W_DELTA], work[W_R], work[W_U], work[W_X:].ravel()
    # Eq. 28 and the non-singular equivalent-control term of Eq. 31, per joint.
    for j in range(n):
        s[j], t[j], o2[j] = surface_terms(q[j] - qd[j], v[j] - qd_dot[j], c1[j], c2[j], alpha, ratio)
    m11, m12, m22, n1, n2 = model_terms(p[P_MODEL:P_MODEL + N_COEFFICIENTS], q[0], q[1], v[0], v[1])
    f1, f2 = solve2(m11, m12, m22, -n1, -n2)  # F = -M0^-1 (C0 q' + G0)
    # Equivalent control, Eqs. 31 and 45: qd'' - F - O2^-1 (1 + O1) e' - varpi s.
    eq[0] = qdd[0] - f1 - t[0] - varpi[0] * s[0]
    eq[1] = qdd[1] - f2 - t[1] - varpi[1] * s[1]
    use_nn = p[P_NN] != 0.0
    if use_nn:  # N_hat = W_hat^T mu(x), Eqs. 18 and 35
        for j in range(n):
            if p[P_NN_STATE] != 0.0:
                x[j], x[n + j] = q[j], v[j]
            else:
                x[j], x[n + j] = q[j] - qd[j], v[j] - qd_dot[j]
        table = p[P_JOINT + 4 * n:].reshape((-1, 2))
        rbf.hidden(table, p[P_NN_SCALE], x, mu)
        rbf.output(w_hat, mu, nn)
    else:
        nn[:] = 0.0
    use_tde = p[P_TDE] != 0.0
    if use_tde:  # Delta_hat, Eq. 42
        tde.push(ring, flags, values, stamp_ns, a, known)
        tde.estimate(ring, flags, values, stamp_ns, int(p[P_TDE_DELAY]), int(p[P_TDE_DELAY_NS]),
                     int(p[P_TDE_MAX_AGE_NS]), p[P_TDE_CENTRAL] != 0.0, delta)
    else:
        delta[:] = 0.0
    for j in range(n):
        r[j] = -gain[j] * switch(p[P_SATURATE] != 0.0, p[P_INV_LAYER], s[j])
        u[j] = eq[j] - nn[j] - delta[j] + r[j]
    out[OUT_EFFORT, 0], out[OUT_EFFORT, 1] = m11 * u[0] + m12 * u[1], m12 * u[0] + m22 * u[1]  # U = M0 u
    if use_tde:
        # g_k = M0^-1 U_k + F_k + N_hat_k = u_k + F_k + N_hat_k (Eq. 41), for later estimates.
        u[0], u[1] = u[0] + f1 + nn[0], u[1] + f2 + nn[1]
        tde.record(ring, flags, values, u)
    if use_nn:
        # Eq. 52 with (O2 s) element-wise; integrated over the coming step.
        for j in range(n):
            o2[j] = o2[j] * s[j]
        rbf.adapt(w_hat, mu, o2, p[P_NN_RATE], p[P_NN_LEAKAGE], dt)
    # PAPER_TERMS, term-major.
    for j in range(n):
        out[T_S, j] = s[j]
        out[T_DELTA, j] = delta[j]
        out[T_NN_OUT, j] = nn[j]
    out[T_EQ, 0], out[T_EQ, 1] = m11 * eq[0] + m12 * eq[1], m12 * eq[0] + m22 * eq[1]
    out[T_NN, 0], out[T_NN, 1] = -(m11 * nn[0] + m12 * nn[1]), -(m12 * nn[0] + m22 * nn[1])
    out[T_TDE, 0], out[T_TDE, 1] = -(m11 * delta[0] + m12 * delta[1]), -(m12 * delta[0] + m22 * delta[1])
    out[T_R, 0], out[T_R, 1] = m11 * r[0] + m12 * r[1], m12 * r[0] + m22 * r[1]
    return dt


@jit
def effort_limited(p: FloatArray, state: State, q: FloatArray, v: FloatArray, commanded: FloatArray,
                   sent: FloatArray) -> None:
    """The TDE pairs the measured acceleration with the torque sent: g_k += M0^-1 (sent - commanded)."""
    m11, m12, m22, _, _ = model_terms(p[P_MODEL:P_MODEL + N_COEFFICIENTS], q[0], q[1], v[0], v[1])
    c1, c2 = solve2(m11, m12, m22, sent[0] - commanded[0], sent[1] - commanded[1])
    change = np.empty(2)
    change[0], change[1] = c1, c2
    tde.amend(state[3], state[4], state[5], change)


KERNEL = LawKernel(pack, initial, step, sample_gap, weights, STRUCTURE)


class SlidingModeController(CompiledController):
    """The NFTSMC family; which terms are active follows the config's type."""

    def __init__(self, config: SlidingModeConfig) -> None:
        self._delay_ns = self._max_age_ns = 0
        super().__init__(config, KERNEL, PAPER_TERMS)

    def _pack(self, config: Any) -> FloatArray:
        params = super()._pack(config)
        if self._delay_ns and params[P_TDE]:
            params[P_TDE_DELAY_NS], params[P_TDE_MAX_AGE_NS] = self._delay_ns, self._max_age_ns
            params[P_TDE_CAPACITY] = 16  # grows when full (step)
        return params

    def effort_limited(self, commanded: Pair, sent: Pair, position: Pair, velocity: Pair) -> None:
        """The TDE must pair the measured acceleration with the torque actually sent."""
        if self.params[P_TDE]:
            effort_limited(self.params, self.state, np.asarray(position, dtype=float),
                           np.asarray(velocity, dtype=float), np.asarray(commanded, dtype=float),
                           np.asarray(sent, dtype=float))

    def preload(self) -> None:
        """The step and hooks, and the TDE's torque pairing (:meth:`effort_limited`)."""
        super().preload()
        if self.params[P_TDE]:
            x = np.zeros(self.joints)
            preload(effort_limited, self.params, self.state, x, x, x, x)

    def use_delay_time(self, delay_s: float, max_age_s: float) -> bool:
        """The TDE delay as a time (laws with a TDE); clears the TDE history."""
        if not self.params[P_TDE]:
            return False
        self._delay_ns, self._max_age_ns = tde.delay_times(delay_s, max_age_s)
        self.params = self._pack(self.config)
        fresh = initial(self.params)
        self.state = (*self.state[:3], *fresh[3:6], *self.state[6:])
        return True

    def advance(self, stamp_ns: int, q: FloatArray, reference: FloatArray) -> FloatArray:
        """One sample; with the TDE delay in time, a full history first grows."""
        if self._delay_ns and tde.full(self.state[3], self.state[4]):
            self.state = (*self.state[:3], *tde.grown(self.state[3:6]), *self.state[6:])
        return super().advance(stamp_ns, q, reference)


PLUGINS = (
    NFTSMC := ControllerPlugin("nftsmc", NFTSMCConfig, SlidingModeController, PAPER_TERMS, label="NFTSMC", rank=1,
                               kernel=KERNEL),
    NFTSMC_TDE := ControllerPlugin("nftsmc_tde", NFTSMCTDEConfig, SlidingModeController, PAPER_TERMS,
                                   label="NFTSMC+TDE", rank=2, kernel=KERNEL),
    PROPOSED := ControllerPlugin("nftsmc_arbnn", ProposedConfig, SlidingModeController, PAPER_TERMS,
                                 label="Proposed", rank=3, kernel=KERNEL),
)
