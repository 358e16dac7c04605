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
from arm_controller.analysis.stats import mean_interval
from arm_controller.controllers import registry
from arm_controller.result import DIVERGED, RunStatus
from arm_sim.params import ConfigError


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


# The widths of the paper's layout; a column widens to its longest entry (a plugin's label,
# a mean with its interval, a diverged run's note).
LABEL_WIDTH = 12
FIELD_WIDTHS = (9, 9, 7)  # ours, paper, ratio
CELLS = ("J1 position", "J1 velocity", "J2 position", "J2 velocity")  # the paper's two joints


def cell_names(joints: int) -> tuple[str, ...]:
    """The headings of a table of ``joints`` joints: position and velocity per joint (:data:`CELLS` for two)."""
    return tuple(f"J{j + 1} {metric}" for j in range(joints) for metric in ("position", "velocity"))


@dataclass(frozen=True)
class Cell:
    """One cell of a table: ours, the paper's value and the ratio, or one ``note`` spanning them."""

    ours: str = ""
    paper: str = "-"
    ratio: str = "-"
    note: str | None = None


def _number(x: float) -> str:
    return f"{x:.3f}" if x < 1000 else f"{x:.1f}"


def _cell(ours: float, paper: float | None, unit: float, mark: str = "", spread: float | None = None) -> Cell:
    """Ours (``± spread`` when given) beside the paper's value and the ratio ours / paper."""
    if not math.isfinite(ours) or (spread is not None and not math.isfinite(spread)):
        return Cell(note="not finite")
    text = _number(ours / unit) + (f" ± {_number(spread / unit)}" if spread is not None else "") + mark
    if paper is None:
        return Cell(text)
    return Cell(text, _number(paper / unit), f"{ours / paper:.2f}")


