"""The study's results: one run's outcome, the graph spot check, and the results indexed.

:class:`TaskResult` (one run's RMSE, extras and, if kept, its arrays), :class:`GraphCheck`
(one cell through the graph and in process), :func:`dump_results` (``results.json``'s
runs) and :class:`Runs` (the results by group, variant, controller and trajectory), with
the table cells that report and figures share.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from arm_controller.analysis.paper import TABLE_UNITS
from arm_controller.analysis.stats import Interval, Paired, mean_interval, paired
from arm_controller.controllers.registry import rank as law_rank
from arm_controller.result import RunResult
from arm_controller.study.plan import Task


@dataclass
class TaskResult:
    """The outcome of one study run: RMSE, extras, and the arrays if kept."""

    task: Task
    position: tuple[float, ...]
    velocity: tuple[float, ...]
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


def dump_results(results: Sequence[TaskResult]) -> str:
    """The results as JSON text (results.json's ``runs``)."""
    return json.dumps([r.as_json() for r in results], indent=1)


# ---------------------------------------------------------------- the results indexed

# The paper's column order: J1 position, J1 velocity, J2 position, J2 velocity.
CELLS = (("position", 0), ("velocity", 0), ("position", 1), ("velocity", 1))
MC = ("mc", "paper")
Key = tuple[str, str, str]  # (group, variant, controller)


def cell_name(metric: str, joint: int) -> str:
    """A table cell's name, e.g. ``J1 position``."""
    return f"J{joint + 1} {metric}"


def unit_of(trajectory: str) -> float:
    """The unit of ``trajectory``'s table (the paper's, 1e-4 for others)."""
    return TABLE_UNITS.get(trajectory, 1e-4)


class Runs:
    """The study's results, indexed by (group, variant, controller, trajectory), seeds sorted."""

    def __init__(self, results: Sequence[TaskResult]) -> None:
        self.all = list(results)
        self.index: dict[tuple[str, str, str, str], list[TaskResult]] = {}
        for r in results:
            t = r.task
            self.index.setdefault((t.group, t.variant, t.controller, t.trajectory), []).append(r)
        for rows in self.index.values():
            rows.sort(key=lambda r: r.task.seed)

    def controllers(self, group: str = MC[0]) -> list[str]:
        """The controllers of ``group``'s runs, in the installed laws' order (others last)."""
        names = {r.task.controller for r in self.all if r.task.group == group}
        return sorted(names, key=lambda c: (law_rank(c), c))

    def get(self, key: Key, trajectory: str) -> list[TaskResult]:
        """The runs of (group, variant, controller) ``key`` on ``trajectory``."""
        return self.index.get((*key, trajectory), [])

    def values(self, key: Key, trajectory: str, metric: str, joint: int) -> list[float]:
        """Per-seed RMSE (rad or rad/s); failed runs are left out."""
        return [getattr(r, metric)[joint] for r in self.get(key, trajectory) if r.error is None]

    def extra(self, key: Key, trajectory: str, name: str) -> list[float]:
        """Per-seed values of the extra metric ``name``."""
        return [r.extra[name] for r in self.get(key, trajectory) if name in r.extra]

    def interval(self, key: Key, trajectory: str, metric: str, joint: int) -> Interval | None:
        """Mean and 95 % t-interval over the seeds (None without runs)."""
        v = self.values(key, trajectory, metric, joint)
        return mean_interval(v) if v else None

    def paired(self, a: Key, b: Key, trajectory: str, metric: str, joint: int) -> Paired | None:
        """a minus b, paired by seed (the seeds where both ran)."""
        ra = {r.task.seed: getattr(r, metric)[joint] for r in self.get(a, trajectory) if not r.error}
        rb = {r.task.seed: getattr(r, metric)[joint] for r in self.get(b, trajectory) if not r.error}
        seeds = sorted(set(ra) & set(rb))
        if len(seeds) < 2:
            return None
        return paired([ra[s] for s in seeds], [rb[s] for s in seeds])

    def mc_paired(self, a: str, b: str, trajectory: str, metric: str, joint: int) -> Paired | None:
        """Controller ``a`` minus ``b`` in the Monte Carlo group, paired by seed."""
        return self.paired((*MC, a), (*MC, b), trajectory, metric, joint)

    def failures(self) -> list[TaskResult]:
        """The runs that failed."""
        return [r for r in self.all if r.error is not None]
