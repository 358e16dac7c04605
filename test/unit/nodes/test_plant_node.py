"""arm_controller.nodes.plant: ``mode`` picks the node; each declares only its mode's parameters.

In-process nodes on a context of their own (a leased domain, LOCALHOST discovery).
"""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from arm_controller.nodes.plant.config import LockstepConfig, PlantNodeConfig, RealtimeConfig
from arm_controller.nodes.plant_node import LockstepPlantNode, RealtimePlantNode, make_plant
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
