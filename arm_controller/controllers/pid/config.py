"""The PID law's config: gains per joint (paper Section 4.1: P = 100, I = 50, D = 100)."""

from __future__ import annotations

from dataclasses import dataclass, field

from arm_controller.controllers.base_config import ControllerConfig, controller_type_field
from arm_sim.params import Tune, param

_NONNEG = {"minimum": 0.0}


@dataclass(frozen=True)
class PIDConfig(ControllerConfig):
    """U = -(P e + I int e + D e') per joint, no model terms (Section 4.1)."""

    controller_type: str = controller_type_field("pid")
    # Tunable (arm-tune), though the paper gives them: the one law it specifies fully.
    kp: tuple[float, ...] = field(default=(100.0, 100.0), metadata=param(
        "P gain per joint", per_joint=True, tune=Tune(1.0, 1e4), **_NONNEG))
    ki: tuple[float, ...] = field(default=(50.0, 50.0), metadata=param(
        "I gain per joint", per_joint=True, tune=Tune(0.1, 1e4), **_NONNEG))
    kd: tuple[float, ...] = field(default=(100.0, 100.0), metadata=param(
        "D gain per joint", per_joint=True, tune=Tune(0.1, 1e3), **_NONNEG))
