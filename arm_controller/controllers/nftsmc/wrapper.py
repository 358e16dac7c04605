"""The sliding-mode laws for nodes and engines: a thin wrapper around their kernel, and their plugins."""

from __future__ import annotations

from typing import Any

import numpy as np

from arm_controller.controllers.base import PAPER_TERMS, CompiledController, ControllerPlugin, FloatArray, JointValues
from arm_controller.controllers.blocks import tde
from arm_controller.controllers.nftsmc.config import NFTSMCConfig, NFTSMCTDEConfig, ProposedConfig, SlidingModeConfig
from arm_controller.controllers.nftsmc.kernel import (
    KERNEL,
    P_TDE,
    P_TDE_CAPACITY,
    P_TDE_DELAY_NS,
    P_TDE_MAX_AGE_NS,
    effort_limited,
    initial,
)
from arm_sim.jit import preload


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

    def effort_limited(self, commanded: JointValues, sent: JointValues, position: JointValues,
                       velocity: JointValues) -> None:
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
            preload(tde.full, self.state[3], self.state[4])  # advance's check with the delay in time

    def use_delay_time(self, delay_s: float, max_age_s: float) -> bool:
        """The TDE delay as a time (laws with a TDE); clears the TDE history."""
        if not self.params[P_TDE]:
            return False
        self._delay_ns, self._max_age_ns = tde.delay_times(delay_s, max_age_s)
        self.params = self._pack(self.config)
        fresh = initial(self.params)
        self.state = (*self.state[:3], *fresh[3:6], *self.state[6:])
        return True

    def compiled_loop(self) -> bool:
        """As the base's, while the TDE delay is in samples (a delay in time grows the history here)."""
        return (not self._delay_ns and type(self).step is CompiledController.step
                and type(self).advance is SlidingModeController.advance)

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
