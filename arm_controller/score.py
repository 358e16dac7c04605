"""``arm-score BAG_OR_DIR...``: the paper's Tables 2 and 3 from recorded bags.

Each bag is read back (``arm_controller.bag.read_run``) and scored with the paper's
metrics (per-joint RMSE of position and of the low-passed velocity), printed in the
layout of Tables 2 and 3 beside the paper's values, or with ``--format json`` in the
contract of ``arm-experiment``:

    {"runs": [{"controller", "trajectory", "engine": "bag", "seed", "duration_s", "steps",
               "rmse": {"position": [j1, j2], "velocity": [j1, j2]}, "wall_s", "bag"}]}

(``wall_s`` = seconds to read and score the bag; ``seed`` -1 when the run's parameter
file is not beside the bag). A directory argument stands for the bags in it. A
missing, empty, truncated or foreign bag stops with one line naming the file and what
is missing, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from arm_controller.bag import BagError
from arm_controller.config import CONTROLLER_TYPES
from arm_controller.report import RunSummary, format_tables
from arm_controller.runinfo import duration_of, expand_bags, load_run, unknown_trajectory_note
from arm_controller.trajectories import TRAJECTORIES

PROG = "arm-score"
EXIT_BAD_INPUT = 2
ENGINE = "bag"


def score_bag(bag: Path) -> tuple[RunSummary, str | None]:
    """The scored run in ``bag`` and a note when its trajectory is unknown."""
    started = time.perf_counter()
    result, info = load_run(bag)
    try:
        scores = result.scores()
    except ValueError as exc:
        raise BagError(f"{bag}: cannot be scored ({exc})") from None
    summary = RunSummary(
        controller=result.controller, trajectory=info.trajectory, engine=ENGINE, seed=info.seed,
        duration_s=duration_of(result, info), steps=result.steps, scores=scores,
        wall_s=time.perf_counter() - started, bag=str(bag),
    )
    return summary, None if info.known else unknown_trajectory_note(bag)


def paper_order(summary: RunSummary) -> tuple[int, int]:
    """Tables' order: trajectories as registered, controllers as in the paper; others last."""
    names = list(TRAJECTORIES)
    t = names.index(summary.trajectory) if summary.trajectory in names else len(names)
    c = CONTROLLER_TYPES.index(summary.controller) if summary.controller in CONTROLLER_TYPES else len(CONTROLLER_TYPES)
    return t, c


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0].split(": ", 1)[1])
    parser.add_argument("bags", nargs="+", metavar="BAG_OR_DIR", help="bags, or directories of bags (runs/<time>/)")
    parser.add_argument("--format", default="table", choices=("table", "json"), help="table (default) or json")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    summaries: list[RunSummary] = []
    try:
        for bag in expand_bags(args.bags):
            summary, note = score_bag(bag)
            if note:
                print(f"{PROG}: {note}", file=sys.stderr)
            summaries.append(summary)
    except BagError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    summaries.sort(key=paper_order)
    if args.format == "json":
        print(json.dumps({"runs": [s.as_json() for s in summaries]}, indent=2))
    else:
        print(format_tables(summaries))
    return 0


if __name__ == "__main__":
    sys.exit(main())
