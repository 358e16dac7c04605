"""PID per joint (paper Section 4.1), a law packaged as any plugin: config, kernel (math), wrapper.

The entry point ``pid`` names :data:`PLUGIN`.
"""

from __future__ import annotations

from arm_controller.controllers.pid.config import PIDConfig
from arm_controller.controllers.pid.wrapper import PLUGIN, PIDController

__all__ = ["PLUGIN", "PIDConfig", "PIDController"]
