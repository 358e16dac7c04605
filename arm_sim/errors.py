"""The base of every error the project raises on purpose (no rclpy, no arm_controller).

It lives in ``arm_sim`` because ``arm_controller`` imports ``arm_sim`` and never the
reverse; ``arm_controller.errors`` re-exports it. Each project error also keeps its
built-in base (``ValueError`` or ``RuntimeError``), so ``except ValueError`` still works.
"""

from __future__ import annotations

__all__ = ["ArmControllerError"]


class ArmControllerError(Exception):
    """An error of arm_sim or arm_controller: ``except ArmControllerError`` catches them all."""
