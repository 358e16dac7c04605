"""use_sim_time and flow control together: no combination holds the graph at step 0 (issue 11).

With flow control (``max_lead_steps``) the plant starts only once the recorder says it is
ready on ``recorder_progress``; with ``use_sim_time`` a node's ROS clock stands still
until ``/clock`` comes, and ``/clock`` comes only from the running plant. Every
combination of use_sim_time on the plant, the controller and the recorder, with flow
control on and off, runs to a complete bag here: the three nodes in this process on one
executor (as ``composed`` runs them), each combination under a namespace of its own on
one leased domain, 100 steps each. One graph of three processes with sim time everywhere
and flow control on (what the launch file runs) is checked too.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from graph_helpers import Graph, plant_values
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.parameter import Parameter

from arm_controller.bags.read import read_run
from arm_controller.bags.runstatus import read_status
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import MAX_LEAD_STEPS
from arm_controller.engines.inprocess import start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.nodes.controller_node import ControllerNode
from arm_controller.nodes.plant_node import make_plant
from arm_controller.nodes.recorder_node import RecorderNode
from arm_controller.nodes.runtime import spin_while
from arm_controller.paths import config_dir
from arm_sim.params import to_parameters

DURATION = 0.01  # s of sim time: 100 steps
CLOCK_PERIOD_STEPS = 10
DEADLINE = 20.0  # wall s: a combination that has not finished by then is held (deadlocked)
COMBINATIONS = list(itertools.product((False, True), repeat=4))  # sim time: plant, controller, recorder; flow


def _label(combo: tuple[bool, bool, bool, bool]) -> str:
    plant, controller, recorder, flow = combo
    sim = [n for n, on in (("plant", plant), ("controller", controller), ("recorder", recorder)) if on]
    return f"sim_time[{'+'.join(sim) or 'none'}]-flow_{'on' if flow else 'off'}"


def _overrides(values: dict[str, Any]) -> list[Parameter[Any]]:
    return [Parameter(k, value=list(v) if isinstance(v, tuple) else v) for k, v in values.items()]


@pytest.fixture(scope="module")
def configs() -> Iterator[tuple[Any, Any]]:
    controller = load_controller(config_dir(), "nftsmc_tde", {})
    plant = start_on_reference(load_plant(config_dir(), {"duration": DURATION}), controller.trajectory)
    yield plant, controller


@pytest.mark.parametrize("combo", COMBINATIONS, ids=[_label(c) for c in COMBINATIONS])
def test_sim_time_with_flow_control_never_holds_the_run(context: Context, configs: tuple[Any, Any],
                                                        tmp_path: Path, combo: tuple[bool, bool, bool, bool]) -> None:
    plant_cfg, controller_cfg = configs
    plant_sim, controller_sim, recorder_sim, flow = combo
    steps = plant_cfg.steps
    namespace = f"/combo{COMBINATIONS.index(combo)}"
    bag = tmp_path / "bag"
    common = {"context": context, "namespace": namespace, "start_parameter_services": False}
    recorder = RecorderNode(**common, parameter_overrides=_overrides({
        "output": str(bag), "expected_steps": steps, "expected_clock": steps // CLOCK_PERIOD_STEPS,
        "use_sim_time": recorder_sim}))
    controller = ControllerNode(**common, parameter_overrides=_overrides(
        {**to_parameters(controller_cfg), "use_sim_time": controller_sim}))
    plant = make_plant(**common, parameter_overrides=_overrides({
        **to_parameters(plant_cfg), "expected_subscribers": 2, "clock_period_steps": CLOCK_PERIOD_STEPS,
        "max_lead_steps": MAX_LEAD_STEPS if flow else 0, "use_sim_time": plant_sim, "startup_timeout": DEADLINE}))
    nodes = [recorder, controller, plant]
    executor = EventsExecutor(context=context)
    try:
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + DEADLINE
        spin_while(executor, plant, lambda: not (plant.done and recorder.done) and time.monotonic() < deadline)
        assert plant.done and recorder.done, (
            f"held at plant step {plant.plant.step_index}/{steps}, recorder {recorder.counts} "
            f"({_label(combo)})")
        assert plant.exit_code == 0
        assert recorder.get_parameter("use_sim_time").value is recorder_sim
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in reversed(nodes):
            node.close()
            node.destroy_node()
    status = read_status(bag)
    assert status is not None and status.complete, status
    assert read_run(bag).steps == steps


def test_three_processes_with_sim_time_and_flow_control_complete(tmp_path: Path, configs: tuple[Any, Any]) -> None:
    """What the launch file runs: use_sim_time on every node, flow control on, under a namespace."""
    plant_cfg, controller_cfg = configs
    steps = plant_cfg.steps
    bag = tmp_path / "bag"
    ros_args = ["-r", "__ns:=/launched"]
    with DomainLease() as lease, Graph(tmp_path / "graph", lease) as g:
        for node, values in (
            ("recorder", {"output": str(bag), "expected_steps": steps,
                          "expected_clock": steps // CLOCK_PERIOD_STEPS}),
            ("controller", to_parameters(controller_cfg)),
            ("plant", plant_values(plant_cfg, expected_subscribers=2, clock_period_steps=CLOCK_PERIOD_STEPS,
                                   max_lead_steps=MAX_LEAD_STEPS)),
        ):
            g.start(node, {**values, "use_sim_time": True}, ros_args=ros_args, key=f"/launched/{node}")
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.wait_exit("recorder") == 0, g.log("recorder")
    status = read_status(bag)
    assert status is not None and status.complete, status
    assert read_run(bag).steps == steps
    params = yaml.safe_load((tmp_path / "graph" / "plant.yaml").read_text())
    assert params["/launched/plant"]["ros__parameters"]["use_sim_time"] is True
