#!/usr/bin/env python3
"""Real-time limits: the realtime plant at 1, 2, 5 and 10 kHz of wall-clock rate against one controller node.

For each rate and law: the plant (``mode: realtime``, ``publish_rate`` = the rate,
stamps in system time, states reliable so that none is lost on the way) and the
controller (``qos_profile: realtime``, ``reference_time: first_sample``,
``tde_delay_time`` = one sample period) as two processes on a leased domain, plus a
probe node in this process that takes the states and ``/controller_state`` (raw,
kept for after the run) and the plant's final status on ``/diagnostics``. Reported:

* latency from the state's stamp (when the plant sampled it) to the command's arrival at
  the plant, measured by the plant on its 10 kHz step grid for every command it applied
  (its final status: ``latency_median_ms``, ``latency_p99_ms``, ``latency_p999_ms``,
  ``latency_max_ms``): median, 99th, 99.9th percentile, max [ms];
* late: applied commands that came more than one sample period after their state
  (``commands_late``), and never: states published (``samples_published``) that no
  applied command answered, as shares of the states published;
* the plant's watchdog trips;
* position RMSE per joint from ``/controller_state`` (q - qd over the run), beside the
  lockstep run of the same law (in process: bitwise the graph's) at 10 kHz.

The probe takes two messages per sample in this process (states, best effort, and the
controller's state); the counts and latencies are the plant's, not the probe's, which
would miss some under load. "State lag"
(stamp -> the probe's receipt of the state) shows how late the probe itself runs.

    python bench/realtime.py [--rates 1000,2000,5000,10000] [--controllers pid,...] [--duration 20] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import re
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `arm_controller` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from arm_controller.controllers.registry import controller_types
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import NODE_MODULES, write_parameter_file
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.engines.isolation import DomainLease, apply_to_current_process, restore_env
from arm_controller.engines.processes import ManagedProcess
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import CONTROLLER_STATE, decode, decode_diagnostic_array
from arm_controller.wire.diagnostics import SIM_TIME
from arm_sim.params import to_parameters

_STAMP = struct.Struct("<iI")
BARE = "bare"  # the floor: bench/rtfloor.py's bare rclpy pair, no plant and no law
FLOOR = Path(__file__).resolve().parent / "rtfloor.py"
_DONE = re.compile(r"run complete: .*?(\d+) watchdog trip\(s\)")


@dataclass
class Row:
    controller: str
    rate_hz: float
    duration_s: float
    published: int
    answered: int
    latency_ms: dict[str, float]  # median, p99, p99.9, max
    state_lag_ms: float  # median of state stamp -> the probe's receipt of the state (the plant's own lag)
    late_share: float
    never_share: float
    watchdog_trips: int
    plant_exit: int | None  # 0: run complete; 4: the state diverged
    ended_s: float  # sim time the run ended at (its duration when complete)
    rmse: list[float]
    lockstep_rmse: list[float]
    steal_share: float = math.nan  # CPU time the hypervisor took from this VM during the cell (/proc/stat)


def _stamp(data: bytes) -> int:
    sec, nsec = _STAMP.unpack_from(data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def _floor_row(rate: float, duration: float, work: Path, code: int | None,
               arrivals: list[tuple[int, bytes]]) -> Row:
    """The ``bare`` row: bench/rtfloor.py's driver's figures (no plant, no law: no RMSE, no watchdog)."""
    nan = math.nan
    result = json.loads((work / "floor.json").read_text()) if (work / "floor.json").is_file() else {}
    published, answered = int(result.get("published", 0)), int(result.get("answered", 0))
    latency_ms = {k: float(result.get(f"latency_{key}_ms", nan))
                  for k, key in (("median", "median"), ("p99", "p99"), ("p99.9", "p999"), ("max", "max"))}
    state_lag = [(t - _stamp(d)) * 1e-6 for t, d in arrivals]
    return Row(
        controller=BARE, rate_hz=rate, duration_s=duration, published=published, answered=answered,
        latency_ms=latency_ms, state_lag_ms=float(np.median(state_lag)) if state_lag else nan,
        late_share=int(result.get("late", 0)) / published if published else nan,
        never_share=max(0, published - answered) / published if published else nan,
        watchdog_trips=0, plant_exit=code, ended_s=duration, rmse=[nan, nan], lockstep_rmse=[nan, nan])


def run_one(law: str, rate: float, duration: float, work: Path, priority: int = 0, pin: bool = False) -> Row:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
    from sensor_msgs.msg import JointState

    from arm_controller.wire.qos import DIAGNOSTICS_QOS, LOCKSTEP_QOS
    from arm_msgs.msg import ControllerState

    plant = start_on_reference(load_plant(config_dir(), {"duration": duration}), "periodic")
    controller = load_controller(config_dir(), "pid" if law == BARE else law, {"trajectory": "periodic"})
    period_ns = round(1e9 / rate)
    work.mkdir(parents=True, exist_ok=True)
    files = {
        "plant": write_parameter_file(work / "plant.yaml", "plant", {
            **to_parameters(plant), "mode": "realtime", "publish_rate": rate, "stamp_clock": "system",
            # Start once the controller *and* the probe take the states (the probe alone would start
            # the run before the controller is ready: the first states unanswered, the watchdog tripping).
            "state_reliability": "reliable", "expected_subscribers": 2, "command_max_age": 0.05,
            "thread_priority": priority, "cpu_affinity": 0 if pin else -1}),
        "controller": write_parameter_file(work / "controller.yaml", "controller", {
            **to_parameters(controller), "qos_profile": "realtime", "reference_time": "first_sample",
            "tde_delay_time": period_ns * 1e-9, "max_sample_gap": 0.05,
            "thread_priority": priority, "cpu_affinity": 1 if pin else -1}),
    }
    arrivals: list[tuple[int, bytes]] = []  # states as the probe received them
    states: list[bytes] = []
    final: dict[str, str] = {}
    with DomainLease() as lease:
        context = Context()
        previous = apply_to_current_process(lease)
        try:
            rclpy.init(context=context, domain_id=lease.domain_id)
        finally:
            restore_env(previous)
        executor = SingleThreadedExecutor(context=context)
        node = rclpy.create_node("bench_probe", context=context, start_parameter_services=False)
        executor.add_node(node)
        fast = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000, reliability=QoSReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(ControllerState, "controller_state", states.append, LOCKSTEP_QOS, raw=True)
        node.create_subscription(JointState, "joint_states", lambda d: arrivals.append((time.time_ns(), d)), fast,
                                 raw=True)

        def on_diagnostics(data: bytes) -> None:
            for status in decode_diagnostic_array(data)["status"]:
                if status[2] == "run complete" or status[2].startswith("run aborted"):
                    final.update(dict(status[4]), message=status[2])

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, DIAGNOSTICS_QOS, raw=True)
        env = lease.env()
        procs = {}
        try:
            for name in ("controller", "plant"):
                log = work / f"{name}.log"
                command = [sys.executable, "-m", NODE_MODULES[name], "--ros-args", "--params-file", str(files[name])]
                if law == BARE:  # bench/rtfloor.py's pair in the plant's and the controller's places
                    cpu = (0 if name == "plant" else 1) if pin else -1
                    command = [sys.executable, str(FLOOR), "--thread-priority", str(priority), "--cpu", str(cpu),
                               *(["--role", "echo"] if name == "controller" else
                                 ["--role", "driver", "--rate", repr(rate), "--duration", repr(duration),
                                  "--out", str(work / "floor.json")])]
                procs[name] = ManagedProcess(command, env=env, stdout=log, stderr=log)
            deadline = time.monotonic() + duration + 90.0
            while procs["plant"].running() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            end = time.monotonic() + 1.0
            while time.monotonic() < end and not final:
                executor.spin_once(timeout_sec=0.05)
        finally:
            for proc in procs.values():
                proc.stop()
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            context.try_shutdown()
    if law == BARE:
        return _floor_row(rate, duration, work, procs["plant"].returncode, arrivals)
    plant_log = (work / "plant.log").read_text(errors="replace")
    trips = _DONE.search(plant_log)
    # The plant's count; when it ended without its final status (diverged), the states the probe saw.
    published = int(final.get("samples_published", "0")) or len({_stamp(d) for _, d in arrivals})
    exit_code = procs["plant"].returncode
    # Latency and lateness as the plant measured them on its step grid (stamp -> the step the
    # command came in), for every command it applied; the probe's copies may miss some.
    answered = int(final.get("commands_applied", "0"))
    latency_ms = {k: float(final.get(f"latency_{key}_ms", "nan"))
                  for k, key in (("median", "median"), ("p99", "p99"), ("p99.9", "p999"), ("max", "max"))}
    late = int(final.get("commands_late", "0"))
    state_lag = np.array([(t - _stamp(d)) * 1e-6 for t, d in arrivals]) if arrivals else np.array([math.nan])
    msgs = [decode(CONTROLLER_STATE, d) for d in states]
    error = np.array([m["error"] for m in msgs]) if msgs else np.full((1, 2), math.nan)
    lockstep = run_inprocess(plant, controller)
    lock_error = lockstep.signals["position"] - lockstep.signals["reference_position"]
    return Row(
        controller=law, rate_hz=rate, duration_s=duration, published=published, answered=answered,
        latency_ms=latency_ms,
        state_lag_ms=float(np.median(state_lag)),
        late_share=late / published if published else math.nan,
        never_share=max(0, published - answered) / published if published else math.nan,
        watchdog_trips=int(final.get("watchdog_trips", trips.group(1) if trips else -1)),
        plant_exit=exit_code,
        ended_s=float(final.get(SIM_TIME, duration)),
        rmse=[float(x) for x in np.sqrt(np.mean(error ** 2, axis=0))],
        lockstep_rmse=[float(x) for x in np.sqrt(np.mean(lock_error ** 2, axis=0))],
    )


def _exit(row: Row) -> str:
    return f"{row.plant_exit} (t = {row.ended_s:.2f} s)" if row.plant_exit else f"{row.plant_exit}"


def _table(rows: list[Row]) -> str:
    lines = ["| law | rate [Hz] | median [ms] | p99 [ms] | p99.9 [ms] | max [ms] | state lag [ms] | steal "
             "| late | never | trips | plant exit | RMSE q1, q2 [rad] | lockstep RMSE [rad] |",  # exit 4: diverged at t
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in rows:
        lat = r.latency_ms
        lines.append(
            f"| {r.controller} | {r.rate_hz:g} | {lat['median']:.3f} | {lat['p99']:.3f} | {lat['p99.9']:.3f} "
            f"| {lat['max']:.1f} | {r.state_lag_ms:.3f} | {100 * r.steal_share:.2f} % "
            f"| {100 * r.late_share:.2f} % | {100 * r.never_share:.2f} % "
            f"| {r.watchdog_trips} | {_exit(r)} "
            f"| {r.rmse[0]:.3g}, {r.rmse[1]:.3g} | {r.lockstep_rmse[0]:.3g}, {r.lockstep_rmse[1]:.3g} |")
    return "\n".join(lines)


def _cpu_times() -> tuple[int, int]:
    """(all, steal) CPU ticks of the machine so far: a VM's vCPUs stall while the host runs others."""
    with Path("/proc/stat").open() as stat:
        ticks = [int(x) for x in stat.readline().split()[1:]]
    return sum(ticks[:8]), ticks[7]


