"""The graph engine: plant, controller and recorder as separate ROS 2 processes.

One run = one private ROS domain (a :class:`DomainLease`, discovery limited to
localhost), three processes started with their effective parameter files, the plant
driving the lockstep until ``duration``, the recorder closing the bag after the last
step, the controller stopped by PID. The bag is then scored like an in-process run.

Layout of an experiment directory (``runs/<date-time>/`` by default)::

    <controller>-<trajectory>/         the rosbag2 bag: metadata.yaml, *.mcap
    params/<controller>-<trajectory>-{plant,controller}.yaml   effective parameters
    logs/<controller>-<trajectory>-{plant,controller,recorder}.log
"""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from arm_sim.params import to_parameters
from arm_sim.plant import PlantConfig

from arm_controller.bag import read_run
from arm_controller.config import ControllerConfig
from arm_controller.engine import RunFailed, RunResult, start_on_reference
from arm_controller.isolation import DomainLease
from arm_controller.processes import ManagedProcess

NODE_MODULES = {
    "plant": "arm_controller.nodes.plant_node",
    "controller": "arm_controller.nodes.controller_node",
    "recorder": "arm_controller.nodes.recorder_node",
}
_PROGRESS = re.compile(rb"step (\d+)/(\d+)")
# Flow control: the plant stays at most this many steps ahead of the recorder, well
# inside the publishers' history depth (1000), so a lagging recorder loses nothing.
MAX_LEAD_STEPS = 500
EXIT_MEANINGS = {2: "bad parameters", 3: "timeout (a command never came)", 4: "the plant state diverged"}


