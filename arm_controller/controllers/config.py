"""The configs of the installed paper's laws and the base every law's config extends, in one place for the tools.

Each law keeps its config in its own package (:mod:`.pid.config`, :mod:`.nftsmc.config`);
what every config has is :mod:`.base_config`. This module only gathers them (no law's
package imports it, so the import graph stays acyclic). A third-party law imports
:mod:`.base_config`.
"""

from __future__ import annotations

from arm_controller.controllers.base_config import ControllerConfig, ModelBasedConfig, controller_type_field
from arm_controller.controllers.nftsmc.config import (
    NFTSMCConfig,
    NFTSMCTDEConfig,
    ProposedConfig,
    SlidingModeConfig,
)
from arm_controller.controllers.pid.config import PIDConfig

__all__ = ["ControllerConfig", "ModelBasedConfig", "NFTSMCConfig", "NFTSMCTDEConfig", "PIDConfig", "ProposedConfig",
           "SlidingModeConfig", "controller_type_field"]
