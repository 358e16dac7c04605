"""What one trial measures, and the two objectives that turn it into a number.

A trial runs the law on both of the paper's trajectories (:func:`evaluate`, on any
worker: the configs travel with the :class:`Job`) and keeps, per run and joint, the
position and velocity RMSE (the paper's metrics), the torque RMS and the chattering:
the total variation of the commanded torque per second, ``sum |u_k+1 - u_k| / T``.

- **design** (:class:`Design`): the geometric mean of the position RMSEs (two
  trajectories x n joints; scale-free, so the aperiodic cells, ten times larger, do
  not drown the periodic ones), subject to torque RMS <= ``max_torque_rms`` and
  chattering <= ``max_chattering`` on every run and joint, and, when given, the peak
  |torque| of joint j <= ``max_effort[j]`` (the arm's joint torque limits).
- **calibration** (:class:`Calibration`): the mean over the paper's cells (Tables 2 and 3,
  :mod:`arm_controller.analysis.paper`) of ``ln(ours / paper)^2``; 0 is every cell equal.

The evaluation engine is pluggable (:data:`ENGINES`: a function from configs to a
:class:`~arm_controller.result.RunResult`); the in-process engine is the default.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.paper import paper_rmse
from arm_controller.controllers.config import ControllerConfig
from arm_controller.engines import batch
from arm_controller.engines.inprocess import RunFailed, run_inprocess
from arm_controller.result import RunResult
from arm_sim.plant import PlantConfig

__all__ = ["CELLS", "DEFAULT_MAX_CHATTERING", "DEFAULT_MAX_TORQUE_RMS", "ENGINES", "PAPER_TRAJECTORIES", "Calibration",
           "Cell", "Design", "Job", "Objective", "RunMetrics", "evaluate", "metrics_of"]

PAPER_TRAJECTORIES = ("periodic", "aperiodic")
# Defaults of the design objective's bounds, per run and joint (--max-torque-rms, --max-chattering):
# the stability-condition gains give 9-11 N m RMS on joint 1 and 12,000-54,000 N m/s of chattering.
DEFAULT_MAX_TORQUE_RMS = 12.0  # N m
DEFAULT_MAX_CHATTERING = 10_000.0  # N m/s


def _inprocess(plant: PlantConfig, control: ControllerConfig) -> RunResult:
    return run_inprocess(plant, control, record_weights=False)


def _batch(plant: PlantConfig, control: ControllerConfig) -> RunResult:
    """One run on the compiled batch engine (bitwise the in-process samples); in process when
    the law or the option has no compiled kernel."""
    if batch.unsupported(control) is not None:
        return _inprocess(plant, control)
    (outcome,) = batch.run_batch([batch.Job(plant, control)], record=True)
    if outcome.result is None:
        raise RunFailed(outcome.error or f"{control.controller_type}/{control.trajectory}: the run failed")
    return outcome.result


# name -> (plant, controller) -> RunResult; every engine must give the in-process engine's samples.
ENGINES: dict[str, Callable[[PlantConfig, ControllerConfig], RunResult]] = {"batch": _batch, "inprocess": _inprocess}


@dataclass(frozen=True)
class RunMetrics:
    """One run's numbers, per joint: RMSE (position rad, velocity rad/s), torque RMS [N m],
    chattering [N m/s], peak |torque| [N m]; ``error`` says why a run gave none (it diverged)."""

    trajectory: str
    position: tuple[float, ...] = (math.nan, math.nan)
    velocity: tuple[float, ...] = (math.nan, math.nan)
    torque_rms: tuple[float, ...] = (math.nan, math.nan)
    chattering: tuple[float, ...] = (math.nan, math.nan)
    error: str = ""
    peak_torque: tuple[float, ...] = ()  # empty in the trials of studies made before it was recorded

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (an optuna user attribute)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunMetrics:
        """The inverse of :meth:`as_dict`."""
        def joints(key: str) -> tuple[float, ...]:
            return tuple(float(x) for x in data.get(key, ()))

        return cls(str(data["trajectory"]), joints("position"), joints("velocity"), joints("torque_rms"),
                   joints("chattering"), str(data.get("error", "")), joints("peak_torque"))


def metrics_of(result: RunResult) -> RunMetrics:
    """The numbers of one finished run."""
    scores = score_run(result)
    u = result["effort"]
    span = max(float(result.time[-1] - result.time[0]) + result.dt, result.dt)
    rms = np.sqrt(np.mean(u * u, axis=0))
    tv = np.sum(np.abs(np.diff(u, axis=0)), axis=0) / span
    peak = np.max(np.abs(u), axis=0)
    return RunMetrics(result.trajectory, scores.position, scores.velocity, tuple(float(x) for x in rms),
                      tuple(float(x) for x in tv), peak_torque=tuple(float(x) for x in peak))


@dataclass(frozen=True)
class Job:
    """One trial's runs, configs resolved (so a worker anywhere needs no file)."""

    number: int
    plant: PlantConfig
    controls: tuple[ControllerConfig, ...]
    engine: str = "inprocess"


def evaluate(job: Job) -> tuple[int, tuple[RunMetrics, ...]]:
    """``(job.number, metrics per run)``; a diverged run gives metrics with ``error`` set."""
    run = ENGINES[job.engine]
    out = []
    for control in job.controls:
        try:
            out.append(metrics_of(run(job.plant, control)))
        except RunFailed as exc:
            out.append(RunMetrics(control.trajectory, error=str(exc)))
    return job.number, tuple(out)


