"""The project's base error type, :class:`ArmControllerError` (defined in :mod:`arm_sim.errors`)."""

from __future__ import annotations

from arm_sim.errors import ArmControllerError

__all__ = ["ArmControllerError"]
