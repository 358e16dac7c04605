#!/usr/bin/env python3
"""Soak: one long lockstep run through the graph, then the bag checked step by step.

Plant, controller and recorder as three processes (as ``arm-experiment`` runs them: a
domain of their own, flow control on, every process ended by its PID), 1,000,000
lockstep steps by default (100 s of simulated time). While it runs, the resident set
size of each process is sampled from ``/proc/<pid>/status`` every ``--sample-period``
wall seconds. Reported:

* lost and repeated messages per lockstep topic, from the bag (every stamp k dt for
  k < steps must be there exactly once; must be 0): /robot_joint_commands is the one
  that matters (a lost command would be a step integrated without its command);
* peak RSS of each process (VmHWM) and its growth: the mean RSS over the last tenth of
  the run against the mean over the first tenth (target under 10 %);
* steps/s of the loop (plant "graph matched" to "run complete"), and end to end.

A benchmark, not a CI test: it takes several minutes and writes a bag of about 0.9 GB
(deleted afterwards unless ``--keep``).

    python bench/soak.py [--steps 1000000] [--controller nftsmc_arbnn] [--json] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arm_controller.controllers.registry import controller_types
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import MAX_LEAD_STEPS, NODE_MODULES, write_parameter_file
from arm_controller.engines.inprocess import start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.engines.processes import ManagedProcess
from arm_controller.nodes.recorder_node import stamp_of
from arm_controller.paths import config_dir
from arm_controller.wire import LOCKSTEP_TOPICS
from arm_sim.params import to_parameters

_LOG_TIME = re.compile(r"^\[\w+\] \[(\d+\.\d+)\] \[plant\]: (.*)$")
_RSS = re.compile(r"^(VmRSS|VmHWM):\s+(\d+) kB", re.MULTILINE)


@dataclass
class Memory:
    samples: list[tuple[float, int]] = field(default_factory=list)  # (wall s, RSS kB)
    peak_kb: int = 0

    def sample(self, pid: int, now: float) -> None:
        try:
            text = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            return
        values = dict(_RSS.findall(text))
        if "VmRSS" in values:
            self.samples.append((now, int(values["VmRSS"])))
        if "VmHWM" in values:
            self.peak_kb = max(self.peak_kb, int(values["VmHWM"]))

    def growth(self, start: float, end: float) -> tuple[float, float, float]:
        """(mean RSS of the first tenth, of the last tenth [MB], growth [%]) of [start, end]."""
        tenth = (end - start) / 10.0
        first = [kb for t, kb in self.samples if start <= t <= start + tenth]
        last = [kb for t, kb in self.samples if end - tenth <= t <= end]
        if not first or not last:
            return float("nan"), float("nan"), float("nan")
        a, b = statistics.fmean(first), statistics.fmean(last)
        return a / 1024.0, b / 1024.0, 100.0 * (b - a) / a


@dataclass
class Report:
    steps: int
    controller: str
    loop_s: float
    wall_s: float
    steps_per_s: float
    bag_bytes: int
    messages: dict[str, int]
    lost: dict[str, int]
    repeated: dict[str, int]
    out_of_order: dict[str, int]
    memory: dict[str, dict[str, float]]
    exit_codes: dict[str, int | None]

    def ok(self) -> bool:
        return (not any(self.lost.values()) and not any(self.repeated.values())
                and all(m["growth_pct"] < 10.0 for m in self.memory.values()))

    def text(self) -> str:
        lines = [
            f"soak: {self.steps} lockstep steps ({self.steps * 1e-4:g} s sim) of {self.controller}: "
            f"loop {self.loop_s:.1f} s = {self.steps_per_s:.0f} steps/s; end to end {self.wall_s:.1f} s; "
            f"bag {self.bag_bytes / 1e6:.0f} MB",
            "topic                    messages   lost  repeated  out-of-order",
        ]
        for topic in self.messages:
            lines.append(f"{topic:<24} {self.messages[topic]:>8} {self.lost[topic]:>6} {self.repeated[topic]:>9} "
                         f"{self.out_of_order[topic]:>13}")
        lines.append("process     peak RSS   first tenth   last tenth   growth   exit")
        for name, m in self.memory.items():
            lines.append(f"{name:<10} {m['peak_mb']:>7.1f} MB {m['first_mb']:>9.1f} MB {m['last_mb']:>9.1f} MB "
                         f"{m['growth_pct']:>+7.2f} %   {self.exit_codes[name]}")
        lines.append("verdict: " + ("OK (no lost or repeated command, RSS growth < 10 %)" if self.ok() else "FAILED"))
        return "\n".join(lines)


def _log_times(log: Path) -> dict[str, float]:
    out: dict[str, float] = {}
    for line in log.read_text(errors="replace").splitlines():
        match = _LOG_TIME.match(line)
        if match:
            t, message = float(match.group(1)), match.group(2)
            for key in ("graph matched", "run complete"):
                if message.startswith(key):
                    out[key] = t
    return out


Counts = dict[str, int]


def check_bag(bag: Path, steps: int, dt_ns: int) -> tuple[Counts, Counts, Counts, Counts]:
    """(messages, lost, repeated, out of order) per lockstep topic, from the header stamps."""
    from rosbags.highlevel import AnyReader

    seen = {t: bytearray(steps) for t in LOCKSTEP_TOPICS}
    messages = dict.fromkeys(LOCKSTEP_TOPICS, 0)
    repeated = dict.fromkeys(LOCKSTEP_TOPICS, 0)
    disorder = dict.fromkeys(LOCKSTEP_TOPICS, 0)
    last = dict.fromkeys(LOCKSTEP_TOPICS, -1)
    foreign = 0
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in seen]
        for conn, _log_time, raw in reader.messages(connections=conns):
            topic = conn.topic
            stamp = stamp_of(raw)
            messages[topic] += 1
            k, rest = divmod(stamp, dt_ns)
            if rest or not 0 <= k < steps:
                foreign += 1
                continue
            if seen[topic][k]:
                repeated[topic] += 1
            seen[topic][k] = 1
            if k < last[topic]:
                disorder[topic] += 1
            last[topic] = k
    lost = {t: steps - sum(s) for t, s in seen.items()}
    if foreign:
        print(f"soak: {foreign} message(s) with a stamp off the step grid", file=sys.stderr)
    return messages, lost, repeated, disorder


def soak(steps: int, controller_type: str, directory: Path, sample_period: float) -> Report:
    plant = start_on_reference(load_plant(config_dir(), {"duration": steps * 1e-4}), "periodic")
    assert plant.steps == steps, (plant.steps, steps)
    controller = load_controller(config_dir(), controller_type, {})
    bag = directory / "bag"
    node_params = {
        "plant": {**to_parameters(plant), "expected_subscribers": 2, "max_lead_steps": MAX_LEAD_STEPS,
                  "progress_period": 10.0},
        "controller": to_parameters(controller),
        "recorder": {"output": str(bag), "expected_steps": steps, "expected_clock": -(-steps // 10)},
    }
    memory = {name: Memory() for name in ("plant", "controller", "recorder")}
    codes: dict[str, int | None] = {}
    started = time.monotonic()
    with DomainLease() as lease:
        procs: dict[str, ManagedProcess] = {}
        try:
            for name in ("recorder", "controller", "plant"):
                params = write_parameter_file(directory / f"{name}.yaml", name, node_params[name])
                cmd = [sys.executable, "-m", NODE_MODULES[name], "--ros-args", "--params-file", str(params)]
                log = directory / f"{name}.log"
                procs[name] = ManagedProcess(cmd, env=lease.env(), stdout=log, stderr=log)
            budget = 120.0 + steps / 500.0
            next_report = time.monotonic() + 30.0
            while procs["plant"].running() or procs["recorder"].running():
                now = time.monotonic()
                for name, proc in procs.items():
                    if proc.running():
                        memory[name].sample(proc.pid, time.time())
                if now > next_report:
                    next_report = now + 30.0
                    tail = (directory / "plant.log").read_text(errors="replace").strip().splitlines()[-1:]
                    print(f"soak: {now - started:.0f} s: {tail[0] if tail else ''}", file=sys.stderr)
                if now - started > budget:
                    print("soak: over budget, stopping", file=sys.stderr)
                    break
                if not procs["controller"].running():
                    print(f"soak: the controller exited early ({procs['controller'].returncode})", file=sys.stderr)
                    break
                time.sleep(sample_period)
        finally:
            for name in ("plant", "recorder", "controller"):
                if name in procs:
                    codes[name] = procs[name].stop()
    wall = time.monotonic() - started
    times = _log_times(directory / "plant.log")
    loop = times.get("run complete", float("nan")) - times.get("graph matched", float("nan"))
    start, end = times.get("graph matched", started), times.get("run complete", time.time())
    messages, lost, repeated, disorder = check_bag(bag, steps, plant.dt_ns)
    mem = {}
    for name, m in memory.items():
        first, last, growth = m.growth(start, end)
        mem[name] = {"peak_mb": m.peak_kb / 1024.0, "first_mb": first, "last_mb": last, "growth_pct": growth}
    return Report(
        steps=steps, controller=controller_type, loop_s=loop, wall_s=wall, steps_per_s=steps / loop,
        bag_bytes=sum(f.stat().st_size for f in bag.iterdir()), messages=messages, lost=lost, repeated=repeated,
        out_of_order=disorder, memory=mem, exit_codes=codes,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--controller", default="nftsmc_arbnn", choices=controller_types())
    parser.add_argument("--sample-period", type=float, default=0.5, help="RSS sampling period [wall s]")
    parser.add_argument("--keep", type=Path, help="keep the bag and logs in this (new) directory")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.keep is not None:
        args.keep.mkdir(parents=True)
        directory = args.keep
    else:
        directory = Path(tempfile.mkdtemp(prefix="arm-soak-"))
    try:
        report = soak(args.steps, args.controller, directory, args.sample_period)
    finally:
        if args.keep is None:
            shutil.rmtree(directory, ignore_errors=True)
    print(json.dumps(asdict(report), indent=2) if args.json else report.text())
    return 0 if report.ok() else 1


if __name__ == "__main__":
    sys.exit(main())
