"""``arm-replay BAG --controller TYPE``: a controller fed with the joint states of a bag.

The recorded ``/joint_states`` (positions and stamps) go through the controller open
loop, exactly as the controller node would have computed on them: the reference is
sampled at each stamp, dt comes from the stamps, the joint order from the names of the
first state. The commands are *not* applied: the states stay the recorded ones. So a
controller can be evaluated on data recorded elsewhere (later: on hardware).

The new bag (rosbags Writer, MCAP) holds the original ``/joint_states`` (CDR bytes as
they were) and the replayed ``/robot_joint_commands`` and ``/controller_state`` (the
nodes' layouts). The replayed commands are compared with the recorded ones (by stamp):
max |difference| and RMS per joint, and how many are bitwise equal. Replaying a bag
with the controller and parameters that produced it gives identical commands.

Configuration: ``--config FILE`` (a ROS 2 parameter file of the controller), else the
run's own ``params/<name>-controller.yaml`` when TYPE is the recorded controller, else
the package's ``config/<TYPE>.yaml``; the trajectory is always the original run's, as
the bag recorded it (:mod:`arm_controller.bags.runinfo`). ``--trajectory`` names it only when
the bag does not say; one that disagrees with the recorded reference is refused, as is a
bag whose name or parameter files disagree with its content. Only complete runs are
replayed, unless ``--partial``. The new bag carries chunk CRCs and a run status (the
source's, with this controller). Bad input, a bag that did not complete, or an output
that cannot be written exits with status 2 and one line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from arm_controller import wire
from arm_controller.bags.read import BagError
from arm_controller.cli.common import LawListingParser, guard
from arm_controller.controllers import registry
from arm_controller.engines.inprocess import RunFailed
from arm_controller.engines.replay import PROG, replay
from arm_controller.wire import EXIT_BAD_INPUT, EXIT_RUN_FAILED
from arm_sim.params import ConfigError


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-replay``."""
    parser = LawListingParser(prog=PROG, description=__doc__.split("\n")[0].split(": ", 1)[1])
    parser.add_argument("bag", type=Path, metavar="BAG", help=f"a recorded bag with {wire.JOINT_STATES}")
    parser.add_argument("--controller", required=True, metavar="TYPE",
                        help=f"an installed control law: {', '.join(registry.controller_types())}")
    parser.add_argument("--config", type=Path, default=None, metavar="FILE", help="controller parameter file")
    parser.add_argument("--output", type=Path, default=None, metavar="NEWBAG",
                        help="the new bag (default <bag dir>/replay/<bag name>-<TYPE>)")
    parser.add_argument("--trajectory", default=None, help="reference, when the bag does not say")
    parser.add_argument("--partial", action="store_true", help="also replay a run that did not complete")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``arm-replay``: replay a bag through a controller; the exit status."""
    return guard(PROG, lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        report = replay(args.bag, args.controller, args.output, args.config, args.trajectory, args.partial)
    except (BagError, ConfigError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunFailed as exc:  # the law raised or returned what no engine passes on
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    print("\n".join(report.lines()))
    sys.stdout.flush()  # a closed stdout fails here, inside guard (one line), not at exit
    return 0


if __name__ == "__main__":
    sys.exit(main())
