"""NFTSMC, NFTSMC + TDE and the proposed NFTSMC + TDE + ARBNN (paper Eqs. 27-45, 52).

One law serves the three controllers; the estimators are optional parts. At the
acceleration level (then U = M0 u):

    u = qd'' - F - O2^-1 (1 + O1) e' - varpi s - N_hat - Delta_hat - k sign(s)

with F = -M0^-1 (C0 q' + G0) from the nominal model and the measured velocity.
- NFTSMC (Eqs. 31-33): varpi = 0, no N_hat, no Delta_hat, k = eta + delta.
- NFTSMC + TDE: Delta_hat (Eq. 42) only, k = delta + rho (the paper does not write it out).
- Proposed (Eq. 45): varpi s, N_hat (Eq. 35, adapted by Eq. 52) and Delta_hat,
  k = delta + varphi + rho.
"""

from __future__ import annotations

from typing import Any

from arm_controller.controllers.base import PAPER_TERMS, ZERO, ControllerBase, ControllerPlugin, ControlOutput, Pair
from arm_controller.controllers.blocks.measurement import BackwardDifference
from arm_controller.controllers.blocks.rbf import RadialBasisNetwork, grid_centres
from arm_controller.controllers.blocks.sliding_surface import surface_terms
from arm_controller.controllers.blocks.tde import TimeDelayEstimator
from arm_controller.controllers.config import NFTSMCConfig, NFTSMCTDEConfig, ProposedConfig, SlidingModeConfig
from arm_controller.trajectories import ReferenceSample
from arm_sim.dynamics import solve2

# Fields whose change needs a new law: they size or switch its parts (TDE, network).
STRUCTURE = frozenset({"joint_names", "tde_delay", "tde_alignment", "enable_nn", "nn_centres", "nn_width", "nn_inputs"})


