"""``switcher``: switches the law in command while the arm moves, through the controllers' lifecycle.

Its parameter ``schedule`` (``pid:0,nftsmc_arbnn:3.0``, :func:`arm_controller.engines.switching.parse_switch`)
names the laws; each runs as a controller node ``controller_<law>``
(:func:`arm_controller.engines.switching.node_name`) started with ``autostart: false`` and
``standby: hot``. At start-up the switcher configures every one of them and activates
the first; only then does it subscribe to ``joint_states`` (the plant waits for that
subscription, so no state comes before a law commands). When a state's stamp reaches the
next switch time it deactivates the law in command and then activates the next one
(``change_state``); the lockstep plant waits for the command in between, so every step
is answered by exactly one law, and ``/controller_state`` says which.
"""

from __future__ import annotations

import struct
import sys
from dataclasses import dataclass, field
from typing import Any

from lifecycle_msgs.msg import Transition
from rclpy.node import Node
from sensor_msgs.msg import JointState

from arm_controller import wire
from arm_controller.controllers import registry
from arm_controller.engines.switching import Switch, node_name, parse_switch
from arm_controller.nodes import ros_params
from arm_controller.nodes.lifecycle_client import ANSWER_TIMEOUT_S, LifecycleClient
from arm_controller.nodes.runtime import run_node
from arm_controller.wire.qos import LOCKSTEP_QOS
from arm_sim.params import param

_STAMP = struct.Struct("<iI")  # the header stamp right after the 4-byte CDR header


@dataclass(frozen=True)
class SwitcherConfig:
    """The switcher's parameters."""

    schedule: str = field(default="", metadata=param("LAW:TIME,... : the first law from 0, each next from its "
                                                     "sim time on (e.g. pid:0,nftsmc_arbnn:3.0)"))
    answer_timeout: float = field(default=ANSWER_TIMEOUT_S, metadata=param(
        "wall s a law's lifecycle service may take to answer before its state is asked instead "
        "(an answer can be lost just after discovery)", minimum=0.0, minimum_open=True))


class SwitcherNode(Node):
    """Configures the laws' controller nodes, activates the first, and switches at the scheduled stamps."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("switcher", **node_options)
        ros_params.declare(self, SwitcherConfig)
        config = ros_params.read(self, SwitcherConfig)
        ros_params.refuse_changes(self, "the schedule is fixed once the switcher runs")
        self.switches: tuple[Switch, ...] = parse_switch(config.schedule, registry.controller_types(), "schedule")
        self.done = False
        self.exit_code = 0
        laws = list(dict.fromkeys(s.law for s in self.switches))
        self._lifecycle = {law: LifecycleClient(self, node_name(law), config.answer_timeout, on_update=self._pump)
                           for law in laws}
        self._queue: list[tuple[str, int]] = [(law, Transition.TRANSITION_CONFIGURE) for law in laws]
        self._queue.append((self.switches[0].law, Transition.TRANSITION_ACTIVATE))
        self._pending: LifecycleClient | None = None  # the law whose transition is in flight
        self._last = ""
        self._next = 1  # the next switch
        self._subscribed = False
        self.create_timer(0.05, self._pump)

    def _pump(self) -> None:
        """Send the next queued transition once the previous one is answered (and its service is up)."""
        if self._pending is not None:
            self._pending.poll()
            if self._pending.outcome is None:
                return
            succeeded, self._pending = self._pending.outcome, None
            if not succeeded:
                self.get_logger().error(f"a lifecycle transition failed: {self._last}")
                self.exit_code = wire.EXIT_RUN_FAILED
                self.done = True
                return
        if self._queue:
            law, transition = self._queue[0]
            client = self._lifecycle[law]
            if not client.ready():
                return
            self._queue.pop(0)
            self._last = f"{node_name(law)}: transition {transition}"
            self._pending = client
            client.change(transition)
            return
        if not self._subscribed:
            self._subscribed = True  # every law configured, the first active: let the run begin
            self.create_subscription(JointState, wire.relative(wire.JOINT_STATES), self._on_state, LOCKSTEP_QOS,
                                     raw=True)
            self.get_logger().info(f"'{self.switches[0].law}' commands; switches: "
                                   + ", ".join(f"{s.law} at {s.time_s:g} s" for s in self.switches[1:]))

    def _on_state(self, data: bytes) -> None:
        if self._next >= len(self.switches) or self._queue or self._pending is not None:
            return
        sec, nsec = _STAMP.unpack_from(data, 4)
        switch = self.switches[self._next]
        if sec * 1_000_000_000 + nsec < round(switch.time_s * 1e9):
            return
        before = self.switches[self._next - 1].law
        self._next += 1
        self.get_logger().info(f"switching {before} -> {switch.law} at stamp {sec}.{nsec:09d}")
        self._queue = [(before, Transition.TRANSITION_DEACTIVATE), (switch.law, Transition.TRANSITION_ACTIVATE)]
        self._pump()


def main() -> None:
    """``switcher`` executable."""
    sys.exit(run_node(SwitcherNode, None))


if __name__ == "__main__":
    main()