@dataclass(frozen=True)
class Cell:
    """One cell of the paper's tables: trajectory, metric, joint (0 or 1)."""

    trajectory: str
    metric: str  # position | velocity
    joint: int

    @property
    def label(self) -> str:
        """``periodic J1 position``."""
        return f"{self.trajectory} J{self.joint + 1} {self.metric}"


# The tables' cells, in the tables' order (J1 position, J1 velocity, J2 position, J2 velocity).
CELLS = tuple(Cell(t, m, j) for t in PAPER_TRAJECTORIES for j in (0, 1) for m in ("position", "velocity"))


class Objective:
    """What a trial is worth: ``value`` (lower is better) and ``constraints`` (<= 0 is feasible)."""

    name = ""

    def value(self, controller: str, runs: Sequence[RunMetrics]) -> float:
        """The number the sampler minimises."""
        raise NotImplementedError

    def constraints(self, runs: Sequence[RunMetrics]) -> dict[str, float]:
        """Each bound's excess, relative (<= 0 where the bound holds); none by default."""
        return {}

    def settings(self) -> dict[str, Any]:
        """What defines the objective, stored with the study (a resumed study must match)."""
        return {"objective": self.name}


@dataclass(frozen=True)
class Design(Objective):
    """The lowest position RMSE over both trajectories, under torque and chattering bounds
    (and, with ``max_effort``, the joints' torque limits: peak |u_j| <= max_effort[j])."""

    max_torque_rms: float | tuple[float, ...] = DEFAULT_MAX_TORQUE_RMS  # one for every joint, or one per joint
    max_chattering: float | tuple[float, ...] = DEFAULT_MAX_CHATTERING  # the same
    max_effort: tuple[float, ...] = ()  # per joint [N m]; empty: no bound on the peak
    name = "design"

    def value(self, controller: str, runs: Sequence[RunMetrics]) -> float:
        """Geometric mean of the position RMSE of every run and joint [rad]."""
        logs = [math.log(x) for r in runs for x in r.position]
        return math.exp(sum(logs) / len(logs))

    def constraints(self, runs: Sequence[RunMetrics]) -> dict[str, float]:
        """{torque_rms: worst torque RMS / bound - 1, chattering: worst chattering / bound - 1}, and with
        ``max_effort`` {effort: the worst joint's peak |torque| / its limit - 1}."""
        out = {"torque_rms": _worst(runs, "torque_rms", self.max_torque_rms),
               "chattering": _worst(runs, "chattering", self.max_chattering)}
        if self.max_effort:
            out["effort"] = _worst(runs, "peak_torque", self.max_effort)
        return out

    def settings(self) -> dict[str, Any]:
        """Objective and bounds (``max_effort`` only when given: a study made without it matches as before)."""
        def given(bound: float | tuple[float, ...]) -> float | list[float]:
            return list(bound) if isinstance(bound, tuple) else bound

        effort = {"max_effort": list(self.max_effort)} if self.max_effort else {}
        return {"objective": self.name, "max_torque_rms": given(self.max_torque_rms),
                "max_chattering": given(self.max_chattering), **effort}


def _worst(runs: Sequence[RunMetrics], key: str, bound: float | tuple[float, ...]) -> float:
    """max over runs and joints j of value_j / bound_j - 1 (``bound`` one number, or one per joint)."""
    def limit(j: int) -> float:
        return bound[j] if isinstance(bound, tuple) else bound

    values: list[tuple[float, ...]] = [getattr(r, key) for r in runs]
    return max(x / limit(j) for v in values for j, x in enumerate(v)) - 1.0


@dataclass(frozen=True)
class Calibration(Objective):
    """Closest to the paper's Tables 2 and 3: mean squared log ratio over ``metrics``' cells."""

    metrics: tuple[str, ...] = ("position", "velocity")
    paper_row: str | None = None  # the paper's row matched (None: the tuned law's own)
    name = "calibration"

    def cells(self) -> tuple[Cell, ...]:
        """The cells compared."""
        return tuple(c for c in CELLS if c.metric in self.metrics)

    def ratios(self, controller: str, runs: Sequence[RunMetrics]) -> list[tuple[Cell, float, float, float]]:
        """(cell, ours, paper's, ours / paper) for each compared cell."""
        by = {r.trajectory: r for r in runs}
        out = []
        row = self.paper_row or controller
        for cell in self.cells():
            paper = paper_rmse(cell.trajectory, row)
            if paper is None:
                raise ValueError(f"the paper has no value for {row} on {cell.trajectory}")
            ours = getattr(by[cell.trajectory], cell.metric)[cell.joint]
            theirs = paper[cell.metric][cell.joint]
            out.append((cell, ours, theirs, ours / theirs))
        return out

    def value(self, controller: str, runs: Sequence[RunMetrics]) -> float:
        """mean ln(ours / paper)^2 over the compared cells."""
        logs = [math.log(ratio) ** 2 for _, _, _, ratio in self.ratios(controller, runs)]
        return sum(logs) / len(logs)

    def settings(self) -> dict[str, Any]:
        """Objective and compared metrics."""
        row = {"paper_row": self.paper_row} if self.paper_row else {}  # a study of the law's own row as before
        return {"objective": self.name, "metrics": list(self.metrics), **row}