class SlidingModeController(ControllerBase):
    """The NFTSMC family; which terms are active follows the config's type."""

    term_names = PAPER_TERMS

    def __init__(self, config: SlidingModeConfig) -> None:
        self.controller_type = config.controller_type
        self.differentiator = BackwardDifference()
        self.tde: TimeDelayEstimator | None = None
        self.network: RadialBasisNetwork | None = None
        if isinstance(config, NFTSMCTDEConfig):
            self.tde = TimeDelayEstimator(config.tde_delay, config.tde_alignment)
        if isinstance(config, ProposedConfig) and config.enable_nn:
            self.network = RadialBasisNetwork(
                grid_centres(config.nn_centres, 4),
                config.nn_width,
                config.nn_learning_rate,
                config.nn_leakage,
            )
        self._take(config)

    def _take(self, config: SlidingModeConfig) -> None:
        """The constants that follow from the config: gains, nominal model, surface, switching."""
        self.config = config
        self.model = config.scaled(1.0)  # the nominal M0, C0, G0
        self.gain = config.switching_gain()
        self.varpi: Pair = config.varpi if isinstance(config, ProposedConfig) else ZERO
        if self.network is not None and isinstance(config, ProposedConfig):
            self.network.learning_rate = config.nn_learning_rate
            self.network.leakage = config.nn_leakage
        self._state_inputs = isinstance(config, ProposedConfig) and config.nn_inputs == "state"
        self._surface = (config.c1, config.c2, config.alpha, config.ratio)
        self._reference_guess = config.initial_velocity == "reference"
        self._saturate = config.switching == "saturation"
        self._inv_layer = 1.0 / config.boundary_layer

    def reconfigure(self, config: Any, changed: frozenset[str]) -> bool:
        """New gains, nominal model, surface or switching in place: the TDE history, the
        NN weights and the sample history stay. A change of structure (joints, TDE delay
        or alignment, NN on/off, centres, width, inputs) returns False: rebuild."""
        if changed & STRUCTURE or type(config) is not type(self.config):
            return False
        self._take(config)
        return True

    def reset(self) -> None:
        """Forget the sample history, the TDE history and the NN weights."""
        self.differentiator.reset()
        if self.tde is not None:
            self.tde.reset()
        if self.network is not None:
            self.network.reset()

    def sample_gap(self) -> None:
        """Forget the sample history (differentiator, TDE); gains and NN weights stay."""
        self.differentiator.reset()
        if self.tde is not None:
            self.tde.reset()

    def effort_limited(self, commanded: Pair, sent: Pair, position: Pair, velocity: Pair) -> None:
        """The TDE must pair the measured acceleration with the torque actually sent."""
        if self.tde is not None:
            m11, m12, m22, _, _ = self.model.terms(position[0], position[1], velocity[0], velocity[1])
            self.tde.amend(solve2(m11, m12, m22, sent[0] - commanded[0], sent[1] - commanded[1]))

    def use_delay_time(self, delay_s: float, max_age_s: float) -> bool:
        """The TDE delay as a time (laws with a TDE)."""
        if self.tde is None:
            return False
        self.tde.use_delay_time(delay_s, max_age=max_age_s)
        return True

    def _switch(self, s: float) -> float:
        if self._saturate:
            return max(-1.0, min(1.0, s * self._inv_layer))
        return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)

    def step(self, stamp_ns: int, position: Pair, reference: ReferenceSample) -> ControlOutput:
        """U for the state measured at ``stamp_ns`` (Eqs. 28-45); terms in PAPER_TERMS order."""
        qd, qd_dot, qdd = reference
        guess = qd_dot if self._reference_guess else ZERO
        dt, v, a = self.differentiator.update(stamp_ns, position, guess)
        q1, q2 = position
        e1, e2 = q1 - qd[0], q2 - qd[1]
        ed1, ed2 = v[0] - qd_dot[0], v[1] - qd_dot[1]
        c1, c2, alpha, ratio = self._surface
        # Eq. 28 and the non-singular equivalent-control term of Eq. 31, per joint.
        s1, t1, o21 = surface_terms(e1, ed1, c1[0], c2[0], alpha, ratio)
        s2, t2, o22 = surface_terms(e2, ed2, c1[1], c2[1], alpha, ratio)

        m11, m12, m22, n1, n2 = self.model.terms(q1, q2, v[0], v[1])
        f1, f2 = solve2(m11, m12, m22, -n1, -n2)  # F = -M0^-1 (C0 q' + G0)

        # Equivalent control, Eqs. 31 and 45: qd'' - F - O2^-1 (1 + O1) e' - varpi s.
        w1, w2 = self.varpi
        eq1 = qdd[0] - f1 - t1 - w1 * s1
        eq2 = qdd[1] - f2 - t2 - w2 * s2

        network = self.network
        if network is not None:
            x = (q1, q2, v[0], v[1]) if self._state_inputs else (e1, e2, ed1, ed2)
            mu = network.hidden(x)
            nn = network.output(mu)
        else:
            nn = ZERO
        tde = self.tde
        delta = tde.estimate(a, stamp_ns) if tde is not None else ZERO

        k1, k2 = self.gain
        r1, r2 = -k1 * self._switch(s1), -k2 * self._switch(s2)
        u1 = eq1 - nn[0] - delta[0] + r1
        u2 = eq2 - nn[1] - delta[1] + r2
        effort = (m11 * u1 + m12 * u2, m12 * u1 + m22 * u2)  # U = M0 u

        if tde is not None:
            # g_k = M0^-1 U_k + F_k + N_hat_k = u_k + F_k + N_hat_k (Eq. 41), for later estimates.
            tde.record((u1 + f1 + nn[0], u2 + f2 + nn[1]))
        if network is not None:
            # Eq. 52 with (O2 s) element-wise; integrated over the coming step.
            o2s = (o21 * s1, o22 * s2)
            network.adapt(mu, o2s, dt)

        # PAPER_TERMS, term-major.
        return ControlOutput(effort, dt, v, (
            s1, s2,
            m11 * eq1 + m12 * eq2, m12 * eq1 + m22 * eq2,
            -(m11 * nn[0] + m12 * nn[1]), -(m12 * nn[0] + m22 * nn[1]),
            -(m11 * delta[0] + m12 * delta[1]), -(m12 * delta[0] + m22 * delta[1]),
            m11 * r1 + m12 * r2, m12 * r1 + m22 * r2,
            *delta,
            *nn,
        ))

    def weights(self) -> list[float]:
        """W_hat flattened row-major; empty without a network."""
        return self.network.flat_weights() if self.network is not None else []

    def weight_norm(self) -> float:
        """Frobenius norm of W_hat (0 without a network)."""
        return self.network.weight_norm() if self.network is not None else 0.0


PLUGINS = (
    NFTSMC := ControllerPlugin("nftsmc", NFTSMCConfig, SlidingModeController, PAPER_TERMS, label="NFTSMC", rank=1,
                               kernel="sliding_mode"),
    NFTSMC_TDE := ControllerPlugin("nftsmc_tde", NFTSMCTDEConfig, SlidingModeController, PAPER_TERMS,
                                   label="NFTSMC+TDE", rank=2, kernel="sliding_mode"),
    PROPOSED := ControllerPlugin("nftsmc_arbnn", ProposedConfig, SlidingModeController, PAPER_TERMS,
                                 label="Proposed", rank=3, kernel="sliding_mode"),
)

