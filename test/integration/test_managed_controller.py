"""The controller node as a managed (lifecycle) node, driven through its change_state / get_state services.

The controller runs as its own process on a leased domain with ``autostart: false``; a
probe node in this process plays the plant (publishes /joint_states, listens to the
commands and /controller_state) and the lifecycle manager (rclpy clients of
``/controller/change_state`` and ``/controller/get_state``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from graph_helpers import Graph, probe
from lifecycle_msgs.msg import Transition
from sensor_msgs.msg import JointState

from arm_controller.engines.experiment import load_controller
from arm_controller.engines.isolation import DomainLease
from arm_controller.nodes.lifecycle_client import LifecycleClient
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import JointStateCodec
from arm_controller.wire.qos import LOCKSTEP_QOS
from arm_msgs.msg import ControllerState
from arm_sim.params import to_parameters

NAMES = ("joint1", "joint2")
DT_NS = 100_000
QUIET = 0.5  # wall s: how long "no command" is watched for


class Manager:
    """The probe's lifecycle clients, plant role and recordings."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.lifecycle = LifecycleClient(node, "/controller")
        self.states = node.create_publisher(JointState, "joint_states", LOCKSTEP_QOS)
        self.codec = JointStateCodec(NAMES)
        self.commands: list[dict] = []
        self.controller_states: dict[int, Any] = {}  # stamp -> ControllerState
        node.create_subscription(JointState, "robot_joint_commands",
                                 lambda d: self.commands.append(self.codec.decode(d)), LOCKSTEP_QOS, raw=True)
        node.create_subscription(ControllerState, "controller_state", self._on_controller_state, LOCKSTEP_QOS)
        self.stamp = 0

    def _on_controller_state(self, msg: Any) -> None:
        self.controller_states[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg

    def _settle(self, what: str) -> None:
        def settled() -> bool:
            self.lifecycle.poll()
            return not self.lifecycle.busy

        self.node.spin_until(settled, what=what)

    def state(self) -> str:
        self.node.spin_until(self.lifecycle.ready, what="/controller's lifecycle services")
        self.lifecycle.ask_state()
        self._settle("an answer of /controller/get_state")
        assert self.lifecycle.state is not None
        return self.lifecycle.state

    def transition(self, transition_id: int) -> bool:
        self.node.spin_until(self.lifecycle.ready, what="/controller's lifecycle services")
        self.lifecycle.change(transition_id)
        self._settle(f"the outcome of transition {transition_id}")
        assert self.lifecycle.outcome is not None
        return self.lifecycle.outcome

    def send_state(self, q: tuple[float, float]) -> int:
        """Publish one /joint_states sample (the next stamp) and return its stamp."""
        self.stamp += DT_NS
        self.states.publish(self.codec.encode(self.stamp, q, (0.0, 0.0), (0.0, 0.0)))
        return self.stamp

    def answered(self, stamp: int) -> bool:
        self.node.spin_until(lambda: any(c["stamp"] == stamp for c in self.commands), what=f"the command for {stamp}")
        return True

    def silent(self, stamp: int) -> bool:
        deadline = time.monotonic() + QUIET
        self.node.spin_until(lambda: time.monotonic() > deadline, what="a quiet half second")
        return not any(c["stamp"] == stamp for c in self.commands)


def test_the_controller_walks_the_lifecycle_through_its_services(tmp_path: Path) -> None:
    config = load_controller(config_dir(), "pid", {})
    with DomainLease() as lease, Graph(tmp_path, lease) as g, probe(lease) as node:
        proc = g.start("controller", {**to_parameters(config), "autostart": False})
        m = Manager(node)
        assert m.state() == "unconfigured"
        s = m.send_state((0.1, 0.2))
        assert m.silent(s), "an unconfigured controller answered"

        assert m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.state() == "inactive"
        node.spin_until(lambda: m.states.get_subscription_count() >= 1, what="the controller's subscription")
        s = m.send_state((0.1, 0.2))
        assert m.silent(s), "an inactive controller answered"

        assert m.transition(Transition.TRANSITION_ACTIVATE)
        assert m.state() == "active"
        first = m.send_state((0.1, 0.2))
        assert m.answered(first)
        second = m.send_state((0.11, 0.2))
        assert m.answered(second)
        node.spin_until(lambda: {first, second} <= set(m.controller_states), what="two controller states")
        assert m.controller_states[first].dt == 0.0 and m.controller_states[second].dt > 0.0  # history from here

        assert m.transition(Transition.TRANSITION_DEACTIVATE)
        assert m.state() == "inactive"
        s = m.send_state((0.12, 0.2))
        assert m.silent(s), "a deactivated controller answered"

        # Activate again: history, integral reset (dt 0 again on the first state answered).
        assert m.transition(Transition.TRANSITION_ACTIVATE)
        again = m.send_state((0.13, 0.2))
        assert m.answered(again)
        node.spin_until(lambda: again in m.controller_states, what="the state after reactivation")
        assert m.controller_states[again].dt == 0.0

        assert m.transition(Transition.TRANSITION_DEACTIVATE)
        assert m.transition(Transition.TRANSITION_CLEANUP)
        assert m.state() == "unconfigured"
        node.spin_until(lambda: m.states.get_subscription_count() == 0, what="the subscription dropped")
        # A transition the state machine has not (activate from unconfigured) fails and changes nothing.
        assert not m.transition(Transition.TRANSITION_ACTIVATE)
        assert m.state() == "unconfigured"

        assert m.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert g.wait_exit("controller") == 0, g.log("controller")
        assert proc.returncode == 0
    log = g.log("controller")
    assert "configured on trajectory 'periodic'" in log and "inactive: no commands" in log


def test_a_bad_parameter_fails_configure_and_leaves_it_unconfigured(tmp_path: Path) -> None:
    config = load_controller(config_dir(), "pid", {})
    with DomainLease() as lease, Graph(tmp_path, lease) as g, probe(lease) as node:
        # command_joints that are not the joints: refused at configure (the law's config alone is valid).
        g.start("controller", {**to_parameters(config), "autostart": False, "command_joints": ["joint1", "elbow"]})
        m = Manager(node)
        assert m.state() == "unconfigured"
        assert not m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.state() == "unconfigured"
        assert m.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert g.wait_exit("controller") == 0
    (line,) = [x for x in g.log("controller").splitlines() if "configure failed" in x]
    assert "command_joints" in line and "elbow" in line


def test_autostart_with_a_bad_parameter_exits_2_in_one_line(tmp_path: Path) -> None:
    config = load_controller(config_dir(), "pid", {})
    with DomainLease() as lease, Graph(tmp_path, lease) as g:
        g.start("controller", {**to_parameters(config), "command_joints": ["joint1", "elbow"]})
        assert g.wait_exit("controller") == 2
    lines = [x for x in g.log("controller").splitlines() if x.strip()]
    assert len(lines) == 1 and "command_joints" in lines[0] and "Traceback" not in g.log("controller")

