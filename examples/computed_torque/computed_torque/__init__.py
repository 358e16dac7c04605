"""Computed torque with the nominal model: an arm_controller plugin that is not in the paper.

    U = M0(q) (qd'' - Kp e - Kd e') + C0(q, v) v + G0(q),   e = q - qd, e' = v - qd'

with v the backward-difference velocity. It reports two terms, ``u_model`` (M0 qd'' +
C0 v + G0, the feed-forward from the nominal model) and ``u_feedback`` (-M0 (Kp e +
Kd e')); they add up to the effort. Installed, it is a law like the paper's four:
``arm-experiment --controllers computed_torque``, ``controller_type:=computed_torque``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from arm_controller.controllers.base import ZERO, ControllerBase, ControllerPlugin, ControlOutput, Pair
from arm_controller.controllers.blocks.measurement import BackwardDifference
from arm_controller.controllers.config import ModelBasedConfig, controller_type_field
from arm_controller.trajectories import ReferenceSample
from arm_sim.params import Tune, param

TERMS = ("u_model", "u_feedback")


@dataclass(frozen=True)
class ComputedTorqueConfig(ModelBasedConfig):
    """Gains of the outer PD loop; the nominal model comes from ModelBasedConfig."""

    controller_type: str = controller_type_field("computed_torque")
    # tune=Tune(low, high): arm-tune may search it (log scale, one value per joint).
    kp: tuple[float, float] = field(default=(2500.0, 2500.0), metadata=param(
        "Kp per joint [1/s^2]", length=2, minimum=0.0, tune=Tune(10.0, 1e5)))
    kd: tuple[float, float] = field(default=(100.0, 100.0), metadata=param(
        "Kd per joint [1/s]", length=2, minimum=0.0, tune=Tune(1.0, 1e3)))


class ComputedTorque(ControllerBase):
    """The law; the hooks keep their defaults except the sample gap (the differentiator only)."""

    controller_type = "computed_torque"
    term_names = TERMS

    def __init__(self, config: ComputedTorqueConfig) -> None:
        self.config = config
        self.model = config.scaled(1.0)
        self.differentiator = BackwardDifference()

    def reset(self) -> None:
        """Forget the sample history."""
        self.differentiator.reset()

    def sample_gap(self) -> None:
        """Forget the sample history (there is nothing else)."""
        self.differentiator.reset()

    def step(self, stamp_ns: int, position: Pair, reference: ReferenceSample) -> ControlOutput:
        """U for the state measured at ``stamp_ns``."""
        qd, qd_dot, qdd = reference
        guess = qd_dot if self.config.initial_velocity == "reference" else ZERO
        dt, v, _ = self.differentiator.update(stamp_ns, position, guess)
        kp, kd = self.config.kp, self.config.kd
        a1 = -kp[0] * (position[0] - qd[0]) - kd[0] * (v[0] - qd_dot[0])
        a2 = -kp[1] * (position[1] - qd[1]) - kd[1] * (v[1] - qd_dot[1])
        m11, m12, m22, n1, n2 = self.model.terms(position[0], position[1], v[0], v[1])
        model = (m11 * qdd[0] + m12 * qdd[1] + n1, m12 * qdd[0] + m22 * qdd[1] + n2)
        feedback = (m11 * a1 + m12 * a2, m12 * a1 + m22 * a2)
        effort = (model[0] + feedback[0], model[1] + feedback[1])
        return ControlOutput(effort, dt, v, (*model, *feedback))


PLUGIN = ControllerPlugin(
    "computed_torque", ComputedTorqueConfig, ComputedTorque, TERMS, label="Comp. torque",
    defaults=str(Path(__file__).with_name("computed_torque.yaml")),
)
