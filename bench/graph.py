#!/usr/bin/env python3
"""Graph engine throughput: closed-loop steps/s of the multi-process graph, beside bare rclpy.

The graph: :func:`arm_controller.engines.graph.run_graph` (plant, controller and recorder as three
processes on a domain of their own, recorder on), one controller, a short run repeated.
Two figures per run:

* loop: steps / (wall time from the plant's "graph matched: starting the run" log line
  to its "run complete" line): the lockstep itself;
* end to end: steps / ``RunResult.wall_s`` (process start-up, discovery, the loop, the
  recorder closing the bag, stopping the controller).

The anchor, measured in the same invocation: :func:`bench.pingpong.measure_pingpong`,
two processes in lockstep with the executor (EventsExecutor) and QoS (reliable) the
nodes use, messages deserialized (not raw, as the nodes do). One graph step is one such
round trip plus the controller-state message, the recorder and the two laws.

From the loop rate, the time of the paper's full experiment (8 runs of 100 000 steps) is
estimated, with and without the measured per-run overhead.

Usage (from the repository root)::

    python bench/graph.py [--duration 2] [--repeats 3] [--controller nftsmc_arbnn] [--json]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` and `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arm_controller.controllers.registry import controller_types
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.paths import config_dir
from arm_controller.trajectories import TRAJECTORIES
from bench.pingpong import measure_pingpong

PAPER_RUNS = 8  # 4 controllers x 2 trajectories
PAPER_STEPS = 100_000  # 10 s at dt = 1e-4 s
_LOG_TIME = re.compile(r"^\[\w+\] \[(\d+\.\d+)\] \[plant\]: (.*)$")


@dataclass
class GraphRun:
    steps: int
    loop_s: float
    wall_s: float
    bag_bytes: int

    @property
    def loop_rate(self) -> float:
        return self.steps / self.loop_s

    @property
    def overhead_s(self) -> float:
        return self.wall_s - self.loop_s


@dataclass
class GraphBench:
    controller: str
    trajectory: str
    duration_s: float
    runs: list[GraphRun] = field(default_factory=list)
    pingpong_steps: int = 0
    pingpong_rates: list[float] = field(default_factory=list)

    @property
    def loop_rate(self) -> float:
        return statistics.median(r.loop_rate for r in self.runs)

    @property
    def end_to_end_rate(self) -> float:
        return statistics.median(r.steps / r.wall_s for r in self.runs)

    @property
    def overhead_s(self) -> float:
        return statistics.median(r.overhead_s for r in self.runs)

    @property
    def pingpong_rate(self) -> float:
        return statistics.median(self.pingpong_rates)

    @property
    def ratio(self) -> float:
        return self.loop_rate / self.pingpong_rate

    def paper_estimate_s(self, with_overhead: bool) -> float:
        per_run = PAPER_STEPS / self.loop_rate + (self.overhead_s if with_overhead else 0.0)
        return PAPER_RUNS * per_run

    def as_dict(self) -> dict[str, object]:
        return {
            "controller": self.controller,
            "trajectory": self.trajectory,
            "duration_s": self.duration_s,
            "runs": [{**asdict(r), "loop_rate": r.loop_rate, "overhead_s": r.overhead_s} for r in self.runs],
            "graph_loop_steps_per_s": self.loop_rate,
            "graph_end_to_end_steps_per_s": self.end_to_end_rate,
            "graph_overhead_s_per_run": self.overhead_s,
            "pingpong": {"executor": "events", "qos": "reliable", "raw": False, "steps": self.pingpong_steps,
                         "rates": self.pingpong_rates, "median": self.pingpong_rate},
            "ratio_graph_to_pingpong": self.ratio,
            "paper_experiment": {"runs": PAPER_RUNS, "steps_per_run": PAPER_STEPS,
                                 "loop_only_s": self.paper_estimate_s(False),
                                 "with_overhead_s": self.paper_estimate_s(True)},
        }


def loop_seconds(plant_log: Path) -> float:
    """Wall seconds between the plant's start and end-of-run log lines."""
    start, end = loop_window(plant_log)
    return end - start


def loop_window(plant_log: Path) -> tuple[float, float]:
    """Wall clock (epoch s) of the plant's start and end-of-run log lines."""
    start = end = None
    for line in plant_log.read_text(errors="replace").splitlines():
        match = _LOG_TIME.match(line)
        if not match:
            continue
        stamp, text = float(match.group(1)), match.group(2)
        if text.startswith("graph matched"):
            start = stamp
        elif text.startswith("run complete"):
            end = stamp
    if start is None or end is None:
        raise RuntimeError(f"{plant_log}: no start / run-complete lines")
    return start, end


