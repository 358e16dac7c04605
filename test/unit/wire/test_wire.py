"""arm_controller.wire: topic names, types and exit statuses once, free of rclpy; the one joint-order helper."""

from __future__ import annotations

import subprocess
import sys

from arm_controller import wire
from arm_controller.cli import common as cli
from arm_controller.safety import joint_order


def test_wire_imports_no_rclpy() -> None:
    code = "import sys, arm_controller.wire; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_topics_and_types() -> None:
    assert set(wire.RUN_TOPICS) == {*wire.LOCKSTEP_TOPICS, *wire.EVENT_TOPICS, wire.CLOCK}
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