CELL_GRACE = 180.0  # s beyond the run's duration: set-up, the lockstep run and the probe's shutdown


def _cell(law: str, rate: float, args: argparse.Namespace, work: Path) -> Row:
    """One cell in a child process, so that a probe hung in the middleware's shutdown (Fast DDS
    can block in a publisher's destructor after a node died) costs that cell, not the table."""
    work.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, __file__, "--cell", str(work), "--controllers", law, "--rates", repr(rate),
               "--duration", repr(args.duration), "--thread-priority", str(args.thread_priority),
               *(["--pin"] if args.pin else [])]
    before = _cpu_times()
    child = ManagedProcess(command, stdout=work / "cell.json", stderr=work / "cell.log")
    with contextlib.suppress(subprocess.TimeoutExpired):
        child.wait(args.duration + CELL_GRACE)
    code = child.stop()  # at once when it has ended; else SIGINT, SIGTERM, SIGKILL
    text = (work / "cell.json").read_text().strip()
    after = _cpu_times()
    steal = (after[1] - before[1]) / max(1, after[0] - before[0])
    if code == 0 and text:
        return Row(**{**json.loads(text.splitlines()[-1]), "steal_share": steal})
    print(f"realtime.py: the {law} cell at {rate:g} Hz did not finish (exit {code}; "
          f"{work / 'cell.log'})", file=sys.stderr)
    nan = math.nan
    return Row(law, rate, args.duration, 0, 0, dict.fromkeys(("median", "p99", "p99.9", "max"), nan), nan, nan,
               nan, -1, None, nan, [nan], [nan], steal)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rates", default="1000,2000,5000,10000", help="wall-clock rates [Hz], comma list")
    parser.add_argument("--controllers", default=",".join([BARE, *controller_types()[:4]]),
                        help=f"laws, comma list; '{BARE}': bare rclpy at the same rate and scheduling, the floor "
                             "(bench/rtfloor.py)")
    parser.add_argument("--duration", type=float, default=20.0, help="wall seconds per run (default 20)")
    parser.add_argument("--thread-priority", type=int, default=0,
                        help="SCHED_FIFO priority of the plant's and the controller's executor thread "
                             "(their thread_priority; 0: the normal scheduler, the default)")
    parser.add_argument("--pin", action="store_true",
                        help="pin the plant to CPU 0 and the controller to CPU 1 (their cpu_affinity)")
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    parser.add_argument("--cell", default="", help=argparse.SUPPRESS)  # internal: run one cell in this directory
    args = parser.parse_args(argv)
    rates = [float(x) for x in args.rates.split(",")]
    laws = [x.strip() for x in args.controllers.split(",")]
    unknown = [x for x in laws if x not in (BARE, *controller_types())]
    if unknown or not all(r > 0 for r in rates) or not args.duration > 0:
        print(f"realtime.py: bad --controllers {unknown} / --rates / --duration", file=sys.stderr)
        return 2
    if args.cell:  # one cell, in a process of its own (see _cell)
        row = run_one(laws[0], rates[0], args.duration, Path(args.cell), args.thread_priority, args.pin)
        print(json.dumps(asdict(row)))
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="realtime-bench-") as tmp:
        for law in laws:
            for rate in rates:
                row = _cell(law, rate, args, Path(tmp) / f"{law}-{rate:g}")
                rows.append(row)
                if not args.json:
                    print(f"{law} at {rate:g} Hz: median {row.latency_ms['median']:.3f} ms, late "
                          f"{100 * row.late_share:.2f} %, never {100 * row.never_share:.2f} %, state lag "
                          f"{row.state_lag_ms:.3f} ms", file=sys.stderr)
    if args.json:
        print(json.dumps({"duration_s": args.duration, "rows": [asdict(r) for r in rows]}, indent=2))
    else:
        print(_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
