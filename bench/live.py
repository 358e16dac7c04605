#!/usr/bin/env python3
"""Live-view overhead: lockstep steps/s of graph runs with and without ``--live``, side by side.

Each repeat runs the same graph run (:func:`arm_controller.engines.graph.run_graph`, recorder on)
once without the live node and once with it (``live={"port": 0, "rate": RATE}``), in
alternating order, so machine noise hits both alike. With the live view on, a WebSocket
client (the ``websockets`` package, Foxglove's protocol) connects as soon as the node
names its port, subscribes to every advertised channel and reads everything: the cost
measured is that of a live view somebody watches (the node forwards nothing while no
client is connected). The figure is the lockstep rate, steps / (wall time between the
plant's "graph matched" and "run complete" log lines, :func:`bench.graph.loop_seconds`);
the medians, their ratio and the median of the per-repeat ratios (the two runs of a
repeat are back to back, so they share the machine's load) are printed, with the
messages the client received. On a machine loaded by other work the wall-time rates
scatter widely; the CPU seconds each node spends per 1000 lockstep steps during the loop
(sampled from /proc) do not depend on the load, and the lockstep is CPU-bound (three
processes on two cores), so their sum with and without the live view is the figure to
trust there.

    python bench/live.py [--duration 2] [--repeats 5] [--rate 100] [--composed]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` and `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import websockets
from websockets.typing import Subprotocol

from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import run_graph
from arm_controller.paths import config_dir
from bench.graph import loop_window

_TICK = os.sysconf("SC_CLK_TCK")
NODES = ("plant", "controller", "recorder", "live")

_PORT = re.compile(r"live view on ws://[^:]+:(\d+)")
SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]


async def _consume(port: int, stop: threading.Event) -> int:
    """Subscribe to every channel and read until ``stop``; the data messages received."""
    received = 0
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        subscribed = False
        while not stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, bytes):
                received += frame[0] == 0x01
            elif not subscribed and json.loads(frame).get("op") == "advertise":
                channels = json.loads(frame)["channels"]
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": c["id"], "channelId": c["id"]} for c in channels]}))
                subscribed = True
    return received


def _watcher(log: Path, stop: threading.Event, out: list[int]) -> None:
    """Wait for the live node's port in ``log``, then consume until ``stop``."""
    while not stop.is_set():
        match = _PORT.search(log.read_text(errors="replace")) if log.exists() else None
        if match:
            try:
                out.append(asyncio.run(_consume(int(match.group(1)), stop)))
            except OSError:
                out.append(-1)
            return
        time.sleep(0.02)


class CpuSampler:
    """CPU seconds of this process's children (the graph's nodes) over wall time, from /proc."""

    def __init__(self) -> None:
        self.series: dict[int, list[tuple[float, float]]] = {}
        self.names: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> CpuSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _run(self) -> None:
        me = os.getpid()
        while not self._stop.wait(0.05):
            for path in Path("/proc").iterdir():
                entry = path.name
                if not entry.isdigit():
                    continue
                try:
                    stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
                    if int(stat[1]) != me:  # field 4, ppid
                        continue
                    pid = int(entry)
                    if pid not in self.names:
                        cmd = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
                        module = next((c.decode() for c in cmd if c.startswith(b"arm_controller.nodes.")), "")
                        self.names[pid] = module.rsplit(".", 1)[-1].removesuffix("_node").removesuffix("_session")
                    cpu = (int(stat[11]) + int(stat[12])) / _TICK  # fields 14, 15: utime, stime
                    self.series.setdefault(pid, []).append((time.time(), cpu))
                except (OSError, IndexError, ValueError):
                    continue

    def cpu_between(self, start: float, end: float) -> dict[str, float]:
        """CPU seconds each node used between the wall times ``start`` and ``end`` (epoch s)."""
        out: dict[str, float] = {}
        for pid, series in self.series.items():
            before = [c for t, c in series if t <= start] or [series[0][1]]
            upto = [c for t, c in series if t <= end] or [series[0][1]]
            name = self.names.get(pid, "") or "other"
            out[name] = out.get(name, 0.0) + upto[-1] - before[-1]
        return out