def bench_graph(
    controller_type: str, trajectory: str, duration: float, repeats: int, composed: bool = False
) -> list[GraphRun]:
    plant = load_plant(config_dir(), {"duration": duration})
    controller = load_controller(config_dir(), controller_type, {"trajectory": trajectory})
    runs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="bench-graph-") as tmp:
            out = Path(tmp)
            result, bag = run_graph(plant, controller, out, composed=composed)
            name = f"{controller_type}-{trajectory}"
            size = sum(p.stat().st_size for p in bag.iterdir())
            log = out / "logs" / f"{name}-{'composed' if composed else 'plant'}.log"
            runs.append(GraphRun(result.steps, loop_seconds(log), result.wall_s, size))
    return runs


def _print_table(b: GraphBench) -> None:
    print(f"graph engine: {b.controller} on {b.trajectory}, {b.duration_s:g} s sim per run, recorder on")
    header = (f"{'run':>4} {'steps':>7} {'loop s':>8} {'loop steps/s':>13} {'wall s':>7} "
              f"{'overhead s':>11} {'bag MB':>7}")
    print(f"  {header}")
    for i, r in enumerate(b.runs, 1):
        print(f"  {i:>4} {r.steps:>7} {r.loop_s:>8.2f} {r.loop_rate:>13,.0f} {r.wall_s:>7.2f} {r.overhead_s:>11.2f}"
              f" {r.bag_bytes / 1e6:>7.1f}")
    print()
    print(f"  {'':<46} {'median':>10}")
    print(f"  {'graph closed loop [steps/s]':<46} {b.loop_rate:>10,.0f}")
    print(f"  {'graph end to end, start-up included [steps/s]':<46} {b.end_to_end_rate:>10,.0f}")
    print(f"  {'bare rclpy round trips (events, reliable) [1/s]':<46} {b.pingpong_rate:>10,.0f}"
          f"   repeats: {', '.join(f'{x:,.0f}' for x in b.pingpong_rates)}")
    print(f"  {'ratio graph / bare rclpy':<46} {b.ratio:>10.2f}")
    print()
    print(f"  paper experiment ({PAPER_RUNS} runs x {PAPER_STEPS:,} steps): "
          f"{b.paper_estimate_s(False) / 60:.1f} min of lockstep, "
          f"{b.paper_estimate_s(True) / 60:.1f} min with {b.overhead_s:.1f} s overhead per run")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--controller", choices=controller_types(), default="nftsmc_arbnn")
    parser.add_argument("--trajectory", choices=tuple(TRAJECTORIES), default="periodic")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per graph run (default 2)")
    parser.add_argument("--repeats", type=int, default=3, help="graph runs and ping-pong repeats (default 3)")
    parser.add_argument("--pingpong-steps", type=int, default=20_000, help="round trips per ping-pong repeat")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.repeats < 1 or args.pingpong_steps < 1:
        parser.error("--duration must be > 0, --repeats and --pingpong-steps >= 1")
    started = time.perf_counter()
    # Interleaved, so that machine noise hits every figure alike.
    b = GraphBench(args.controller, args.trajectory, args.duration, pingpong_steps=args.pingpong_steps)
    c = GraphBench(args.controller, args.trajectory, args.duration, pingpong_steps=args.pingpong_steps)
    raw_rates: list[float] = []
    for _ in range(args.repeats):
        b.runs += bench_graph(args.controller, args.trajectory, args.duration, 1)
        raw_rates += measure_pingpong(args.pingpong_steps, executor="events", raw=True, qos="reliable", repeats=1)
        b.pingpong_rates += measure_pingpong(args.pingpong_steps, executor="events", raw=False, qos="reliable",
                                             repeats=1)
        c.runs += bench_graph(args.controller, args.trajectory, args.duration, 1, composed=True)
    raw = statistics.median(raw_rates)
    c.pingpong_rates = b.pingpong_rates  # one anchor for both (--json failed on an empty list)
    if args.json:
        print(json.dumps({
            "graph": b.as_dict(), "composed": c.as_dict(),
            "pingpong_raw": {"executor": "events", "qos": "reliable", "raw": True, "rates": raw_rates, "median": raw},
            "ratio_graph_to_raw_pingpong": b.loop_rate / raw,
            "bench_wall_s": time.perf_counter() - started,
        }))
    else:
        _print_table(b)
        print(f"  {'bare rclpy round trips, raw bytes (as the nodes) [1/s]':<46} {raw:>10,.0f}"
              f"   repeats: {', '.join(f'{x:,.0f}' for x in raw_rates)}")
        print(f"  {'ratio graph / bare rclpy raw':<46} {b.loop_rate / raw:>10.2f}")
        print()
        print(f"composed (the three nodes in one process, one EventsExecutor): "
              f"{c.loop_rate:,.0f} steps/s closed loop (median; runs: "
              f"{', '.join(f'{r.loop_rate:,.0f}' for r in c.runs)}); real time at 10 kHz needs 10,000")
        print(f"  paper experiment composed: {c.paper_estimate_s(True) / 60:.1f} min with start-up")
        print(f"  (bench took {time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