def write_parameter_file(path: Path, node: str, values: Mapping[str, Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
    path.write_text(yaml.safe_dump({node: {"ros__parameters": plain}}, sort_keys=False))
    return path


def _node_command(name: str, params_file: Path | None, overrides: Mapping[str, Any]) -> list[str]:
    cmd = [sys.executable, "-m", NODE_MODULES[name], "--ros-args"]
    if params_file is not None:
        cmd += ["--params-file", str(params_file)]
    for key, value in overrides.items():
        cmd += ["-p", f"{key}:={yaml.safe_dump(value, default_flow_style=True).strip().removesuffix('...').strip()}"]
    return cmd


def _tail(path: Path, lines: int = 5) -> str:
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(text[-lines:])


def run_graph(
    plant: PlantConfig,
    controller: ControllerConfig,
    output_dir: Path,
    progress: Callable[[int, int], None] | None = None,
    clock_period_steps: int = 10,
    composed: bool = False,
) -> tuple[RunResult, Path]:
    """Run one (controller, trajectory) through the graph; return the scored arrays and the bag.

    ``composed`` runs the same three nodes in one process on one executor
    (arm_controller.nodes.composed) instead of three processes.
    """
    name = f"{controller.controller_type}-{controller.trajectory}"
    bag = output_dir / name
    if bag.exists():
        raise RunFailed(f"{name}: {bag} exists already; choose another --output-dir")
    plant = start_on_reference(plant, controller.trajectory)
    steps = plant.steps
    node_params: dict[str, dict[str, Any]] = {
        "plant": {
            **to_parameters(plant), "expected_subscribers": 2, "clock_period_steps": clock_period_steps,
            "max_lead_steps": MAX_LEAD_STEPS,
        },
        "controller": to_parameters(controller),
        "recorder": {
            "output": str(bag), "expected_steps": steps,
            # /clock at steps 0, p, 2p, ... below `steps`; it may come after the lockstep.
            "expected_clock": -(-steps // clock_period_steps) if clock_period_steps > 0 else 0,
        },
    }
    files = {
        node: write_parameter_file(output_dir / "params" / f"{name}-{node}.yaml", node, values)
        for node, values in node_params.items()
    }
    logs = output_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    # A stalled graph must not hang the experiment: bound the run from outside too.
    budget = 60.0 + steps / 200.0
    started = time.perf_counter()
    with DomainLease() as lease:
        env = lease.env()
        if composed:
            log = {"plant": logs / f"{name}-composed.log"}
            cmd = [sys.executable, "-m", "arm_controller.nodes.composed", "--plant-params", str(files["plant"]),
                   "--controller-params", str(files["controller"]), "--recorder-params", str(files["recorder"])]
            with ManagedProcess(cmd, env=env, stdout=log["plant"], stderr=subprocess.PIPE) as proc:
                code = _run_plant(proc, {}, budget, log, name, progress)
            if code != 0:
                raise RunFailed(f"{name}: composed graph exited with status {code} "
                                f"({EXIT_MEANINGS.get(code, 'see log')}): {_tail(log['plant'], 2)}")
        else:
            log = {n: logs / f"{name}-{n}.log" for n in NODE_MODULES}
            _run_processes(files, env, log, budget, name, progress, steps)
    wall = time.perf_counter() - started
    if progress is not None:
        progress(steps, steps)
    result = read_run(bag)
    result.trajectory = controller.trajectory
    result.seed = plant.seed
    result.wall_s = wall
    result.engine = "composed" if composed else "graph"
    if result.steps != steps:
        raise RunFailed(f"{name}: the bag holds {result.steps} controller states, expected {steps}")
    return result, bag


def _run_processes(
    files: Mapping[str, Path], env: Mapping[str, str], log: Mapping[str, Path], budget: float, name: str,
    progress: Callable[[int, int], None] | None, steps: int,
) -> None:
    """Recorder, controller and plant as three processes; every one ended by PID."""
    def start(node: str, **streams: Any) -> ManagedProcess:
        cmd = _node_command(node, files[node], {})
        return ManagedProcess(cmd, env=env, stdout=log[node], stderr=streams.get("stderr", log[node]))

    with start("recorder") as recorder, start("controller") as ctrl:
        with start("plant", stderr=subprocess.PIPE) as plant_proc:
            plant_code = _run_plant(plant_proc, {"controller": ctrl, "recorder": recorder}, budget, log, name, progress)
        if plant_code != 0:
            meaning = EXIT_MEANINGS.get(plant_code, "see log")
            raise RunFailed(f"{name}: plant exited with status {plant_code} ({meaning}): {_tail(log['plant'], 2)}")
        try:
            recorder_code = recorder.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            recorder.stop()
            raise RunFailed(
                f"{name}: the recorder did not receive all {steps} steps: {_tail(log['recorder'], 2)}"
            ) from None
        if recorder_code != 0:
            raise RunFailed(f"{name}: recorder exited with status {recorder_code}: {_tail(log['recorder'], 2)}")
        ctrl.stop()


def _run_plant(
    proc: ManagedProcess, others: Mapping[str, ManagedProcess], budget: float, log: Mapping[str, Path], name: str,
    progress: Callable[[int, int], None] | None,
) -> int:
    """Follow the plant's stderr (log and progress) while waiting for it to end the run."""
    reader = threading.Thread(target=_follow, args=(proc, log["plant"], progress), daemon=True)
    reader.start()
    try:
        return _wait_plant(proc, others, budget, log, name)
    finally:
        reader.join(timeout=5.0)


def _wait_plant(
    plant: ManagedProcess, others: Mapping[str, ManagedProcess], budget: float, log: Mapping[str, Path], name: str
) -> int:
    """Wait for the plant to end the run; fail fast when another node dies first."""
    deadline = time.monotonic() + budget
    while True:
        try:
            return plant.wait(timeout=0.2)
        except subprocess.TimeoutExpired:
            pass
        for node, proc in others.items():
            code = proc.returncode
            # The recorder ends by itself (status 0) once it has every step, possibly
            # while the plant is still waiting for its last samples to be acknowledged.
            if code is not None and not (node == "recorder" and code == 0):
                plant.stop()
                raise RunFailed(f"{name}: the {node} exited early with status {code}: {_tail(log[node], 2)}")
        if time.monotonic() > deadline:
            plant.stop()
            raise RunFailed(f"{name}: the plant did not finish within {budget:.0f} s")


def _follow(proc: ManagedProcess, log: Path, progress: Callable[[int, int], None] | None) -> None:
    """Copy the plant's stderr to its log and turn its progress lines into callbacks."""
    stream = proc.popen.stderr
    assert stream is not None
    with log.open("ab") as out:
        for line in stream:
            out.write(line)
            match = _PROGRESS.search(line)
            if match and progress is not None:
                progress(int(match.group(1)), int(match.group(2)))
