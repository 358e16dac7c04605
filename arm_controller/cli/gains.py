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
and the disturbance bound, through |M0^-1| row sums. ``arm-gains`` prints them as a
table with units (``--format json``: the numbers alone, ``{trajectory: {eta, rho,
varphi: [j1, j2]}}`` in rad/s^2).
"""

from __future__ import annotations

import argparse
import json
import sys

from arm_controller.cli.common import guard, require_stdout
from arm_controller.controllers.config import NFTSMCTDEConfig
from arm_controller.controllers.gains import PROG, Pair, parse_trajectories, stability_bounds
from arm_controller.wire import EXIT_BAD_INPUT
from arm_sim import params
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig

# bound -> (the condition, the parameter of the sliding-mode laws that takes it); all in rad/s^2.
BOUNDS = {
    "eta": ("|Delta + N|, Eq. 32", "lumped_bound"),
    "rho": ("|eps|, Eq. 44", "tde_error_bound"),
    "varphi": ("|Delta N|, Eq. 44", "nn_error_bound"),
}
UNIT = "rad/s^2"


def format_table(bounds: dict[str, dict[str, Pair]], delay: int, dt: float) -> str:
    """The bounds as a table: one row per bound, one column per trajectory and joint."""
    header = ["bound", "condition", "parameter", "unit",
              *(f"{name} J{j + 1}" for name in bounds for j in (0, 1))]
    rows = [[key, condition, parameter, UNIT, *(f"{b[key][j]:.4g}" for b in bounds.values() for j in (0, 1))]
            for key, (condition, parameter) in BOUNDS.items()]
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        pairs = enumerate(zip(cells, widths, strict=True))
        return "  ".join(c.ljust(w) if i < 4 else c.rjust(w) for i, (c, w) in pairs)  # text left, numbers right

    title = (f"Switching-gain bounds from the paper's stability conditions, along each reference with perfect "
             f"tracking (TDE delay L = {delay} sample(s) = {delay * dt * 1e3:g} ms); a gain must exceed its bound")
    return "\n".join([title, line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)])


def main(argv: list[str] | None = None) -> int:
    """``arm-gains``; bad input or a closed stdout: one line and exit 2 (cli.guard)."""
    return guard(PROG, lambda: _main(argv))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-gains``."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--trajectories", default="periodic,aperiodic", help="comma list (default: both)")
    parser.add_argument("--delay", type=int, default=1, help="TDE delay L in samples (1-1000, default 1)")
    parser.add_argument("--format", default="table", choices=("table", "json"),
                        help="table (default: with units) or json (the numbers, in rad/s^2)")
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
    plant = PlantConfig()
    out = {name: stability_bounds(plant, name, args.delay) for name in names}
    print(json.dumps(out, indent=2) if args.format == "json" else format_table(out, args.delay, plant.dt))
    return 0


if __name__ == "__main__":
    sys.exit(main())
