"""PID per joint, paper Section 4.1 (P = 100, I = 50, D = 100): U = -(P e + I int e + D e').

No model terms. The integral is a rectangle sum of e_k dt_k; e' uses the backward-
difference velocity, like the other laws.
"""

from __future__ import annotations

from typing import Any

from arm_controller.controllers.base import PAPER_TERMS, ZERO, ControllerBase, ControllerPlugin, ControlOutput, Pair
from arm_controller.controllers.blocks.measurement import BackwardDifference
from arm_controller.controllers.config import PIDConfig
from arm_controller.trajectories import ReferenceSample


class PIDController(ControllerBase):
    """PID per joint; reports the paper's terms (u_eq is the whole PID torque, the rest zero)."""

    controller_type = "pid"
    term_names = PAPER_TERMS

    def __init__(self, config: PIDConfig) -> None:
        self.config = config
        self.differentiator = BackwardDifference()
        self.reset()

    def reset(self) -> None:
        """Forget the sample history and the integral."""
        self.differentiator.reset()
        self.integral: Pair = (0.0, 0.0)

    def sample_gap(self) -> None:
        """Forget the sample history; the integral stays."""
        self.differentiator.reset()

    def reconfigure(self, config: Any, changed: frozenset[str]) -> bool:
        """New gains in place: the integral and the sample history stay (new joints: rebuild)."""
        if "joint_names" in changed or not isinstance(config, PIDConfig):
            return False
        self.config = config
        return True

    def step(self, stamp_ns: int, position: Pair, reference: ReferenceSample) -> ControlOutput:
        """U for the state measured at ``stamp_ns``; terms in PAPER_TERMS order."""
        qd, qd_dot, _ = reference
        guess = qd_dot if self.config.initial_velocity == "reference" else ZERO
        dt, v, _ = self.differentiator.update(stamp_ns, position, guess)
        e1, e2 = position[0] - qd[0], position[1] - qd[1]
        ed1, ed2 = v[0] - qd_dot[0], v[1] - qd_dot[1]
        i1 = self.integral[0] + e1 * dt
        i2 = self.integral[1] + e2 * dt
        self.integral = (i1, i2)
        kp, ki, kd = self.config.kp, self.config.ki, self.config.kd
        u = (-(kp[0] * e1 + ki[0] * i1 + kd[0] * ed1), -(kp[1] * e2 + ki[1] * i2 + kd[1] * ed2))
        return ControlOutput(u, dt, v, (0.0, 0.0, *u, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


PLUGIN = ControllerPlugin("pid", PIDConfig, PIDController, PAPER_TERMS, label="PID", rank=0, kernel="pid")
