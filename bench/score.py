#!/usr/bin/env python3
"""Bag size and scoring speed of one recorded 10 s run, uncompressed and zstd, side by side.

Records one run through the composed graph (``--duration``, default 10 s = 100,000 steps,
four topics; the recorder's default compression), or takes ``--bag``, then writes two
twins of it with :class:`arm_controller.bags.write.CrcWriter`: every message, CDR bytes,
log times, topics, types, offered QoS and run status unchanged, once with uncompressed
chunks (``compression: none``, the bags of before zstd) and once with zstd chunks (the
default now). For each twin it prints the size on disk and the median over
``--repeats`` of the time to read it back and score it
(``score_run(arm_controller.bags.read.read_run(bag))``: rosbags reader, chunk decompression,
vectorised CDR decoding, RMSE and the low-pass filter), the two timed alternately; and
the time to merely iterate the two scored topics with rosbags (what any reader pays).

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

from arm_controller.analysis.metrics import score_run
from arm_controller.bags.read import read_run
from arm_controller.bags.runstatus import read_status
from arm_controller.bags.write import COMPRESSIONS, CrcWriter
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.paths import config_dir
from arm_controller.wire import CONTROLLER_STATE, JOINT_STATES


def bag_bytes(bag: Path) -> int:
    """Bytes on disk of a bag directory (metadata.yaml and the .mcap)."""
    return sum(p.stat().st_size for p in bag.iterdir())


def copy_bag(source: Path, target: Path, compression: str) -> Path:
    """``source`` rewritten message for message into the new bag ``target`` with ``compression``."""
    writer = CrcWriter(target, compression=compression)
    writer.open()
    with AnyReader([source]) as reader:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                                             offered_qos_profiles=c.ext.offered_qos_profiles)  # type: ignore[union-attr]
                 for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            writer.write(conns[conn.id], stamp, raw)
    status = read_status(source)
    if status is not None:
        writer.set_status(status)
    writer.close()
    return target


def _iterate(bag: Path) -> int:
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in (CONTROLLER_STATE, JOINT_STATES)]
        return sum(1 for _ in reader.messages(connections=conns))


def main(argv: list[str] | None = None) -> int:
    """Record (or take) a bag, write its twins, time scoring each; print sizes, medians and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--bag", type=Path, default=None, help="use this bag instead of recording one")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.repeats < 1:
        parser.error("--duration must be > 0 and --repeats >= 1")
    with tempfile.TemporaryDirectory(prefix="bench-score-") as tmp:
        source = args.bag
        if source is None:
            plant = load_plant(config_dir(), {"duration": args.duration})
            controller = load_controller(config_dir(), "nftsmc_arbnn", {"trajectory": "periodic"})
            _, source = run_graph(plant, controller, Path(tmp) / "recorded", composed=True)
        twins = {c: copy_bag(source, Path(tmp) / c, c) for c in COMPRESSIONS}
        score_s: dict[str, list[float]] = {c: [] for c in twins}
        iterate_s: dict[str, list[float]] = {c: [] for c in twins}
        steps = messages = 0
        for i in range(args.repeats):
            for c in (COMPRESSIONS if i % 2 == 0 else COMPRESSIONS[::-1]):
                t = time.perf_counter()
                result = read_run(twins[c])
                score_run(result)
                score_s[c].append(time.perf_counter() - t)
                t = time.perf_counter()
                messages = _iterate(twins[c])
                iterate_s[c].append(time.perf_counter() - t)
                steps = result.steps
        print(f"one run: {steps:,} steps, {messages:,} messages on the two scored topics; "
              f"medians of {args.repeats}, timed alternately")
        print(f"  {'chunks':<8} {'bag MB':>8} {'read_run + scores s':>20} {'rosbags iteration s':>20}")
        for c in ("none", "zstd"):
            print(f"  {c:<8} {bag_bytes(twins[c]) / 1e6:>8.1f} {statistics.median(score_s[c]):>20.3f} "
                  f"{statistics.median(iterate_s[c]):>20.3f}   "
                  f"(scores: {', '.join(f'{x:.2f}' for x in score_s[c])})")
        size = bag_bytes(twins["zstd"]) / bag_bytes(twins["none"])
        slower = statistics.median(score_s["zstd"]) / statistics.median(score_s["none"])
        print(f"  zstd / none: size {size:.3f} (target <= 0.5), scoring time {slower:.3f} (target <= 1.2)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
