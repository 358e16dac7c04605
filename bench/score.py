#!/usr/bin/env python3
"""Scoring speed: seconds to read one recorded 10 s run back from its bag and score it.

Records one run through the composed graph (``--duration``, default 10 s = 100,000 steps,
four topics), then times ``score_run(arm_controller.bags.read.read_run(bag))`` (rosbags reader,
vectorised CDR decoding, RMSE and the low-pass filter) ``--repeats`` times and prints the
median, beside the time to merely iterate the bag's messages with rosbags (the anchor:
what any reader of this bag pays).

    python bench/score.py [--duration 10] [--repeats 5] [--bag EXISTING_BAG]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rosbags.highlevel import AnyReader

from arm_controller.bags.read import JOINT_TOPIC, STATE_TOPIC, read_run
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.paths import config_dir
from arm_controller.analysis.metrics import score_run


def _iterate(bag: Path) -> int:
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in (STATE_TOPIC, JOINT_TOPIC)]
        return sum(1 for _ in reader.messages(connections=conns))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--bag", type=Path, default=None, help="score this bag instead of recording one")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-score-") as tmp:
        bag = args.bag
        if bag is None:
            plant = load_plant(config_dir(), {"duration": args.duration})
            controller = load_controller(config_dir(), "nftsmc_arbnn", {"trajectory": "periodic"})
            _, bag = run_graph(plant, controller, Path(tmp), composed=True)
        score_s, iterate_s = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            result = read_run(bag)
            score_run(result)
            score_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            messages = _iterate(bag)
            iterate_s.append(time.perf_counter() - t)
        size = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
        print(f"bag: {result.steps:,} steps, {messages:,} messages on the two scored topics, {size:.1f} MB")
        print(f"  read_run + scores      median {statistics.median(score_s):.2f} s   "
              f"({', '.join(f'{x:.2f}' for x in score_s)})   target < 1 s")
        print(f"  rosbags iteration only median {statistics.median(iterate_s):.2f} s   "
              f"({', '.join(f'{x:.2f}' for x in iterate_s)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
