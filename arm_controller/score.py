"""``arm-score BAG_OR_DIR...``: the paper's Tables 2 and 3 from recorded bags.

Each bag is read back (``arm_controller.bag.read_run``) and scored with the paper's
metrics (per-joint RMSE of position and of the low-passed velocity), printed in the
layout of Tables 2 and 3 beside the paper's values, or with ``--format json`` in the
contract of ``arm-experiment``:

    {"runs": [{"controller", "trajectory", "engine": "bag", "seed", "duration_s", "steps",
               "rmse": {"position": [j1, j2], "velocity": [j1, j2]}, "wall_s", "bag"}]}

(``wall_s`` = seconds to read and score the bag; ``seed`` -1 when neither the bag's run
status nor the run's parameter file names it). A directory argument stands for the
bags in it. Controller, trajectory and seed come from what the bag recorded
(:mod:`arm_controller.runinfo`): a bag name or parameter file that disagrees is refused.

Only complete runs are scored: a bag whose status (:mod:`arm_controller.runstatus`) is
interrupted, diverged, timed out, failed or unknown stops with one line naming the bag,
its status and time, exit status 2. ``--partial`` takes such runs anyway: the JSON gains
``status``, ``status_time_s``, ``planned_steps`` and ``status_detail``, ``duration_s``
and ``steps`` are what was recorded, ``rmse`` is null for a diverged run (and each
value that is not finite); the table marks the run (see :mod:`arm_controller.report`).
A bag polluted by cross-talk is refused even then. A missing, empty, truncated,
corrupt (chunk CRC) or foreign bag stops with one line naming the file and what is
wrong, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from arm_controller.bag import BagError
from arm_controller.cli import guard
from arm_controller.controllers import registry
from arm_controller.report import RunSummary, format_tables
from arm_controller.runinfo import duration_of, expand_bags, load_run, unknown_trajectory_note
from arm_controller.trajectories import TRAJECTORIES
from arm_controller.wire import EXIT_BAD_INPUT

PROG = "arm-score"
ENGINE = "bag"


def score_bag(bag: Path, partial: bool = False) -> tuple[RunSummary, str | None]:
    """The scored run in ``bag`` and a note when its trajectory is unknown; with
    ``partial`` a run that did not complete too (its summary carries the status)."""
    started = time.perf_counter()
    result, info = load_run(bag, partial=partial)
    try:
        with np.errstate(all="ignore"):  # a diverged run's RMSE may overflow: reported, not warned
            scores = result.scores()
    except ValueError as exc:
        raise BagError(f"{bag}: cannot be scored ({exc})") from None
    summary = RunSummary(
        controller=result.controller, trajectory=info.trajectory, engine=ENGINE, seed=info.seed,
        duration_s=duration_of(result, info), steps=result.steps, scores=scores,
        wall_s=time.perf_counter() - started, bag=str(bag), status=info.status if partial else None,
    )
    return summary, None if info.known else unknown_trajectory_note(bag)


def paper_order(summary: RunSummary) -> tuple[int, int]:
    """Tables' order: trajectories as registered, controllers as installed (the paper's first); others last."""
    names = list(TRAJECTORIES)
    t = names.index(summary.trajectory) if summary.trajectory in names else len(names)
    return t, registry.rank(summary.controller)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-score``."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0].split(": ", 1)[1])
    parser.add_argument("bags", nargs="+", metavar="BAG_OR_DIR", help="bags, or directories of bags (runs/<time>/)")
    parser.add_argument("--format", default="table", choices=("table", "json"), help="table (default) or json")
    parser.add_argument("--partial", action="store_true",
                        help="also score runs that did not complete (interrupted, diverged, ...), marked as such")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``arm-score``: Tables 2 and 3 from bags; the exit status."""
    return guard(PROG, lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    summaries: list[RunSummary] = []
    try:
        for bag in expand_bags(args.bags):
            summary, note = score_bag(bag, args.partial)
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
    sys.stdout.flush()  # a closed stdout fails here, inside guard (one line), not at exit
    return 0


if __name__ == "__main__":
    sys.exit(main())
