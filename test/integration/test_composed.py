"""arm_controller.nodes.composed, directly: the three nodes in one process, from parameter files.

``composed.main`` runs in this process on a leased domain (DomainLease, LOCALHOST
discovery), as the composed engine runs it in a child; a run of 50 steps is short.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from arm_controller.bags import runstatus
from arm_controller.bags.read import read_run
from arm_controller.cli.common import EXIT_BAD_INPUT
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import MAX_LEAD_STEPS, write_parameter_file
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.nodes import composed
from arm_controller.paths import config_dir
from arm_sim.params import to_parameters

STEPS = 50




def files(directory: Path, controller: dict[str, Any] | None = None) -> tuple[list[str], Path]:
    """The three parameter files of a 50-step pid run, as composed's arguments, and the bag's path."""
    plant = start_on_reference(load_plant(config_dir(), {"duration": STEPS * 1e-4}), "periodic")
    law = load_controller(config_dir(), "pid", {"trajectory": "periodic"})
    bag = directory / "bag"
    values = {
        "plant": {**to_parameters(plant), "expected_subscribers": 2, "clock_period_steps": 10,
                  "max_lead_steps": MAX_LEAD_STEPS},
        "controller": {**to_parameters(law), **(controller or {})},
        "recorder": {"output": str(bag), "expected_steps": STEPS, "expected_clock": STEPS // 10,
                     "controller_type": "pid", "trajectory": "periodic", "seed": 0, "duration": STEPS * 1e-4},
    }
    paths = {node: write_parameter_file(directory / f"{node}.yaml", node, v) for node, v in values.items()}
    argv = ["--plant-params", str(paths["plant"]), "--controller-params", str(paths["controller"]),
            "--recorder-params", str(paths["recorder"])]
    return argv, bag


def test_overrides_are_the_files_values_arrays_as_lists(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"m1": 2.5}},
                                    "plant": {"ros__parameters": {"seed": 3, "initial_position": [0.1, 0.2]}}}))
    given = {p.name: p.value for p in composed.overrides(path, "plant")}
    assert given == {"m1": 2.5, "seed": 3, "initial_position": [0.1, 0.2]}


def test_a_short_run_records_a_complete_bag(leased: DomainLease, tmp_path: Path) -> None:
    argv, bag = files(tmp_path)
    assert composed.main(argv) == 0
    status = runstatus.read_status(bag)
    assert status is not None and status.status == "complete" and status.recorded_steps == STEPS
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for connection, _t, _raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    for topic in ("/joint_states", "/robot_joint_commands", "/controller_state"):
        assert counts[topic] == STEPS, (topic, counts)
    assert counts["/clock"] == STEPS // 10


def test_ros_arguments_put_all_three_nodes_under_a_namespace(leased: DomainLease, tmp_path: Path) -> None:
    argv, bag = files(tmp_path)
    assert composed.main([*argv, "--ros-args", "-r", "__ns:=/cell/arm"]) == 0
    with Reader(bag) as reader:
        topics = {connection.topic for connection in reader.connections}
    assert topics == {"/cell/arm/joint_states", "/cell/arm/robot_joint_commands", "/cell/arm/controller_state",
                      "/clock", "/cell/arm/robot_description", "/tf"}
    plant = start_on_reference(load_plant(config_dir(), {"duration": STEPS * 1e-4}), "periodic")
    ref = run_inprocess(plant, load_controller(config_dir(), "pid", {"trajectory": "periodic"}))
    result = read_run(bag)
    assert result.steps == STEPS and all(np.array_equal(result.signals[k], v) for k, v in ref.signals.items())


def test_a_mistyped_parameter_is_one_line_and_exit_2(leased: DomainLease, tmp_path: Path,
                                                    capfd: pytest.CaptureFixture[str]) -> None:
    argv, _bag = files(tmp_path, {"kpp": [1.0, 1.0]})
    assert composed.main(argv) == EXIT_BAD_INPUT
    err = [line for line in capfd.readouterr().err.splitlines() if line.startswith("composed:")]
    assert len(err) == 1 and "'kpp'" in err[0] and "kp" in err[0], err


def test_a_missing_parameter_file_is_one_line_and_exit_2(leased: DomainLease, tmp_path: Path,
                                                        capfd: pytest.CaptureFixture[str]) -> None:
    argv, bag = files(tmp_path)
    argv[argv.index("--plant-params") + 1] = str(tmp_path / "none.yaml")
    assert composed.main(argv) == EXIT_BAD_INPUT
    err = [line for line in capfd.readouterr().err.splitlines() if line.startswith("composed:")]
    assert len(err) == 1 and "none.yaml" in err[0] and "cannot read" in err[0], err
    # The recorder, made first, has opened its bag by then: it is closed as not complete.
    status = runstatus.read_status(bag)
    assert status is not None and not status.complete, status
