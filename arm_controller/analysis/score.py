"""Scoring a recorded bag: one run summary (Tables 2 and 3) per bag, in the paper's order.

Used by ``arm-score`` (:mod:`arm_controller.cli.score`, whose docstring gives the JSON contract).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from arm_controller.analysis.metrics import score_run
from arm_controller.analysis.report import RunSummary
from arm_controller.bags.read import BagError
from arm_controller.bags.runinfo import duration_of, load_run, unknown_trajectory_note
from arm_controller.controllers import registry
from arm_controller.trajectories import TRAJECTORIES

PROG = "arm-score"
ENGINE = "bag"


def score_bag(bag: Path, partial: bool = False) -> tuple[RunSummary, str | None]:
    """The scored run in ``bag`` and a note when its trajectory is unknown; with
    ``partial`` a run that did not complete too (its summary carries the status)."""
    started = time.perf_counter()
    result, info = load_run(bag, partial=partial)
    try:
        with np.errstate(all="ignore"):  # a diverged run's RMSE may overflow: reported, not warned
            scores = score_run(result)
    except ValueError as exc:
        raise BagError(f"{bag}: cannot be scored ({exc})") from None
    summary = RunSummary(
        controller=result.controller, trajectory=info.trajectory, engine=ENGINE, seed=info.seed,
        duration_s=duration_of(result, info), steps=result.steps, scores=scores,
        wall_s=time.perf_counter() - started, bag=str(bag), status=info.status if partial else None,
        label=registry.recorded_label(result.controller, info.status.law_label if info.status else ""),
        law=" ".join(x for x in (info.status.law_distribution, info.status.law_version) if x) if info.status else "",
    )
    return summary, None if info.known else unknown_trajectory_note(bag)


def paper_order(summary: RunSummary) -> tuple[int, int]:
    """Tables' order: trajectories as registered, controllers as installed (the paper's first); others last."""
    names = list(TRAJECTORIES)
    t = names.index(summary.trajectory) if summary.trajectory in names else len(names)
    return t, registry.rank(summary.controller)
