#!/usr/bin/env python3
"""Live-view overhead: lockstep steps/s of graph runs with and without ``--live``, side by side.

Each repeat runs the same graph run (:func:`arm_controller.graph.run_graph`, recorder on)
once without the live node and once with it (``live={"port": 0, "rate": RATE}``), in
alternating order, so machine noise hits both alike. With the live view on, a WebSocket
client (the ``websockets`` package, Foxglove's protocol) connects as soon as the node
names its port, subscribes to every advertised channel and reads everything: the cost
measured is that of a live view somebody watches (the node forwards nothing while no
client is connected). The figure is the lockstep rate, steps / (wall time between the
plant's "graph matched" and "run complete" log lines, :func:`bench.graph.loop_seconds`);
the medians, their ratio and the median of the per-repeat ratios (the two runs of a
repeat are back to back, so they share the machine's load) are printed, with the
messages the client received.

    python bench/live.py [--duration 2] [--repeats 5] [--rate 100] [--composed]
"""

from __future__ import annotations

import argparse
import asyncio
import json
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

from arm_controller.experiment import load_controller, load_plant
from arm_controller.graph import run_graph
from arm_controller.paths import config_dir
from bench.graph import loop_seconds

_PORT = re.compile(r"live view on ws://[^:]+:(\d+)")
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


async def _consume(port: int, stop: threading.Event) -> int:
    """Subscribe to every channel and read until ``stop``; the data messages received."""
    received = 0
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,  # type: ignore[list-item]
                                  max_size=None) as ws:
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


def one_run(duration: float, controller_type: str, live_rate: float | None, composed: bool) -> tuple[float, int]:
    """Lockstep steps/s of one graph run, and the messages a client received (-1: no live view)."""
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
        try:
            result, _ = run_graph(plant, controller, out, composed=composed,
                                  live=None if live_rate is None else {"port": 0, "rate": live_rate})
        finally:
            stop.set()
            if watcher is not None:
                watcher.join(timeout=5)
        log = out / "logs" / f"{name}-{'composed' if composed else 'plant'}.log"
        return result.steps / loop_seconds(log), received[0] if received else -1


def main(argv: list[str] | None = None) -> int:
    """Print the lockstep rate with and without the live view (medians, ratio)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default 2)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each kind (default 5)")
    parser.add_argument("--rate", type=float, default=100.0, help="the live view's rate (default 100 msg/s)")
    parser.add_argument("--controller", default="nftsmc_arbnn")
    parser.add_argument("--composed", action="store_true", help="the composed engine instead of 3 processes")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.repeats < 1 or args.rate <= 0:
        parser.error("--duration and --rate must be > 0, --repeats >= 1")
    off: list[float] = []
    on: list[float] = []
    received: list[int] = []
    for i in range(args.repeats):
        order = (None, args.rate) if i % 2 == 0 else (args.rate, None)
        for rate in order:
            steps_per_s, got = one_run(args.duration, args.controller, rate, args.composed)
            (off if rate is None else on).append(steps_per_s)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
