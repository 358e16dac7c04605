"""What every law's config has (the contract's half that is data; a law's config extends it).

:class:`ControllerConfig` is the law's type, the reference and the joints; a law that
uses the nominal model M0, C0, G0 extends :class:`ModelBasedConfig` (it inherits
:class:`~arm_sim.dynamics.ArmParameters`, read from ``config/model.yaml``: the paper's
closed form, or a URDF's chain for another arm); no law ever sees the true plant.

The number of joints n is ``len(joint_names)``; every field declared ``per_joint`` (a
list, :func:`arm_sim.params.param`) has n values, and a model-based law's joints are its
model's (the paper's two, or the URDF's in order). :meth:`ControllerConfig.validate`
checks both, so a law's ``pack(config, n)`` may rely on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from arm_controller.trajectories import TRAJECTORIES
from arm_sim import model
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError, Tune, check_joint_lengths, param


def controller_type_field(name: str) -> Any:
    """The ``controller_type`` field of a law's config: default and only choice ``name``."""
    return field(default=name, metadata=param("Control law", choices=(name,)))


@dataclass(frozen=True)
class ControllerConfig:
    """What every controller has: its type, the reference, the joints."""

    controller_type: str = field(
        default="nftsmc_arbnn", metadata=param("Control law: the name of an installed plugin")
    )
    trajectory: str = field(
        default="periodic", metadata=param("Reference trajectory", choices=tuple(TRAJECTORIES))
    )
    initial_velocity: str = field(
        default="zero",
        metadata=param(
            "Velocity assumed before a second sample exists (paper silent)",
            choices=("reference", "zero"), tune=Tune(default=False),
        ),
    )
    joint_names: tuple[str, ...] = field(
        default=("joint1", "joint2"), metadata=param("Joint names, in order (one per joint of the arm)")
    )

    @property
    def joints(self) -> int:
        """n, the number of joints (``len(joint_names)``)."""
        return len(self.joint_names)

    def validate(self) -> None:
        """At least one joint, distinct names, every per-joint field one value per joint (subclasses extend it)."""
        if not self.joint_names:
            raise ConfigError("joint_names", "got an empty list; expected one name per joint")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ConfigError("joint_names", f"got {list(self.joint_names)!r}; expected distinct names")
        check_joint_lengths(self, self.joints, names="joint_names")


@dataclass(frozen=True)
class ModelBasedConfig(ControllerConfig, ArmParameters):
    """A law that uses the nominal model M0, C0, G0 (Table 1, or ``model_urdf``; ``config/model.yaml``)."""

    def validate(self) -> None:
        """The joints are the model's: two for the paper's arm, the URDF's (names and order) for a chain."""
        expected = model.joint_names(self)
        if expected is None and self.joints != model.PAPER_JOINTS:
            raise ConfigError("joint_names", f"got {self.joints} names {list(self.joint_names)!r}; expected 2 for "
                                             "the paper's arm (model_urdf empty), or set model_urdf to the arm's URDF")
        if expected is not None and tuple(self.joint_names) != expected:
            raise ConfigError("joint_names", f"got {list(self.joint_names)!r}; expected the URDF's joints in order "
                                             f"{list(expected)!r} ({self.model_urdf})")
        super().validate()
