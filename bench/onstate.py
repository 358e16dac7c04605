#!/usr/bin/env python3
"""CPU time of the controller's per-sample path without ROS: decode, law, command and /controller_state.

``ControllerLifecycle.on_state`` on pre-encoded ``JointState`` bytes, as the controller
node calls it for each state (the publishes and the executor are not in it). CPU time
(``time.process_time``) is less sensitive than the wall clock to a loaded machine.
Another tree's code is measured with ``PYTHONPATH=TREE`` (the script only imports the
package)::

    python bench/onstate.py [--law nftsmc_arbnn] [--samples 40000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from arm_controller.controllers import registry
from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.engines.experiment import load_controller
from arm_controller.nodes.controller_lifecycle import ControllerLifecycle
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import JointStateCodec


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--law", choices=registry.names(), default="nftsmc_arbnn")
    parser.add_argument("--samples", type=int, default=40_000, help="states per repeat (default 40000)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (default 3)")
    args = parser.parse_args(argv)
    if args.samples < 1 or args.repeats < 1:
        parser.error("--samples and --repeats must be >= 1")
    lifecycle = ControllerLifecycle(args.law, registry.get(args.law).term_names, lambda m: None, lambda m: None)
    lifecycle.configure(load_controller(config_dir(), args.law, {}), ControllerNodeConfig())
    lifecycle.activate()
    codec = JointStateCodec(("joint1", "joint2"))
    states = [codec.encode(k * 100_000, (0.1 * math.sin(k * 1e-4), 0.1 * math.cos(k * 1e-4)), (0.0, 0.0), (0.0, 0.0))
              for k in range(args.samples * args.repeats)]
    per_sample = []
    for r in range(args.repeats):
        batch = states[r * args.samples:(r + 1) * args.samples]
        start = time.process_time()
        for data in batch:
            lifecycle.on_state(data)
        per_sample.append((time.process_time() - start) / args.samples * 1e6)
    assert lifecycle.loop is not None and lifecycle.loop.answered == len(states), lifecycle.summary()
    print(f"{args.law} on_state [CPU us per sample]: median {statistics.median(per_sample):.1f} "
          f"(repeats {' '.join(f'{x:.1f}' for x in per_sample)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