def one_run(duration: float, controller_type: str, live_rate: float | None, composed: bool,
            topics: tuple[str, ...] = ()) -> tuple[float, int, dict[str, float]]:
    """Lockstep steps/s of one graph run, the messages a client received (-1: no live view)
    and each node's CPU seconds per 1000 lockstep steps."""
    plant = load_plant(config_dir(), {"duration": duration})
    controller = load_controller(config_dir(), controller_type, {"trajectory": "periodic"})
    name = f"{controller_type}-periodic"
    with tempfile.TemporaryDirectory(prefix="bench-live-") as tmp:
        out = Path(tmp)
        stop = threading.Event()
        received: list[int] = []
        watcher = None
        if live_rate is not None:
            watcher = threading.Thread(target=_watcher, args=(out / "logs" / f"{name}-live.log", stop, received),
                                       daemon=True)
            watcher.start()
        with CpuSampler() as sampler:
            try:
                live = {"port": 0, "rate": live_rate, **({"topics": list(topics)} if topics else {})}
                result, _ = run_graph(plant, controller, out, composed=composed,
                                      live=None if live_rate is None else live)
            finally:
                stop.set()
                if watcher is not None:
                    watcher.join(timeout=5)
        start, end = loop_window(out / "logs" / f"{name}-{'composed' if composed else 'plant'}.log")
        cpu = {n: 1000.0 * c / result.steps for n, c in sampler.cpu_between(start, end).items()}
        return result.steps / (end - start), received[0] if received else -1, cpu


def _median(runs: list[dict[str, float]], name: str) -> float:
    return statistics.median(c.get(name, 0.0) for c in runs)


def main(argv: list[str] | None = None) -> int:
    """Print the lockstep rate with and without the live view (medians, ratio)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default 2)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each kind (default 5)")
    parser.add_argument("--rate", type=float, default=100.0, help="the live view's rate (default 100 msg/s)")
    parser.add_argument("--controller", default="nftsmc_arbnn")
    parser.add_argument("--composed", action="store_true", help="the composed engine instead of 3 processes")
    parser.add_argument("--topics", default="", help="comma list: the live node's topics (default: its own)")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.repeats < 1 or args.rate <= 0:
        parser.error("--duration and --rate must be > 0, --repeats >= 1")
    off: list[float] = []
    on: list[float] = []
    cpu_off: list[dict[str, float]] = []
    cpu_on: list[dict[str, float]] = []
    received: list[int] = []
    for i in range(args.repeats):
        order = (None, args.rate) if i % 2 == 0 else (args.rate, None)
        for rate in order:
            steps_per_s, got, cpu = one_run(args.duration, args.controller, rate, args.composed,
                                            tuple(t for t in args.topics.split(",") if t))
            (off if rate is None else on).append(steps_per_s)
            (cpu_off if rate is None else cpu_on).append(cpu)
            if rate is not None:
                received.append(got)
    engine = "composed" if args.composed else "graph (3 processes)"
    print(f"live view overhead: {engine}, {args.controller}, {args.duration:g} s sim per run, recorder on, "
          f"{args.repeats} runs each, alternating")
    print(f"  without --live   median {statistics.median(off):8,.0f} steps/s   "
          f"({', '.join(f'{x:,.0f}' for x in off)})")
    print(f"  with --live      median {statistics.median(on):8,.0f} steps/s   "
          f"({', '.join(f'{x:,.0f}' for x in on)}); client received {received} messages "
          f"at {args.rate:g} msg/s per lockstep topic")
    ratio = statistics.median(on) / statistics.median(off)
    pairs = [a / b for a, b in zip(on, off, strict=True)]  # each repeat's two runs, back to back
    paired = statistics.median(pairs)
    print(f"  ratio of the medians with / without: {ratio:.3f} (slow-down {100 * (1 - ratio):.1f} %)")
    print(f"  median of the per-repeat ratios:     {paired:.3f} (slow-down {100 * (1 - paired):.1f} %; "
          f"pairs {', '.join(f'{x:.2f}' for x in pairs)}); target <= 10 %")
    # CPU per 1000 lockstep steps, loop only: what the live view costs however loaded the machine is.
    names = [n for n in (*NODES, "composed") if any(n in c for c in cpu_off + cpu_on)]
    print("  CPU s per 1000 steps during the loop (medians): "
          + ", ".join(f"{n} {_median(cpu_off, n):.3f} -> {_median(cpu_on, n):.3f}" for n in names))
    total_off = statistics.median(sum(c.values()) for c in cpu_off)
    total_on = statistics.median(sum(c.values()) for c in cpu_on)
    print(f"  all nodes: {total_off:.3f} -> {total_on:.3f} CPU s per 1000 steps "
          f"(+{100 * (total_on / total_off - 1):.1f} %; the live node itself {_median(cpu_on, 'live'):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
