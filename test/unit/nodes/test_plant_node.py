"""arm_controller.nodes.plant: ``mode`` picks the node; each declares only its mode's parameters.

In-process nodes on a context of their own (a leased domain, LOCALHOST discovery).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy
from std_msgs.msg import String

from arm_controller.nodes.plant.config import LockstepConfig, PlantNodeConfig, RealtimeConfig
from arm_controller.nodes.plant_node import LockstepPlantNode, RealtimePlantNode, make_plant
from arm_controller.nodes.runtime import spin_while
from arm_controller.wire.qos import DESCRIPTION_QOS
from arm_sim.params import ConfigError, schema
from arm_sim.plant import PlantConfig


def _names(cls: type) -> set[str]:
    return {p.name for p in schema(cls)}


def _plant(context: Context, namespace: str = "", **values: Any) -> Any:
    return make_plant(context=context, start_parameter_services=False, namespace=namespace,
                      parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])


def test_the_configs_split_the_fields_between_the_modes() -> None:
    common, lockstep, realtime = _names(PlantNodeConfig), _names(LockstepConfig), _names(RealtimeConfig)
    assert not (common & lockstep) and not (common & realtime) and not (lockstep & realtime)
    assert {"effort_limit", "joint_names", "graph_nodes", "mode"} <= common
    assert {"max_lead_steps", "command_timeout", "clock_period_steps"} <= lockstep
    assert {"publish_rate", "watchdog_timeout", "command_max_age", "diagnostics_period"} <= realtime


@pytest.mark.parametrize(("mode", "cls", "own", "other"), [
    ("lockstep", LockstepPlantNode, LockstepConfig, RealtimeConfig),
    ("realtime", RealtimePlantNode, RealtimeConfig, LockstepConfig),
])
def test_mode_picks_the_node_which_declares_only_its_parameters(context: Context, mode: str, cls: type,
                                                                 own: type, other: type) -> None:
    node = _plant(context, mode=mode)
    try:
        assert type(node) is cls and mode == node.MODE
        declared = set(node._parameters)
        assert _names(PlantConfig) | _names(PlantNodeConfig) | _names(own) <= declared
        assert not declared & _names(other)
        assert node.get_parameter("mode").value == mode
    finally:
        node.destroy_node()


def test_lockstep_is_the_default(context: Context) -> None:
    node = _plant(context)
    try:
        assert type(node) is LockstepPlantNode
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("values", "fragments"), [
    ({"publish_rate": 500.0}, ["'publish_rate'", "realtime plant only", "mode 'lockstep'", "mode:=realtime"]),
    ({"mode": "realtime", "max_lead_steps": 5}, ["'max_lead_steps'", "lockstep plant only", "mode:=lockstep"]),
    ({"mode": "realtime", "joints": ["joint1", "jointX"]}, ["'joints'", "permutation", "node 'plant'"]),
    ({"mode": "turbo"}, ["'mode'", "'turbo'", "lockstep, realtime"]),
])
def test_a_parameter_of_the_other_mode_is_one_clear_line(context: Context, values: dict[str, Any],
                                                         fragments: list[str]) -> None:
    with pytest.raises(ConfigError) as info:
        _plant(context, **values).destroy_node()
    message = str(info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_the_topics_follow_the_namespace_but_clock_and_diagnostics(context: Context) -> None:
    node = _plant(context, "/cell/arm")
    try:
        assert node.state_pub.topic_name == "/cell/arm/joint_states"
        assert node.command_sub.topic_name == "/cell/arm/robot_joint_commands"
        assert node.array_sub.topic_name == "/cell/arm/effort_controller/commands"
        assert isinstance(node, LockstepPlantNode) and node.clock_pub.topic_name == "/clock"
        assert node.diag_pub.topic_name == "/diagnostics"
        assert node.status_name == "/cell/arm/plant"
    finally:
        node.destroy_node()


TWO_LINK = (Path(__file__).resolve().parents[3] / "urdf" / "two_link.urdf").read_text()


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_the_plant_publishes_its_urdf_latched_and_takes_its_joint_names(context: Context, mode: str) -> None:
    """robot_description as robot_state_publisher expects it: std_msgs/String, transient local (a late
    subscriber gets it), under the node's namespace; the joint names are the URDF's."""
    node = _plant(context, namespace="/cell", mode=mode)
    listener = Node("listener", context=context, start_parameter_services=False, namespace="/cell")
    got: list[str] = []
    try:
        assert node.description_pub.topic_name == "/cell/robot_description"
        assert node.description_pub.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL
        assert node.arm.name == "two_link" and node.node_config.joint_names == ("joint1", "joint2")
        listener.create_subscription(String, "robot_description", lambda m: got.append(m.data), DESCRIPTION_QOS)
        executor = EventsExecutor(context=context)
        executor.add_node(listener)
        deadline = time.monotonic() + 20.0
        spin_while(executor, listener, lambda: not got and time.monotonic() < deadline, period=0.05)
        executor.shutdown(timeout_sec=1.0)
    finally:
        listener.destroy_node()
        node.destroy_node()
    assert got == [TWO_LINK]


def test_the_urdf_or_the_robot_description_parameter_chooses_the_arm(context: Context, tmp_path: Path) -> None:
    copy = tmp_path / "mine.urdf"
    copy.write_text(TWO_LINK.replace('name="two_link"', 'name="mine"'))
    for values, name in (({"urdf": str(copy)}, "mine"), ({"urdf": "ur5e", "robot_description": TWO_LINK}, "two_link")):
        node = _plant(context, **values)
        try:
            assert node.arm.name == name
        finally:
            node.destroy_node()


@pytest.mark.parametrize(("values", "message"), [
    ({"urdf": "ur5e"}, "parameter 'urdf': "),
    ({"urdf": "nothing"}, "parameter 'urdf': got 'nothing'; expected a shipped arm"),
    ({"robot_description": "<robot"}, "parameter 'robot_description': URDF text: is not a URDF"),
    ({"joint_names": ["a", "b"]}, "parameter 'joint_names': got ['a', 'b']; the arm "),
])
def test_an_arm_the_plant_cannot_simulate_is_one_line(context: Context, values: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        _plant(context, **values)
    text = str(caught.value)
    assert text.startswith("node 'plant': ") and message in text and "\n" not in text, text


def test_the_default_arm_takes_the_model_parameters_an_explicit_urdf_must_agree(context: Context) -> None:
    node = _plant(context, m1=3.0)  # the paper's arm as its parameters configure it
    try:
        assert node.arm.name == "two_link" and node.config.m1 == 3.0
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match=r"parameter 'urdf': .*its dynamics differ"):
        _plant(context, m1=3.0, urdf="two_link")


def _per_joint_plant(joints: int) -> dict[str, Any]:
    """The plant's per-joint parameters for an arm of ``joints`` joints (each the paper's first value)."""
    defaults = PlantConfig()
    return {p.name: [float(getattr(defaults, p.name)[0])] * joints for p in schema(PlantConfig)
            if p.spec.per_joint and p.name not in ("initial_position", "initial_velocity")}


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
@pytest.mark.parametrize(("urdf", "joints"), [("three_link.urdf", 3), ("ur5e.urdf", 6)])
def test_the_models_urdf_is_the_plants_arm_with_its_joints(context: Context, mode: str, urdf: str,
                                                           joints: int) -> None:
    """model_urdf set and no urdf given: the plant simulates and shows that arm, on its n joints; the
    per-joint node parameters default to n values, and a command of another size is refused and counted."""
    node = _plant(context, mode=mode, model_urdf=urdf, **_per_joint_plant(joints))
    try:
        names = node.arm.joint_names
        assert len(names) == joints == node.plant.joints and node.node_config.joint_names == names
        assert node.node_config.effort_limit == (0.0,) * joints
        if mode == "realtime":
            assert node.realtime.joints == names and node.realtime.brake_damping == (5.0,) * joints
            assert list(node.get_parameter("brake_damping").value) == [5.0] * joints
        # The parameters read back as the node runs them (ros2 param get), and stay fixed.
        assert list(node.get_parameter("joint_names").value) == list(names)
        assert list(node.get_parameter("effort_limit").value) == [0.0] * joints
        (refused,) = node.set_parameters([Parameter("effort_limit", value=[1.0] * joints)])
        assert not refused.successful and "fixed during a run" in refused.reason
        effort = tuple(float(j) for j in range(joints))
        assert node.guard.check(names, effort) == effort
        assert node.guard.check(names[:2], effort[:2]) is None
        assert node.guard.check(names, (*effort, 1.0)) is None
        assert node.refusals.counts == {"wrong_length": 2}
        reversed_order = node.guard.check(names[::-1], effort[::-1])
        assert reversed_order == effort  # by name, into the plant's order
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("values", "message"), [
    ({"effort_limit": [1.0, 1.0]}, "parameter 'effort_limit': got 2 values [1.0, 1.0]; expected a list of 3 floats"),
    ({"mode": "realtime", "brake_damping": [5.0, 5.0]}, "parameter 'brake_damping': got 2 values [5.0, 5.0]; "
                                                        "expected a list of 3 floats"),
    ({"mode": "realtime", "joints": ["joint1", "joint2"]}, "parameter 'joints': got 2 values"),
    ({"urdf": "two_link"}, "parameter 'urdf': "),
])
def test_on_three_joints_a_parameter_for_another_arm_is_one_line(context: Context, values: dict[str, Any],
                                                                 message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        _plant(context, model_urdf="three_link.urdf", **_per_joint_plant(3), **values)
    text = str(caught.value)
    assert text.startswith("node 'plant': ") and message in text and "\n" not in text, text
    if "urdf" in values:
        assert "the arm must be that URDF" in text and "model_urdf 'three_link.urdf'" in text, text
