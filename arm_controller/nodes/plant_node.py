"""``plant``: the simulated arm behind ``joint_states`` and the command topics.

The parameter ``mode`` picks the node (:mod:`arm_controller.nodes.plant`):

``lockstep`` (default, :class:`~arm_controller.nodes.plant.lockstep.LockstepPlantNode`):
one step of simulated time (10 kHz) per command carrying the stamp of the state it
answers; ``/clock`` every ``clock_period_steps``; a missing command ends the run after
``command_timeout`` (exit 3) or is waited for; flow control on ``recorder_progress``.

``realtime`` (:class:`~arm_controller.nodes.plant.realtime.RealtimePlantNode`):
free-running like a hardware driver at dt against the wall clock, publishing at
``publish_rate`` best effort, with a watchdog that applies ``safe_action``.

Each node declares only its own parameters: one of the other mode's is refused with
one line (exit 2) saying which mode takes it. Both refuse bad commands (counted per
reason, logged, never integrated) and clamp efforts beyond ``effort_limit``
(:mod:`arm_controller.nodes.plant.guard`). The topics follow ``__ns`` and remaps;
``/clock`` and ``/diagnostics`` stay absolute. A real hardware driver replaces this node
behind the same topics (docs/hardware.md).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from arm_controller.nodes import ros_params
from arm_controller.nodes.plant.common import NODE_NAME, PlantNodeBase
from arm_controller.nodes.plant.config import LOCKSTEP, REALTIME, PlantNodeConfig
from arm_controller.nodes.plant.lockstep import LockstepPlantNode
from arm_controller.nodes.plant.realtime import RealtimePlantNode
from arm_controller.nodes.runtime import run_node
from arm_sim.params import schema

__all__ = ["NODES", "LockstepPlantNode", "PlantNodeBase", "RealtimePlantNode", "main", "make_plant", "plant_mode"]

NODES: dict[str, type[PlantNodeBase]] = {LOCKSTEP: LockstepPlantNode, REALTIME: RealtimePlantNode}
_MODE = next(p for p in schema(PlantNodeConfig) if p.name == "mode")


def plant_mode(**node_options: Any) -> str:
    """The ``mode`` the plant's overrides ask for (``-p``, ``--params-file``, ``parameter_overrides``).

    rcl gives a node's overrides only to a node of that name and namespace, so a short-lived
    probe node reads them (:func:`~arm_controller.nodes.ros_params.overrides`); ConfigError
    for a mode that is not one.
    """
    given = ros_params.overrides(NODE_NAME, node_options).get("mode", _MODE.default)
    return str(_MODE.check(given, f"node '{NODE_NAME}'"))


def make_plant(**node_options: Any) -> PlantNodeBase:
    """The plant node of the ``mode`` its parameters name (lockstep by default)."""
    return NODES[plant_mode(**node_options)](**node_options)


def main(args: Sequence[str] | None = None) -> int:
    """``plant`` executable: run the node until the run ends or a signal comes (exits with its status)."""
    code = run_node(make_plant, args)
    if args is None:
        sys.exit(code)
    return code


if __name__ == "__main__":
    main()
