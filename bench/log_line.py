#!/usr/bin/env python3
"""One log line: rclpy's logger against :class:`arm_controller.nodes.node_log.QuickLog`, side by side.

Both print through rcutils to the console (sent to /dev/null here) and ``/rosout``; rclpy's
looks its caller up with ``inspect`` on every call. Medians and maxima of ``--lines`` calls
each, alternating in rounds, in microseconds.

    python bench/log_line.py [--lines 300] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import rclpy

from arm_controller.engines.isolation import DomainLease, apply_to_current_process
from arm_controller.nodes.node_log import QuickLog


def _times(log: Callable[[str], object], lines: int) -> list[float]:
    out = []
    for i in range(lines):
        start = time.perf_counter_ns()
        log(f"line {i}")
        out.append((time.perf_counter_ns() - start) * 1e-3)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--lines", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    with DomainLease() as lease:
        apply_to_current_process(lease)
        rclpy.init(domain_id=lease.domain_id)
        node = rclpy.create_node("bench_log_line")
        report = os.fdopen(os.dup(sys.stdout.fileno()), "w")
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.dup2(null, sys.stderr.fileno())
        quick = QuickLog(node.get_logger())
        results: dict[str, list[float]] = {"rclpy": [], "QuickLog": []}
        for _ in range(args.rounds):
            results["rclpy"] += _times(node.get_logger().info, args.lines)
            results["QuickLog"] += _times(quick.info, args.lines)
        node.destroy_node()
        rclpy.try_shutdown()
    print("| logger | median [us] | max [us] |\n| --- | ---: | ---: |", file=report)
    for name, times in results.items():
        print(f"| {name} | {statistics.median(times):.1f} | {max(times):.1f} |", file=report)
    ratio = statistics.median(results["rclpy"]) / statistics.median(results["QuickLog"])
    print(f"rclpy / QuickLog (medians): {ratio:.1f}x", file=report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
