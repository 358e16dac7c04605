"""Tables 2 and 3 side by side with the paper, and the JSON contract of the CLIs.

A run that did not complete (``RunSummary.status``, taken by ``arm-score --partial``)
is marked: a diverged run's cells read ``diverged at t = ... s`` instead of a number,
another's numbers carry a ``*`` and a footnote with its status; a value that is not
finite never prints as a number (``not finite`` in the table, ``null`` in JSON).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from arm_controller.analysis.metrics import Scores
from arm_controller.analysis.paper import TABLE_NUMBERS, TABLE_UNITS, paper_rmse
from arm_controller.controllers import registry
from arm_controller.result import DIVERGED, RunStatus

CELL = 27  # characters of one table cell (ours, paper, ratio)


@dataclass(frozen=True)
class RunSummary:
    """One scored run, as the JSON contract reports it."""

    controller: str
    trajectory: str
    engine: str
    seed: int
    duration_s: float
    steps: int
    scores: Scores
    wall_s: float
    bag: str | None = None
    status: RunStatus | None = None  # set for runs taken with --partial
    label: str = ""  # the law's label in tables ("" the installed law's: a run of this invocation)
    law: str = ""  # "<distribution> <version>" of the law that produced the run, when known

    @property
    def marked(self) -> bool:
        """True when the row needs a footnote (a run that did not complete)."""
        return self.status is not None and not self.status.complete

    def rmse_json(self) -> dict[str, list[float | None]] | None:
        """RMSE per metric and joint for JSON (None for a diverged run)."""
        if self.status is not None and self.status.status == DIVERGED:
            return None
        return {k: [x if math.isfinite(x) else None for x in v] for k, v in self.scores.as_dict().items()}

    def as_json(self) -> dict[str, Any]:
        """The summary as a JSON-ready dict (``--format json``)."""
        out: dict[str, Any] = {
            "controller": self.controller,
            "trajectory": self.trajectory,
            "engine": self.engine,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "steps": self.steps,
            "rmse": self.rmse_json(),
            "wall_s": round(self.wall_s, 3),
        }
        if self.bag is not None:
            out["bag"] = self.bag
        if self.law:
            out["law"] = self.law
        if self.status is not None:
            out["status"] = self.status.status
            out["status_time_s"] = self.status.time_s if math.isfinite(self.status.time_s) else None
            out["planned_steps"] = self.status.planned_steps
            out["status_detail"] = self.status.detail
        return out


def _fmt(x: float, mark: str = "") -> str:
    width = 9 - len(mark)
    return (f"{x:{width}.3f}" if x < 1000 else f"{x:{width}.1f}") + mark


def _cell(ours: float, paper: float | None, unit: float, mark: str) -> str:
    if not math.isfinite(ours):
        return f"{'not finite':>{CELL}s}"
    if paper is None:
        return f"{_fmt(ours / unit, mark)}{'-':>10s}{'-':>8s}"
    return f"{_fmt(ours / unit, mark)}{_fmt(paper / unit):>10s}{ours / paper:8.2f}"


def format_tables(runs: Sequence[RunSummary]) -> str:
    """One table per trajectory in the paper's layout and units, with the paper's value
    and the ratio (ours / paper) beside each cell."""
    lines: list[str] = []
    trajectories = list(dict.fromkeys(r.trajectory for r in runs))
    for trajectory in trajectories:
        unit = TABLE_UNITS.get(trajectory, 1.0)
        number = TABLE_NUMBERS.get(trajectory)
        rows = [r for r in runs if r.trajectory == trajectory]
        head = f"Table {number}" if number else "Table"
        first = rows[0]
        lines.append(
            f"{head}: RMSE, {trajectory} trajectory, in {unit:g} rad and {unit:g} rad/s "
            f"(engine {first.engine}, seed {first.seed}, {first.duration_s:g} s; "
            "velocity low-passed, tau = 0.2 s)"
        )
        cells = ("J1 position", "J1 velocity", "J2 position", "J2 velocity")
        lines.append(f"{'':12s}" + "".join(f" | {c:^27s}" for c in cells))
        lines.append(f"{'Controller':12s}" + " | {:>9s}{:>10s}{:>8s}".format("ours", "paper", "ratio") * 4)
        lines.append("-" * (12 + 30 * 4))
        for r in rows:
            ours = (r.scores.position[0], r.scores.velocity[0], r.scores.position[1], r.scores.velocity[1])
            paper = paper_rmse(trajectory, r.controller)
            theirs: Iterable[float | None] = (
                (paper["position"][0], paper["velocity"][0], paper["position"][1], paper["velocity"][1])
                if paper else (None,) * 4
            )
            label = r.label or registry.label(r.controller)
            text = f"{label:12s}"
            mark = "*" if r.marked else ""
            for o, p in zip(ours, theirs, strict=True):
                if r.status is not None and r.status.status == DIVERGED:
                    text += f" | {r.status.describe():>{CELL}s}"
                else:
                    text += f" | {_cell(o, p, unit, mark)}"
            lines.append(text)
        for r in rows:
            if r.marked and r.status is not None:
                lines.append(f"* {r.label or registry.label(r.controller)}: {r.status.summary()} ({r.bag})")
        lines.append("")
    return "\n".join(lines)
