"""``arm-plot BAG_OR_DIR... --out DIR [--pdf]``: the paper's figures from recorded bags.

Figures (PNG, and PDF with ``--pdf``), numbered as in the paper where it has them:

- ``fig08-reference-<trajectory>``: the reference qd, qd' per joint (Fig. 8), from the
  reference recorded in the bags;
- ``fig09``/``fig10`` (periodic), ``fig13``/``fig14`` (aperiodic) ``-position-joint<j>``:
  position tracking per joint, with an enlargement near t = 6.59 s (joint 1) and
  4.92 s (joint 2), the paper's partial enlargements (a run that ends before them gets
  its middle, and the enlargement's title says so);
- ``fig11``/``fig12``, ``fig15``/``fig16`` ``-velocity-joint<j>``: velocity tracking, the
  velocity low-passed as for the metric (1/(0.2 s + 1)), same enlargements; the reference
  is drawn raw (what the velocity RMSE compares with) and through the same filter (where
  a law that lags only by the filter lies);
- ``error-<trajectory>``, ``effort-<trajectory>``: tracking error and commanded torque
  (every sample and a 10 ms moving average) per controller and joint;
- ``fig17-nn-weights``: ||W_hat|| over time of every run whose law records adaptive
  weights (the proposed controller in the paper), periodic vs aperiodic (Fig. 17),
  linear and logarithmic.

Other trajectories (e.g. pick_and_place) get the same figures without a number.
Every controller has one colour, line style and marker in every figure (:func:`colour`,
:func:`line_style`: assigned in the order of the installed laws), so curves that lie
within a line's width of each other stay apart; the legend is beside the axes, never over
the curves. Matplotlib runs with the Agg backend (no display needed).

Only complete runs are drawn unless ``--partial`` (then a run that did not complete is
labelled with its status, e.g. ``Proposed (diverged at t = 0.0014 s)``). Any bag of two
samples or more is drawn: short runs get windows and averages that fit them, values
that are not finite are cut (left out of the curves and the axis limits). A bag that
cannot be used, or an ``--out`` that cannot be written, is one line and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from arm_controller.analysis.plots import PROG, label_runs, make_figures
from arm_controller.bags.read import BagError
from arm_controller.bags.runinfo import UNKNOWN, expand_bags, load_run
from arm_controller.cli.common import guard
from arm_controller.errors import describe_os_error
from arm_controller.result import RunResult, RunStatus
from arm_controller.wire import EXIT_BAD_INPUT


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-plot``."""
    parser = argparse.ArgumentParser(prog=PROG, description="The paper's figures (Figs. 8-17) from recorded bags.")
    parser.add_argument("bags", nargs="+", metavar="BAG_OR_DIR", help="bags, or directories of bags (runs/<time>/)")
    parser.add_argument("--out", type=Path, required=True, help="directory for the figures (created)")
    parser.add_argument("--pdf", action="store_true", help="also write PDF")
    parser.add_argument("--partial", action="store_true",
                        help="also draw runs that did not complete (labelled with their status)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``arm-plot``: the figures of the given bags; the exit status."""
    return guard(PROG, lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    loaded: list[tuple[RunResult, Path]] = []
    statuses: dict[Path, RunStatus] = {}
    try:
        for bag in expand_bags(args.bags):
            result, info = load_run(bag, partial=args.partial)
            if not info.known:
                print(f"{PROG}: {bag}: trajectory unknown; its figures are named '{UNKNOWN}'", file=sys.stderr)
            loaded.append((result, bag))
            if info.status is not None:
                statuses[bag] = info.status
    except BagError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        paths = make_figures(label_runs(loaded, statuses), args.out, args.pdf)
    except OSError as exc:
        print(f"{PROG}: --out {args.out}: cannot write figures ({describe_os_error(exc)})", file=sys.stderr)
        return EXIT_BAD_INPUT
    for path in paths:
        print(path)
    sys.stdout.flush()  # a closed stdout fails here, inside guard (one line), not at exit
    return 0


if __name__ == "__main__":
    sys.exit(main())
