"""``arm-score BAG_OR_DIR...``: the paper's Tables 2 and 3 from recorded bags.

Each bag is read back (``arm_controller.bags.read.read_run``) and scored with the paper's
metrics (per-joint RMSE of position and of the low-passed velocity), printed in the
layout of Tables 2 and 3 beside the paper's values, or with ``--format json`` in the
contract of ``arm-experiment``:

    {"runs": [{"controller", "trajectory", "engine": "bag", "seed", "duration_s", "steps",
               "rmse": {"position": [j1, j2], "velocity": [j1, j2]}, "wall_s", "bag"}]}

(``wall_s`` = seconds to read and score the bag; ``seed`` -1 when neither the bag's run
status nor the run's parameter file names it). A directory argument stands for the
bags in it. Controller, trajectory and seed come from what the bag recorded
(:mod:`arm_controller.bags.runinfo`): a bag name or parameter file that disagrees is refused.

Only complete runs are scored: a bag whose status (:mod:`arm_controller.bags.runstatus`) is
interrupted, diverged, timed out, failed or unknown stops with one line naming the bag,
its status and time, exit status 2. ``--partial`` takes such runs anyway: the JSON gains
``status``, ``status_time_s``, ``planned_steps`` and ``status_detail``, ``duration_s``
and ``steps`` are what was recorded, ``rmse`` is null for a diverged run (and each
value that is not finite); the table marks the run (see :mod:`arm_controller.analysis.report`).
A bag polluted by cross-talk is refused even then. A missing, empty, truncated,
corrupt (chunk CRC) or foreign bag stops with one line naming the file and what is
wrong, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from arm_controller.analysis.report import RunSummary, format_tables
from arm_controller.analysis.score import PROG, paper_order, score_bag
from arm_controller.bags.read import BagError
from arm_controller.bags.runinfo import expand_bags
from arm_controller.cli.common import guard
from arm_controller.wire import EXIT_BAD_INPUT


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
