"""Tables 2 and 3 side by side with the paper, and the JSON contract of the CLIs."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from arm_controller.metrics import Scores
from arm_controller.paper import LABELS, TABLE_NUMBERS, TABLE_UNITS, paper_rmse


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

    def as_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "controller": self.controller,
            "trajectory": self.trajectory,
            "engine": self.engine,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "steps": self.steps,
            "rmse": self.scores.as_dict(),
            "wall_s": round(self.wall_s, 3),
        }
        if self.bag is not None:
            out["bag"] = self.bag
        return out


def _fmt(x: float) -> str:
    return f"{x:9.3f}" if x < 1000 else f"{x:9.1f}"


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
            text = f"{LABELS.get(r.controller, r.controller):12s}"
            for o, p in zip(ours, theirs, strict=True):
                if p is None:
                    text += f" | {_fmt(o / unit)}{'-':>10s}{'-':>8s}"
                else:
                    text += f" | {_fmt(o / unit)}{_fmt(p / unit):>10s}{o / p:8.2f}"
            lines.append(text)
        lines.append("")
    return "\n".join(lines)
