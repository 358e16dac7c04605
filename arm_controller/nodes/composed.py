"""``composed``: plant, controller and recorder in ONE process on one executor.

The very same node classes as the separate executables, given their parameters as
overrides, spun together on one EventsExecutor: the lockstep then crosses no process
boundary (Fast DDS still carries every message, so the bag and the topics are exactly
those of the multi-process graph). The process ends when the plant has run
``duration`` and the recorder has closed the bag; its exit status is the plant's, or the
controller's when its law failed (7).

    python -m arm_controller.nodes.composed --plant-params P.yaml --controller-params C.yaml \\
        --recorder-params R.yaml [--ros-args -r __ns:=/arm ...]

ROS arguments after ``--ros-args`` apply to all three nodes, as rcl's global arguments
(a namespace, remaps, ``use_sim_time``); the parameter files stay per node.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.parameter import Parameter

from arm_controller.errors import describe_os_error
from arm_controller.nodes import ros_params
from arm_controller.nodes.controller_node import ControllerNode
from arm_controller.nodes.plant_node import make_plant
from arm_controller.nodes.recorder_node import RecorderNode
from arm_controller.nodes.runtime import (
    StopFlag,
    close_nodes,
    init_rclpy,
    spin_while,
)
from arm_controller.wire import EXIT_BAD_INPUT
from arm_sim import params
from arm_sim.params import ConfigError


def overrides(path: Path, node: str) -> list[Parameter[Any]]:
    """``node``'s parameters in the file ``path``, as rclpy parameter overrides."""
    values = params.read_parameter_file(path, node)
    return [Parameter(k, value=list(v) if isinstance(v, tuple) else v) for k, v in values.items()]


def main(argv: Sequence[str] | None = None) -> int:
    """Run plant, controller and recorder in this process; the exit status."""
    parser = argparse.ArgumentParser(prog="composed", description=__doc__.split("\n")[0])
    parser.add_argument("--plant-params", type=Path, required=True)
    parser.add_argument("--controller-params", type=Path, required=True)
    parser.add_argument("--recorder-params", type=Path, required=True)
    given = list(sys.argv[1:] if argv is None else argv)
    ros_args = given[given.index("--ros-args"):] if "--ros-args" in given else []
    args = parser.parse_args(given[: len(given) - len(ros_args)])

    stop = StopFlag()
    with stop.installed():
        if not init_rclpy(["composed", *ros_args]):
            return EXIT_BAD_INPUT
        return _run(args, stop)


def _run(args: argparse.Namespace, stop: StopFlag) -> int:
    """Build the three nodes, spin them until the run ends, a signal comes or the parent dies."""
    nodes: list[Any] = []
    code = 0
    try:
        recorder = RecorderNode(parameter_overrides=overrides(args.recorder_params, "recorder"))
        nodes.append(recorder)
        controller = ControllerNode(parameter_overrides=overrides(args.controller_params, "controller"))
        nodes.append(controller)
        plant = make_plant(parameter_overrides=overrides(args.plant_params, "plant"))
        nodes.append(plant)
        for node in nodes:
            ros_params.refuse_undeclared(node)  # a mistyped parameter must not run the default
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        # After the plant's last step the recorder may still be draining the bag's tail.
        # An aborted run (plant exit status != 0) ends at once; the recorder closes in close().
        spin_while(executor, plant, lambda: rclpy.ok() and not stop.requested and not controller.done and not (
            plant.done and (recorder.done or plant.exit_code != 0)))
        if controller.done:  # its law failed: the controller said why (wire.LAW_FAILED), its status is the run's
            # ... and on /diagnostics, so the recorder closes the bag as failed.
            deadline = time.monotonic() + 0.5
            spin_while(executor, plant, lambda: rclpy.ok() and not recorder.done and time.monotonic() < deadline)
            return controller.exit_code
        if plant.exit_code != 0 and not stop.requested:
            # Let the plant's abort diagnostic reach the recorder, so the bag's run status
            # says why (diverged, timed out) instead of "interrupted".
            deadline = time.monotonic() + 0.5
            spin_while(executor, plant, lambda: rclpy.ok() and recorder.aborted is None
                       and time.monotonic() < deadline)
        code = plant.exit_code
    except (ConfigError, ParameterException, InvalidParameterTypeException) as exc:
        print(f"composed: {exc}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except OSError as exc:  # a parameter file that cannot be read, a bag that cannot be created
        print(f"composed: {describe_os_error(exc)}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    finally:
        if stop.signum and nodes:
            nodes[-1].get_logger().info(f"stopping: {stop.reason}")
        close_nodes(list(reversed(nodes)), stop)
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