def render_table(title: str, rows: Sequence[tuple[str, Sequence[Cell]]], notes: Sequence[str] = ()) -> list[str]:
    """A table of controllers x the cells (position and velocity per joint: four for the paper's arm),
    every column as wide as its longest entry."""
    headings = cell_names(max((len(row) for _, row in rows), default=len(CELLS)) // 2)
    cells = [c for _, row in rows for c in row]
    fields = [c for c in cells if c.note is None]
    wo, wp, wr = (max([w, *(len(getattr(c, name)) for c in fields)])
                  for w, name in zip(FIELD_WIDTHS, ("ours", "paper", "ratio"), strict=True))
    width = max([wo + wp + wr + 2, *(len(c.note) for c in cells if c.note is not None), *(len(h) for h in headings)])
    wo = width - wp - wr - 2  # a wider note or heading widens "ours"
    label = max([LABEL_WIDTH, *(len(name) for name, _ in rows)])
    lines = [title, f"{'':{label}s}" + "".join(f" | {h:^{width}s}" for h in headings)]
    lines.append(f"{'Controller':{label}s}" + f" | {'ours':>{wo}s} {'paper':>{wp}s} {'ratio':>{wr}s}" * len(headings))
    lines.append("-" * (label + (width + 3) * len(headings)))
    for name, row in rows:
        padded = [*row, *[Cell(note="-")] * (len(headings) - len(row))]  # a run of an arm with fewer joints
        lines.append(f"{name:{label}s}" + "".join(
            f" | {c.note:>{width}s}" if c.note is not None else f" | {c.ours:>{wo}s} {c.paper:>{wp}s} {c.ratio:>{wr}s}"
            for c in padded))
    return [*lines, *notes, ""]


def paper_law(r: RunSummary) -> bool:
    """Whether the run's law is this package's law of that name, so the paper's values stand
    beside it: the law the run recorded, else (an older bag, or a run of this invocation with
    no record) the law the name resolves to now; a third-party ``pid`` is not the paper's PID."""
    if r.law:
        return registry.is_builtin_distribution(r.law.split()[0])
    try:
        return registry.is_builtin_distribution(registry.provenance(r.controller)[0])
    except ConfigError:  # not installed now (a bag of a law since removed): not the paper's
        return False


def _paper_cells(trajectory: str, controller: str, paper_values: bool = True, joints: int = 2
                 ) -> Iterable[float | None]:
    """The paper's values of the cells, joint by joint; the paper has none beyond its two joints."""
    paper = paper_rmse(trajectory, controller) if paper_values else None
    extra = (None,) * (2 * max(0, joints - 2))
    if not paper:
        return (None,) * (2 * min(joints, 2)) + extra
    return tuple(paper[metric][j] for j in range(min(joints, 2)) for metric in ("position", "velocity")) + extra


def _ours(scores: Scores) -> tuple[float, ...]:
    """Position and velocity RMSE, joint by joint."""
    return tuple(x for pair in zip(scores.position, scores.velocity, strict=True) for x in pair)


def format_tables(runs: Sequence[RunSummary]) -> str:
    """One table per trajectory in the paper's layout and units, with the paper's value
    and the ratio (ours / paper) beside each cell."""
    lines: list[str] = []
    for trajectory in dict.fromkeys(r.trajectory for r in runs):
        unit = TABLE_UNITS.get(trajectory, 1.0)
        number = TABLE_NUMBERS.get(trajectory)
        rows = [r for r in runs if r.trajectory == trajectory]
        first = rows[0]
        title = (f"{f'Table {number}' if number else 'Table'}: RMSE, {trajectory} trajectory, in {unit:g} rad and "
                 f"{unit:g} rad/s (engine {first.engine}, seed {first.seed}, {first.duration_s:g} s; "
                 "velocity low-passed, tau = 0.2 s)")
        table = []
        for r in rows:
            mark = "*" if r.marked else ""
            joints = len(r.scores.position)
            if r.status is not None and r.status.status == DIVERGED:
                cells = [Cell(note=r.status.describe())] * (2 * joints)
            else:
                cells = [_cell(o, p, unit, mark) for o, p in
                         zip(_ours(r.scores), _paper_cells(trajectory, r.controller, paper_law(r), joints),
                             strict=True)]
            table.append((r.label or registry.label(r.controller), cells))
        notes = [f"* {r.label or registry.label(r.controller)}: {r.status.summary()} ({r.bag})"
                 for r in rows if r.marked and r.status is not None]
        lines += render_table(title, table, notes)
    return "\n".join(lines)


def format_seed_tables(runs: Sequence[RunSummary], level: float = 0.95) -> str:
    """Tables 2 and 3 over several seeds: per cell the mean ± the half-width of its Student-t
    interval at ``level`` (:func:`arm_controller.analysis.stats.mean_interval`) across the seeds,
    beside the paper's value and the ratio mean / paper; one pair of tables for all seeds."""
    lines: list[str] = []
    seeds = list(dict.fromkeys(r.seed for r in runs))
    for trajectory in dict.fromkeys(r.trajectory for r in runs):
        unit = TABLE_UNITS.get(trajectory, 1.0)
        number = TABLE_NUMBERS.get(trajectory)
        rows = [r for r in runs if r.trajectory == trajectory]
        first = rows[0]
        title = (f"{f'Table {number}' if number else 'Table'}: RMSE, {trajectory} trajectory, in {unit:g} rad and "
                 f"{unit:g} rad/s (engine {first.engine}, {len(seeds)} seeds {_seed_list(seeds)}, "
                 f"{first.duration_s:g} s; mean ± half-width of the {100 * level:g} % t-interval over the seeds; "
                 "velocity low-passed, tau = 0.2 s)")
        table, notes = [], []
        for controller in dict.fromkeys(r.controller for r in rows):
            mine = [r for r in rows if r.controller == controller]
            label = mine[0].label or registry.label(controller)
            mark = "*" if len(mine) < len(seeds) else ""
            if mark:
                notes.append(f"* {label}: {len(mine)} of {len(seeds)} seeds (the other runs failed)")
            cells = []
            joints = len(mine[0].scores.position)
            for i, paper in enumerate(_paper_cells(trajectory, controller, paper_law(mine[0]), joints)):
                iv = mean_interval([_ours(r.scores)[i] for r in mine], level)
                cells.append(_cell(iv.mean, paper, unit, mark, iv.high - iv.mean))
            table.append((label, cells))
        lines += render_table(title, table, notes)
    return "\n".join(lines)


def _seed_list(seeds: Sequence[int]) -> str:
    """``0-19`` for a range, else ``0,3,7``."""
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(str(s) for s in seeds)
