"""The paper's sliding-mode laws, packaged as any plugin: config, kernel (math), wrapper.

NFTSMC, NFTSMC + TDE and the proposed NFTSMC + TDE + ARBNN are one law whose estimators
are optional parts (the paper builds them so, Eqs. 27-45): one package, three configs and
three plugins. The entry points ``nftsmc``, ``nftsmc_tde`` and ``nftsmc_arbnn`` name
:data:`NFTSMC`, :data:`NFTSMC_TDE` and :data:`PROPOSED`.
"""

from __future__ import annotations

from arm_controller.controllers.nftsmc.config import NFTSMCConfig, NFTSMCTDEConfig, ProposedConfig, SlidingModeConfig
from arm_controller.controllers.nftsmc.wrapper import NFTSMC, NFTSMC_TDE, PLUGINS, PROPOSED, SlidingModeController

__all__ = ["NFTSMC", "NFTSMC_TDE", "PLUGINS", "PROPOSED", "NFTSMCConfig", "NFTSMCTDEConfig", "ProposedConfig",
           "SlidingModeConfig", "SlidingModeController"]
