"""The study's runs: in-process runs in worker processes, and the graph spot check.

:func:`execute` runs a plan's tasks on ``jobs`` processes (started by spawn; each worker
imports this module and runs :func:`run_task`) or on a dask cluster (``--scheduler``:
the configs are read here, :func:`run_resolved` runs there); :func:`graph_spot_check` runs short
cells through the ROS graph and compares them sample by sample with the in-process
engine.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from arm_controller.analysis.metrics import score_run
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.engines.pool import Executor
from arm_controller.result import RunResult
from arm_controller.study.plan import GRAPH_CELLS, PICK, TRANSIENT_WINDOW, Settings, Task
from arm_controller.study.results import GraphCheck, TaskResult
from arm_sim.plant import PlantConfig

COMPARED_SIGNALS = ("position", "velocity", "effort", "reference_position", "sliding_surface", "u_tde", "u_nn")


def _extra_metrics(task: Task, result: RunResult) -> dict[str, float]:
    """Numbers beyond the tables: effort, NN weights, pick-and-place transients."""
    t = result.time
    e = result["position"] - result["reference_position"]
    u = result["effort"]
    extra: dict[str, float] = {}
    for j in range(2):
        extra[f"effort_rms_{j + 1}"] = float(np.sqrt(np.mean(u[:, j] ** 2)))
        extra[f"max_abs_error_{j + 1}"] = float(np.max(np.abs(e[:, j])))
    if result.records_weights:  # a law with adaptive weights (the proposed one among the paper's)
        w = result.nn_weight_norm
        late = t >= min(1.0, 0.5 * float(t[-1]))
        extra["nn_weight_norm_final"] = float(w[-1])
        extra["nn_weight_norm_max"] = float(np.max(w))
        extra["nn_weight_range_after_1s"] = float(np.ptp(w[late])) if late.any() else 0.0
        extra["nn_weight_variation_rate"] = float(np.sum(np.abs(np.diff(w))) / max(float(t[-1] - t[0]), 1e-12))
    if task.group == "pick_and_place":
        # Only windows the run reaches (a short run has no transients to measure).
        for name, start in (("grasp", PICK.grasp), ("release", PICK.release)):
            window = (t >= start) & (t < start + TRANSIENT_WINDOW)
            for j in range(2):
                if window.any():
                    extra[f"{name}_peak_error_{j + 1}"] = float(np.max(np.abs(e[window, j])))
        carry = (t >= PICK.carry[0]) & (t < PICK.carry[1])
        for j in range(2):
            if carry.any():
                extra[f"carry_rmse_{j + 1}"] = float(np.sqrt(np.mean(e[carry, j] ** 2)))
    return extra


def run_task(task: Task, duration: float, directory: Path) -> TaskResult:
    """One run (in a worker process): configuration, in-process engine, scores."""
    return run_resolved(*resolve(task, duration, directory))


def resolve(task: Task, duration: float, directory: Path) -> tuple[Task, PlantConfig, ControllerConfig]:
    """The task with its plant and controller configs read from ``directory`` (here, not on a worker)."""
    plant = load_plant(directory, {**dict(task.plant), "duration": duration, "seed": task.seed})
    control = load_controller(directory, task.controller, {**dict(task.control), "trajectory": task.trajectory})
    return task, plant, control


def run_resolved(task: Task, plant: PlantConfig, control: ControllerConfig) -> TaskResult:
    """One run of resolved configs (on any worker: it reads no file), scored."""
    nan2 = (float("nan"), float("nan"))
    try:
        result = run_inprocess(plant, control)
    except RunFailed as exc:
        return TaskResult(task, nan2, nan2, {}, 0.0, 0, error=str(exc))
    scores = score_run(result)
    return TaskResult(task, scores.position, scores.velocity, _extra_metrics(task, result), result.wall_s,
                      result.steps, result=result if task.keep else None)


def _run_packed(args: tuple[Task, float, Path]) -> TaskResult:
    return run_task(*args)


def _run_resolved_packed(args: tuple[Task, PlantConfig, ControllerConfig]) -> TaskResult:
    return run_resolved(*args)


def execute(tasks: Sequence[Task], settings: Settings,
            progress: Callable[[int, int, float], None] | None = None) -> list[TaskResult]:
    """Run ``tasks`` on ``settings.jobs`` processes, or on the dask cluster at
    ``settings.scheduler`` (configs read here, runs there); results in task order."""
    # Longest first (the proposed controller costs most) keeps the workers busy to the end.
    cost = {"nftsmc_arbnn": 4, "nftsmc_tde": 3, "nftsmc": 2, "pid": 1}
    order = sorted(range(len(tasks)), key=lambda i: -cost.get(tasks[i].controller, 1))
    results: dict[Task, TaskResult] = {}
    started = time.perf_counter()
    with Executor(settings.jobs, settings.scheduler) as executor:
        if settings.scheduler:
            resolved = [resolve(tasks[i], settings.duration, settings.config) for i in order]
            done = executor.map_unordered(_run_resolved_packed, resolved)
        else:
            done = executor.map_unordered(_run_packed, [(tasks[i], settings.duration, settings.config) for i in order])
        for n, (_, r) in enumerate(done, 1):
            results[r.task] = r
            if progress:
                progress(n, len(tasks), time.perf_counter() - started)
    return [results[t] for t in tasks]


def graph_spot_check(settings: Settings) -> list[GraphCheck]:
    """The first ``graph_cells`` of :data:`GRAPH_CELLS` through the graph and in process."""
    from arm_controller.engines.graph import run_graph  # starts ROS processes; imports no rclpy itself

    checks = []
    for controller, trajectory in GRAPH_CELLS[: settings.graph_cells]:
        plant = load_plant(settings.config, {"duration": settings.graph_duration, "seed": 0})
        control = load_controller(settings.config, controller, {"trajectory": trajectory})
        started = time.perf_counter()
        try:
            with tempfile.TemporaryDirectory(prefix="arm-study-graph-") as tmp:
                graph, _ = run_graph(plant, control, Path(tmp) / "run")
        except (RunFailed, OSError) as exc:
            checks.append(GraphCheck(controller, trajectory, settings.graph_duration, 0, False, float("nan"),
                                     float("nan"), {}, {}, time.perf_counter() - started, error=str(exc)))
            continue
        wall = time.perf_counter() - started
        local = run_inprocess(plant, control)
        same = graph.steps == local.steps
        worst = 0.0
        if same:
            for name in (n for n in COMPARED_SIGNALS if n in local.signals):  # a plugin's terms differ
                a, b = graph[name], local[name]
                same = same and bool(np.array_equal(a.view(np.int64), b.view(np.int64)))
                worst = max(worst, float(np.max(np.abs(a - b))) if a.size else 0.0)
        gs, ls = score_run(graph), score_run(local)
        diff = max(abs(x - y) for x, y in zip(gs.position + gs.velocity, ls.position + ls.velocity, strict=True))
        checks.append(GraphCheck(controller, trajectory, settings.graph_duration, graph.steps, same,
                                 worst if graph.steps == local.steps else float("nan"), diff, gs.as_dict(),
                                 ls.as_dict(), wall))
    return checks

