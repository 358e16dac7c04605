"""The study's plan: what ``arm-study`` runs, before any run.

:class:`Settings` (seeds, duration, engine, jobs, graph spot check, controllers), :class:`Task`
(one in-process run), the scenario constants, :func:`plan` (every run of the study) and
:func:`check_budget` (a study too short to score or too big for the machine, refused up
front).
"""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arm_controller.controllers import registry
from arm_controller.controllers.base import PAPER_TERMS
from arm_controller.controllers.config import ProposedConfig
from arm_controller.engines import budget
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.paths import config_dir
from arm_controller.result import SIGNALS
from arm_controller.trajectories import PickAndPlaceReference
from arm_sim.params import ConfigError

PAPER_TRAJECTORIES = ("periodic", "aperiodic")
GAIN_SCALES = (0.125, 0.25, 0.375, 0.5, 0.75, 1.0, 1.5, 2.0)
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


@dataclass(frozen=True)
class Settings:
    """What ``arm-study`` runs: seeds, duration, engine, jobs (or a dask scheduler), graph spot check, controllers."""

    seeds: int = 20
    duration: float = 10.0
    out: Path = Path("runs")  # the results directory (arm-study without --out: a new runs/study-<date-time>/)
    jobs: int = 1
    graph_cells: int = 2
    graph_duration: float = 0.5
    quick: bool = False
    config: Path = field(default_factory=config_dir)
    controllers: tuple[str, ...] = field(default_factory=registry.controller_types)  # of the mc and pick groups
    engine: str = "batch"  # or "inprocess" (worker processes)
    scheduler: str | None = None  # a dask scheduler's address: the runs go to its workers instead of `jobs`
    worker_timeout: float = 60.0  # seconds the cluster may have no worker before the study gives up
    arm: str = ""  # the graph cells' plant urdf (arm_controller.arms, checked; "": the paper's arm)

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


# What a run kept for the figures holds per step: the engine's 8 signals and the paper's 7
# terms x 2 joints, the time and the NN weight norm, as float64 (exact, from RunResult's
# arrays; a plugin with more terms keeps a little more).
KEPT_BYTES_PER_STEP = (2 * (len(SIGNALS) + len(PAPER_TERMS)) + 2) * 8
# Every run's Task and TaskResult stay in memory, and results.json is built from them:
# 270 B + 1,820 B measured (tracemalloc), doubled for the report.
BYTES_PER_RUN = 4_200


def check_budget(settings: Settings, memory: int | None, tmp_free: int) -> None:
    """Refuse up front a study too short to score or too big for the memory or disk at hand.

    A chunk of the batch engine, or ``jobs`` in-process workers, run at once; the parent keeps the runs
    marked for the figures and every run's numbers; the graph spot check reads its bags
    back and writes them under the temporary directory (``tmp_free`` bytes free)."""
    plant = load_plant(settings.config, {"duration": settings.duration})
    budget.check_samples(plant.steps, plant.dt, settings.duration, "--duration")
    two = plan(dataclasses.replace(settings, seeds=2))  # the plan's shape, without building it all
    runs = len(two) // 2 * settings.seeds
    jobs = min(settings.jobs, runs)
    kept = sum(1 for t in two if t.keep)
    if memory is not None:
        at_once = (budget.memory_estimate("batch", plant.steps) * min(runs, budget.BATCH_CHUNK)
                   if settings.engine == "batch" else jobs * budget.memory_estimate("inprocess", plant.steps))
        need = at_once + int(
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

