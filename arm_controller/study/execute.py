"""The study's runs: on the batch engine (or in-process in worker processes), and the graph spot check.

:func:`execute` runs a plan's tasks on the batch engine (:mod:`arm_controller.engines.batch`,
``jobs`` threads; a law without a compiled kernel in process) or, with ``engine:
inprocess``, on ``jobs`` processes (started by spawn; each worker imports this module and
runs :func:`run_task`), or on a dask cluster (``--scheduler``: the configs are read here,
:func:`run_resolved` runs there, in process); all give the same numbers.
:func:`graph_spot_check` runs short cells through the ROS graph and compares them sample
by sample with the in-process engine.

A dask cluster lost mid-study (:class:`~arm_controller.engines.pool.ClusterLost`) raises
:class:`StudyIncomplete`, which carries the runs that came back.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from arm_controller.analysis.metrics import score_run
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines import budget
from arm_controller.engines.batch import Job, Outcome, limited_threads, run_batch, unsupported
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.engines.pool import ClusterLost, Executor
from arm_controller.result import RunResult
from arm_controller.study.plan import GRAPH_CELLS, PICK, TRANSIENT_WINDOW, Settings, Task
from arm_controller.study.results import GraphCheck, TaskResult
from arm_sim.plant import PlantConfig

# Runs kept whole for the figures (every signal, ~250 B per step each) go through the batch
# engine a few at a time.
KEPT_CHUNK = 4

# Relative cost of a run per law, to start the longest first.
COST = {"nftsmc_arbnn": 4, "nftsmc_tde": 3, "nftsmc": 2, "pid": 1}
class StudyIncomplete(Exception):
    """The runs stopped before the plan was done (the dask cluster was lost): ``results``
    holds those that finished, in task order; the message says why."""

    def __init__(self, reason: str, results: list[TaskResult]) -> None:
        super().__init__(reason)
        self.results = results


COMPARED_SIGNALS = ("position", "velocity", "effort", "reference_position", "sliding_surface", "u_tde", "u_nn")


def _extra_metrics(task: Task, result: RunResult) -> dict[str, float]:
    """Numbers beyond the tables: effort, NN weights, pick-and-place transients."""
    e = result["position"] - result["reference_position"]
    weights = result.nn_weight_norm if result.records_weights else None
    return extra_metrics(task, result.time, e, result["effort"], weights)


def extra_metrics(task: Task, t: np.ndarray, e: np.ndarray, u: np.ndarray, w: np.ndarray | None) -> dict[str, float]:
    """:func:`_extra_metrics` from the arrays: time, position error q - qd, command U, NN weight norm
    (None: the law records no weights)."""
    extra: dict[str, float] = {}
    for j in range(2):
        extra[f"effort_rms_{j + 1}"] = float(np.sqrt(np.mean(u[:, j] ** 2)))
        extra[f"max_abs_error_{j + 1}"] = float(np.max(np.abs(e[:, j])))
    if w is not None:  # a law with adaptive weights (the proposed one among the paper's)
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


def run_task(task: Task, duration: float, directory: Path, log_dir: Path | None = None) -> TaskResult:
    """One run (in a worker process): configuration, in-process engine, scores."""
    return run_resolved(*resolve(task, duration, directory), log_dir)


def resolve(task: Task, duration: float, directory: Path) -> tuple[Task, PlantConfig, ControllerConfig]:
    """The task with its plant and controller configs read from ``directory`` (here, not on a worker)."""
    plant = load_plant(directory, {**dict(task.plant), "duration": duration, "seed": task.seed})
    control = load_controller(directory, task.controller, {**dict(task.control), "trajectory": task.trajectory})
    return task, plant, control


def run_resolved(task: Task, plant: PlantConfig, control: ControllerConfig,
                 log_dir: Path | None = None) -> TaskResult:
    """One run of resolved configs (on any worker: it reads no file), scored; a law that
    raises leaves its traceback in ``log_dir`` (on that worker)."""
    nan2 = (float("nan"), float("nan"))
    try:
        result = run_inprocess(plant, control, log_dir=log_dir)
    except RunFailed as exc:
        return TaskResult(task, nan2, nan2, {}, 0.0, 0, error=str(exc))
    scores = score_run(result)
    return TaskResult(task, scores.position, scores.velocity, _extra_metrics(task, result), result.wall_s,
                      result.steps, result=result if task.keep else None)


def _run_packed(args: tuple[Task, float, Path, Path]) -> TaskResult:
    return run_task(*args)


def _run_resolved_packed(args: tuple[Task, PlantConfig, ControllerConfig, Path]) -> TaskResult:
    return run_resolved(*args)


def _load(tasks: Sequence[Task], duration: float, directory: Path) -> list[Job]:
    """The run configuration of every task (each distinct file set parsed once)."""
    plants: dict[object, PlantConfig] = {}
    controls: dict[object, ControllerConfig] = {}
    jobs = []
    for task in tasks:
        if task.plant not in plants:
            plants[task.plant] = load_plant(directory, {**dict(task.plant), "duration": duration})
        key = (task.controller, task.trajectory, task.control)
        if key not in controls:
            controls[key] = load_controller(directory, task.controller,
                                            {**dict(task.control), "trajectory": task.trajectory})
        jobs.append(Job(dataclasses.replace(plants[task.plant], seed=task.seed), controls[key]))
    return jobs


def _outcome(task: Task, outcome: Outcome) -> TaskResult:
    nan2 = (float("nan"), float("nan"))
    if outcome.scores is None:
        return TaskResult(task, nan2, nan2, {}, 0.0, 0, error=outcome.error)
    if outcome.result is not None:
        extra = _extra_metrics(task, outcome.result)
    else:
        assert outcome.time is not None and outcome.position_error is not None
        assert outcome.effort is not None and outcome.nn_weight_norm is not None
        extra = extra_metrics(task, outcome.time, outcome.position_error, outcome.effort,
                              outcome.nn_weight_norm if outcome.records_weights else None)
    return TaskResult(task, outcome.scores.position, outcome.scores.velocity, extra, outcome.wall_s, outcome.steps,
                      result=outcome.result)


def execute(tasks: Sequence[Task], settings: Settings,
            progress: Callable[[int, int, float], None] | None = None,
            say: Callable[[str], None] | None = None) -> list[TaskResult]:
    """Run ``tasks`` on ``settings.engine`` (``settings.jobs`` threads or processes), or in
    process on the dask cluster at ``settings.scheduler``; results in task order.

    On the batch engine, the tasks of a law without a compiled kernel run in process
    (``say`` gets one line per such law)."""
    if settings.scheduler or settings.engine != "batch":
        return _execute_inprocess(tasks, settings, progress, say)
    jobs = _load(tasks, settings.duration, settings.config)
    reasons = {(t.controller, t.trajectory): unsupported(j.controller) for t, j in zip(tasks, jobs, strict=True)}
    for reason in dict.fromkeys(r for r in reasons.values() if r is not None):
        if say is not None:
            say(f"batch engine: {reason}; its runs go through the in-process engine")
    compiled = [i for i, t in enumerate(tasks) if reasons[t.controller, t.trajectory] is None]
    # Longest first, so that the last chunk is not one slow law alone.
    compiled.sort(key=lambda i: -COST.get(tasks[i].controller, 1))
    kept = [i for i in compiled if tasks[i].keep]
    rest = [i for i in compiled if not tasks[i].keep]
    results: dict[Task, TaskResult] = {}
    total = len(tasks)
    started = time.perf_counter()
    with limited_threads(settings.jobs):
        for chosen, record in ((kept, True), (rest, False)):
            outcomes = run_batch([jobs[i] for i in chosen], record=record, arrays=not record,
                                 chunk=KEPT_CHUNK if record else budget.BATCH_CHUNK)
            for i, outcome in zip(chosen, outcomes, strict=True):
                results[tasks[i]] = _outcome(tasks[i], outcome)
                if progress:
                    progress(len(results), total, time.perf_counter() - started)
    others = [t for t in tasks if t not in results]
    if others:
        done = len(results)

        def more(n: int, _total: int, _elapsed: float) -> None:
            if progress:
                progress(done + n, total, time.perf_counter() - started)

        for r in _execute_inprocess(others, settings, more):
            results[r.task] = r
    return [results[t] for t in tasks]


def _execute_inprocess(tasks: Sequence[Task], settings: Settings,
                       progress: Callable[[int, int, float], None] | None = None,
                       say: Callable[[str], None] | None = None) -> list[TaskResult]:
    """Run ``tasks`` on the in-process engine in ``settings.jobs`` processes, or on the dask
    cluster at ``settings.scheduler`` (configs read here, runs there); results in task order.
    StudyIncomplete when the cluster is lost."""
    # Longest first (the proposed controller costs most) keeps the workers busy to the end.
    order = sorted(range(len(tasks)), key=lambda i: -COST.get(tasks[i].controller, 1))
    results: dict[Task, TaskResult] = {}
    started = time.perf_counter()
    logs = settings.out / "logs"  # tracebacks of laws that raised
    with Executor(settings.jobs, settings.scheduler, worker_timeout=settings.worker_timeout, say=say) as executor:
        if settings.scheduler:
            resolved = [(*resolve(tasks[i], settings.duration, settings.config), logs) for i in order]
            done = executor.map_unordered(_run_resolved_packed, resolved)
        else:
            done = executor.map_unordered(_run_packed, [(tasks[i], settings.duration, settings.config, logs)
                                                        for i in order])
        try:
            for n, (_, r) in enumerate(done, 1):
                results[r.task] = r
                if progress:
                    progress(n, len(tasks), time.perf_counter() - started)
        except ClusterLost as exc:
            raise StudyIncomplete(str(exc), [results[t] for t in tasks if t in results]) from None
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
                graph, _ = run_graph(plant, control, Path(tmp) / "run", arm=settings.arm)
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

