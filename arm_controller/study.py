"""``arm-study``: how robust are the paper's claims? Monte Carlo, ablations, pick and place.

Runs, through the in-process engine (``run_inprocess``, for throughput) and in parallel
worker processes:

- **Monte Carlo**: the four controllers x two trajectories of Tables 2 and 3 over
  ``--seeds`` noise seeds (0, 1, ...); every cell as mean and 95 % Student-t interval.
- **Ablations** of the proposed controller (same seeds, paired): NN off
  (``enable_nn: false``), varpi = 0, the switching gains (delta, rho, varphi) scaled by
  0.25, 0.5, 1, 2, the TDE delay L in {1, 2, 5, 10} samples (NFTSMC+TDE alongside), the
  payload scaled by 0, 1, 2, 5 (NFTSMC+TDE alongside).
- **Pick and place** after the paper's Fig. 2: the ``pick_and_place`` reference
  (minimum-jerk moves between two poses) with the payload switched on at grasp and off
  at release (plant ``payload_mode: switched``).
- **Graph spot check**: short cells through the ROS graph (``run_graph``) compared
  sample by sample with the in-process engine.

It writes ``<out>/results.md`` (generated; the command that made it at the top),
``<out>/results.json`` (every run's numbers) and ``<out>/figures/``. ``--quick`` is a
smoke run for CI (2 seeds, 0.2 s, one graph cell of 0.05 s). Exit status: 0, 1 when the
graph spot check failed or disagreed, 2 on bad input or a bad environment (an --out that
cannot be written, a study too short to score or too big for the memory or disk at hand,
all refused before any run; a closed stdout), 128 + N on signal N.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import multiprocessing
import signal
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from multiprocessing import resource_tracker
from pathlib import Path
from typing import Any

import numpy as np

from arm_controller import budget
from arm_controller.config import ProposedConfig
from arm_controller.controllers import registry
from arm_controller.controllers.base import PAPER_TERMS
from arm_controller.engine import SIGNALS, RunFailed, RunResult, run_inprocess
from arm_controller.experiment import load_controller, load_plant
from arm_controller.paths import config_dir
from arm_controller.trajectories import PickAndPlaceReference
from arm_sim.params import ConfigError

PROG = "arm-study"
PAPER_TRAJECTORIES = ("periodic", "aperiodic")
GAIN_SCALES = (0.25, 0.5, 1.0, 2.0)
TDE_DELAYS = (1, 2, 5, 10)
PAYLOAD_SCALES = (0.0, 1.0, 2.0, 5.0)
GRAPH_CELLS = (("nftsmc_arbnn", "periodic"), ("pid", "aperiodic"))
PICK = PickAndPlaceReference
# Transients after grasp and release are measured over this window [s].
TRANSIENT_WINDOW = 0.5

Override = tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class Task:
    """One in-process run: which controller/trajectory/seed, and what differs from the
    package configuration."""

    group: str  # mc | ablation | pick_and_place
    variant: str  # "paper" for the configuration of the paper's tables
    controller: str
    trajectory: str
    seed: int
    plant: Override = ()
    control: Override = ()
    keep: bool = False  # return the whole RunResult (for the figures)

    @property
    def key(self) -> tuple[str, str, str, str, int]:
        """(group, variant, controller, trajectory, seed)."""
        return self.group, self.variant, self.controller, self.trajectory, self.seed


@dataclass
class TaskResult:
    """The outcome of one study run: RMSE, extras, and the arrays if kept."""

    task: Task
    position: tuple[float, float]
    velocity: tuple[float, float]
    extra: dict[str, float]
    wall_s: float
    steps: int
    error: str | None = None
    result: RunResult | None = None

    def as_json(self) -> dict[str, Any]:
        """The result as a JSON-ready dict (results.json)."""
        t = self.task
        return {
            "group": t.group, "variant": t.variant, "controller": t.controller, "trajectory": t.trajectory,
            "seed": t.seed, "plant": dict(t.plant), "controller_overrides": dict(t.control),
            "rmse": {"position": list(self.position), "velocity": list(self.velocity)},
            "extra": self.extra, "steps": self.steps, "wall_s": round(self.wall_s, 3), "error": self.error,
        }


@dataclass(frozen=True)
class Settings:
    """What ``arm-study`` runs: seeds, duration, jobs, graph spot check, controllers."""

    seeds: int = 20
    duration: float = 10.0
    out: Path = Path("docs")
    jobs: int = 1
    graph_cells: int = 2
    graph_duration: float = 0.5
    quick: bool = False
    config: Path = field(default_factory=config_dir)
    controllers: tuple[str, ...] = field(default_factory=registry.controller_types)  # of the mc and pick groups

    @property
    def seed_list(self) -> list[int]:
        """Seeds 0 .. seeds-1."""
        return list(range(self.seeds))


# ---------------------------------------------------------------- the plan


def _pairs(values: dict[str, Any]) -> Override:
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in values.items()))


def pick_and_place_plant() -> dict[str, Any]:
    """Plant overrides of the pick-and-place scenario: the switched payload, timed by the reference."""
    return {"payload_mode": "switched", "payload_grasp": PICK.grasp, "payload_release": PICK.release}


def gain_overrides(base: ProposedConfig, scale: float) -> dict[str, Any]:
    """delta, rho (tde_error_bound) and varphi (nn_error_bound) of ``base`` times ``scale``."""
    return {
        name: tuple(scale * x for x in getattr(base, name))
        for name in ("delta", "tde_error_bound", "nn_error_bound")
    }


def plan(settings: Settings) -> list[Task]:
    """Every run of the study, seeds innermost."""
    base = load_controller(settings.config, "nftsmc_arbnn", {})
    assert isinstance(base, ProposedConfig)
    seeds = settings.seed_list
    first = seeds[0]
    tasks: list[Task] = []

    def add(group: str, variant: str, controllers: Iterable[str], trajectories: Iterable[str], *,
            plant: dict[str, Any] | None = None, control: dict[str, Any] | None = None,
            keep_first: bool = False) -> None:
        for trajectory in trajectories:
            for controller in controllers:
                for seed in seeds:
                    tasks.append(Task(group, variant, controller, trajectory, seed, _pairs(plant or {}),
                                      _pairs(control or {}), keep_first and seed == first))

    add("mc", "paper", settings.controllers, PAPER_TRAJECTORIES, keep_first=True)
    proposed = ("nftsmc_arbnn",)
    add("ablation", "nn_off", proposed, PAPER_TRAJECTORIES, control={"enable_nn": False})
    add("ablation", "varpi_0", proposed, PAPER_TRAJECTORIES, control={"varpi": (0.0, 0.0)})
    for scale in GAIN_SCALES:
        if scale != 1.0:
            add("ablation", f"gain_x{scale:g}", proposed, PAPER_TRAJECTORIES, control=gain_overrides(base, scale))
    for delay in TDE_DELAYS:
        if delay != 1:
            add("ablation", f"delay_{delay}", ("nftsmc_tde", "nftsmc_arbnn"), PAPER_TRAJECTORIES,
                control={"tde_delay": delay})
    for scale in PAYLOAD_SCALES:
        if scale != 1.0:
            add("ablation", f"payload_x{scale:g}", ("nftsmc_tde", "nftsmc_arbnn"), PAPER_TRAJECTORIES,
                plant={"payload_scale": scale})
    add("pick_and_place", "switched_payload", settings.controllers, ("pick_and_place",), plant=pick_and_place_plant(),
        keep_first=True)
    # The payload is what the ARBNN is for (the paper's Sec. 3): the same scenario with the network off.
    add("pick_and_place", "switched_payload_nn_off", proposed, ("pick_and_place",), plant=pick_and_place_plant(),
        control={"enable_nn": False})
    return tasks


# ---------------------------------------------------------------- one run


def _extra_metrics(task: Task, result: RunResult) -> dict[str, float]:
    """Numbers beyond the tables: effort, NN weights, pick-and-place transients."""
    t = result.time
    e = result["position"] - result["reference_position"]
    u = result["effort"]
    extra: dict[str, float] = {}
    for j in range(2):
        extra[f"effort_rms_{j + 1}"] = float(np.sqrt(np.mean(u[:, j] ** 2)))
        extra[f"max_abs_error_{j + 1}"] = float(np.max(np.abs(e[:, j])))
    if task.controller == "nftsmc_arbnn":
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
    plant = load_plant(directory, {**dict(task.plant), "duration": duration, "seed": task.seed})
    control = load_controller(directory, task.controller, {**dict(task.control), "trajectory": task.trajectory})
    nan2 = (float("nan"), float("nan"))
    try:
        result = run_inprocess(plant, control)
    except RunFailed as exc:
        return TaskResult(task, nan2, nan2, {}, 0.0, 0, error=str(exc))
    scores = result.scores()
    return TaskResult(task, scores.position, scores.velocity, _extra_metrics(task, result), result.wall_s,
                      result.steps, result=result if task.keep else None)


def _run_packed(args: tuple[Task, float, Path]) -> TaskResult:
    return run_task(*args)


def _worker_init() -> None:
    """A worker leaves SIGINT and SIGHUP (Ctrl-C, a closed terminal reach the whole group) to
    the parent, which stops the pool (SIGTERM) and prints the one line; and it gets SIGTERM
    when the parent dies, even by SIGKILL (Linux ``PR_SET_PDEATHSIG``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def execute(tasks: Sequence[Task], settings: Settings,
            progress: Callable[[int, int, float], None] | None = None) -> list[TaskResult]:
    """Run ``tasks`` on ``settings.jobs`` processes; results in task order."""
    # Longest first (the proposed controller costs most) keeps the workers busy to the end.
    cost = {"nftsmc_arbnn": 4, "nftsmc_tde": 3, "nftsmc": 2, "pid": 1}
    order = sorted(range(len(tasks)), key=lambda i: -cost.get(tasks[i].controller, 1))
    packed = [(tasks[i], settings.duration, settings.config) for i in order]
    results: dict[Task, TaskResult] = {}
    started = time.perf_counter()
    if settings.jobs <= 1:
        for n, args in enumerate(packed, 1):
            r = _run_packed(args)
            results[r.task] = r
            if progress:
                progress(n, len(packed), time.perf_counter() - started)
    else:
        # multiprocessing's resource tracker ignores SIGINT and SIGTERM but dies of a SIGHUP
        # to the group and is relaunched with tracebacks: started here, it inherits SIG_IGN.
        previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
        try:
            resource_tracker.ensure_running()
        finally:
            signal.signal(signal.SIGHUP, previous)
        with multiprocessing.get_context("spawn").Pool(settings.jobs, initializer=_worker_init) as pool:
            for n, r in enumerate(pool.imap_unordered(_run_packed, packed), 1):
                results[r.task] = r
                if progress:
                    progress(n, len(packed), time.perf_counter() - started)
    return [results[t] for t in tasks]


# ---------------------------------------------------------------- graph spot check


@dataclass
class GraphCheck:
    """One cell run through the graph and in process, and how they compare."""

    controller: str
    trajectory: str
    duration: float
    steps: int
    identical: bool  # every sample of every signal bitwise equal
    max_abs_difference: float  # over the compared signals
    score_difference: float  # max |RMSE graph - RMSE in-process| over the 4 cells
    graph_rmse: dict[str, list[float]]
    inprocess_rmse: dict[str, list[float]]
    wall_s: float
    error: str | None = None


COMPARED_SIGNALS = ("position", "velocity", "effort", "reference_position", "sliding_surface", "u_tde", "u_nn")


def graph_spot_check(settings: Settings) -> list[GraphCheck]:
    """The first ``graph_cells`` of :data:`GRAPH_CELLS` through the graph and in process."""
    from arm_controller.graph import run_graph  # starts ROS processes; imports no rclpy itself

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
        gs, ls = graph.scores(), local.scores()
        diff = max(abs(x - y) for x, y in zip(gs.position + gs.velocity, ls.position + ls.velocity, strict=True))
        checks.append(GraphCheck(controller, trajectory, settings.graph_duration, graph.steps, same,
                                 worst if graph.steps == local.steps else float("nan"), diff, gs.as_dict(),
                                 ls.as_dict(), wall))
    return checks


# ---------------------------------------------------------------- provenance and CLI


# What a run kept for the figures holds per step: the engine's 8 signals and the paper's 7
# terms x 2 joints, the time and the NN weight norm, as float64 (exact, from RunResult's
# arrays; a plugin with more terms keeps a little more).
KEPT_BYTES_PER_STEP = (2 * (len(SIGNALS) + len(PAPER_TERMS)) + 2) * 8
# Every run's Task and TaskResult stay in memory, and results.json is built from them:
# 270 B + 1,820 B measured (tracemalloc), doubled for the report.
BYTES_PER_RUN = 4_200


def check_budget(settings: Settings, memory: int | None, tmp_free: int) -> None:
    """Refuse up front a study too short to score or too big for the memory or disk at hand.

    ``jobs`` workers run at once (each an in-process run); the parent keeps the runs
    marked for the figures and every run's numbers; the graph spot check reads its bags
    back and writes them under the temporary directory (``tmp_free`` bytes free)."""
    plant = load_plant(settings.config, {"duration": settings.duration})
    budget.check_samples(plant.steps, plant.dt, settings.duration, "--duration")
    two = plan(dataclasses.replace(settings, seeds=2))  # the plan's shape, without building it all
    runs = len(two) // 2 * settings.seeds
    jobs = min(settings.jobs, runs)
    kept = sum(1 for t in two if t.keep)
    if memory is not None:
        need = jobs * budget.memory_estimate("inprocess", plant.steps) + int(
            budget.MARGIN * (kept * KEPT_BYTES_PER_STEP * plant.steps + runs * BYTES_PER_RUN))
        if need > memory:
            raise ConfigError(
                "--duration" if runs * BYTES_PER_RUN < need / 2 else "--seeds",
                f"{runs:,} runs ({jobs} at once) of {plant.steps:,} steps, {kept} kept for the figures, need "
                f"about {budget.size(need)} of memory (margin {budget.MARGIN:g}); {budget.size(memory)} available: "
                "choose a shorter duration, fewer --seeds or fewer --jobs",
            )
    if settings.graph_cells:
        graph = load_plant(settings.config, {"duration": settings.graph_duration})
        budget.check_samples(graph.steps, graph.dt, settings.graph_duration, "--graph-duration")
        budget.check_memory("graph", graph.steps, "--graph-duration", memory)
        budget.check_disk([graph.steps], Path(tempfile.gettempdir()), "--graph-duration", tmp_free)


def dump_results(results: Sequence[TaskResult]) -> str:
    """The results as JSON text (results.json's ``runs``)."""
    return json.dumps([r.as_json() for r in results], indent=1)


