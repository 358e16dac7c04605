"""arm_controller.wire: topic names, types and exit statuses once, free of rclpy; the one joint-order helper."""

from __future__ import annotations

import subprocess
import sys

import pytest

from arm_controller import wire
from arm_controller.cli import common as cli
from arm_controller.safety import joint_order
from arm_controller.wire import diagnostics
from arm_sim.params import ConfigError


def test_wire_imports_no_rclpy() -> None:
    code = "import sys, arm_controller.wire; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_topics_and_types() -> None:
    assert set(wire.RUN_TOPICS) == {*wire.LOCKSTEP_TOPICS, *wire.EVENT_TOPICS, *wire.REFERENCE_TOPICS, wire.CLOCK}
    assert all(wire.TOPIC_TYPES[t] == m for t, m in wire.RUN_TOPICS.items())
    assert wire.relative(wire.EFFORT_COMMANDS) == "effort_controller/commands"


def test_cli_reexports_exit_statuses() -> None:
    assert (cli.EXIT_OK, cli.EXIT_RUN_FAILED, cli.EXIT_BAD_INPUT) == (wire.EXIT_OK, wire.EXIT_RUN_FAILED, 2)


def test_joint_order_exact_and_subset() -> None:
    assert joint_order(["joint2", "joint1"], ["joint1", "joint2"]) == [1, 0]
    assert joint_order(["joint2", "joint1", "extra"], ["joint1", "joint2"]) is None
    assert joint_order(["joint2", "joint1", "extra"], ["joint1", "joint2"], exact=False) == [1, 0]
    assert joint_order(["joint1", "joint1"], ["joint1", "joint2"]) is None
    assert joint_order(["joint1"], ["joint1", "joint2"], exact=False) is None


def test_node_topics_follow_the_namespace_but_clock_and_diagnostics() -> None:
    assert wire.node_topic(wire.JOINT_STATES) == "joint_states"
    assert wire.node_topic(wire.RECORDER_PROGRESS) == "recorder_progress"
    assert wire.node_topic(wire.CLOCK) == "/clock"
    assert wire.node_topic(wire.DIAGNOSTICS) == "/diagnostics"


def test_recorded_names_back_to_namespace_and_topic() -> None:
    assert wire.split_namespace("/arm/joint_states") == ("/arm", "/joint_states")
    assert wire.split_namespace("/cell/arm/effort_controller/commands") == ("/cell/arm", "/effort_controller/commands")
    assert wire.split_namespace("/controller_state") == ("", "/controller_state")
    assert wire.split_namespace("/clock") == ("", "/clock")
    assert wire.split_namespace("/arm/clock") is None  # /clock is absolute: a remapped one is not the run's
    assert wire.split_namespace("/arm/joint_statesX") is None
    assert wire.split_namespace("arm/joint_states") is None  # recorded names are absolute
    assert wire.run_topic("/a/b/robot_joint_commands") == wire.COMMANDS


@pytest.mark.parametrize(("given", "expected"), [("", ""), ("/", ""), ("arm", "/arm"), ("/arm", "/arm"),
                                                 ("/cell_1/arm2", "/cell_1/arm2")])
def test_namespaces_are_normalised(given: str, expected: str) -> None:
    assert wire.check_namespace(given) == expected


@pytest.mark.parametrize("bad", ["/arm/", "/1arm", "/a-b", "//arm", "/a b"])
def test_bad_namespaces_are_one_line_naming_the_option(bad: str) -> None:
    with pytest.raises(ConfigError) as info:
        wire.check_namespace(bad, "--namespace")
    assert str(info.value).startswith("parameter '--namespace'") and repr(bad) in str(info.value)


def test_abort_status_is_read_from_the_own_plant_only() -> None:
    values = diagnostics.abort_values({"step": 3}, diagnostics.DIVERGED, 0.0003)
    other = diagnostics.encode(300_000, diagnostics.plant_status(diagnostics.ERROR, "run aborted: x", values,
                                                                 diagnostics.status_name("/arm2")))
    mine = diagnostics.encode(300_000, diagnostics.plant_status(diagnostics.ERROR, "run aborted: y", values,
                                                                diagnostics.status_name("/arm1/")))
    assert diagnostics.status_name("/") == diagnostics.NAME == "plant"
    assert diagnostics.aborted(other, "/arm1/plant") is None
    assert diagnostics.aborted(mine, "/arm1/plant") == (diagnostics.DIVERGED, 0.0003, "run aborted: y")
    assert diagnostics.aborted(mine) is None  # the plant of the root namespace is another one
