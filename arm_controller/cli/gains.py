"""Switching gains from the paper's stability conditions (the paper gives no values).

The sliding dynamics under Eq. 33/45 are s' = O2 (-varpi s + residual - k sign(s)), so
s -> 0 needs k > |residual| per joint. The residual is, per law:
- NFTSMC (Eq. 32): the lumped term Delta + N itself, |Delta + N| <= eta.
- with TDE (Eq. 44): the estimation error eps, the change of the lumped term over the
  delay L, plus a fresh noise sample: |eps| <= rho.
- with the ARBNN (Eq. 44): |Delta N| <= varphi; with the TDE beside it, what the network
  must cover is the part of N the TDE cannot follow, its change over the delay.

This module evaluates those bounds along the reference with perfect tracking (the
state the sliding mode is meant to hold), from the true plant's inverse dynamics:

    Delta + N = M0^-1 (M0 qd'' + C0 qd' + G0 - U*),   U* = M qd'' + C qd' + G + f + Up,

and adds the worst case of what the inverse dynamics leave out: half the backlash band
and the disturbance bound, through |M0^-1| row sums. ``arm-gains`` prints them.
"""

from __future__ import annotations

import argparse
import json
import sys

from arm_controller.cli.common import guard, require_stdout
from arm_controller.controllers.config import NFTSMCTDEConfig
from arm_controller.controllers.gains import PROG, parse_trajectories, stability_bounds
from arm_controller.wire import EXIT_BAD_INPUT
from arm_sim import params
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig


def main(argv: list[str] | None = None) -> int:
    """``arm-gains``; bad input or a closed stdout: one line and exit 2 (cli.guard)."""
    return guard(PROG, lambda: _main(argv))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-gains``."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--trajectories", default="periodic,aperiodic", help="comma list (default: both)")
    parser.add_argument("--delay", type=int, default=1, help="TDE delay L in samples (1-1000, default 1)")
    return parser


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        require_stdout()
        names = parse_trajectories(args.trajectories)
        # The delay's limits are the controller's (tde_delay).
        next(p for p in params.schema(NFTSMCTDEConfig) if p.name == "tde_delay").check(args.delay, "--delay")
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = {name: stability_bounds(PlantConfig(), name, args.delay) for name in names}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
