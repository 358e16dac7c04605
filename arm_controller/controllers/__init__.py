"""The four control laws of the paper, selectable by ``controller_type``."""

from __future__ import annotations

from arm_controller.config import ControllerConfig, PIDConfig, SlidingModeConfig
from arm_controller.controllers.base import ControlOutput, Controller
from arm_controller.controllers.pid import PIDController
from arm_controller.controllers.sliding_mode import SlidingModeController

__all__ = ["ControlOutput", "Controller", "PIDController", "SlidingModeController", "make_controller"]


def make_controller(config: ControllerConfig) -> Controller:
    """The controller for ``config`` (its class decides the law)."""
    if isinstance(config, PIDConfig):
        return PIDController(config)
    if isinstance(config, SlidingModeConfig):
        return SlidingModeController(config)
    raise TypeError(f"no controller for {type(config).__name__}")
