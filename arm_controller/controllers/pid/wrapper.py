"""The PID law for nodes and engines: a thin wrapper around its kernel, and its plugin."""

from __future__ import annotations

from arm_controller.controllers.base import PAPER_TERMS, CompiledController, ControllerPlugin
from arm_controller.controllers.pid.config import PIDConfig
from arm_controller.controllers.pid.kernel import KERNEL


class PIDController(CompiledController):
    """PID per joint; reports the paper's terms (u_eq is the whole PID torque, the rest zero)."""

    def __init__(self, config: PIDConfig) -> None:
        super().__init__(config, KERNEL, PAPER_TERMS)


PLUGIN = ControllerPlugin("pid", PIDConfig, PIDController, PAPER_TERMS, label="PID", rank=0, kernel=KERNEL)
