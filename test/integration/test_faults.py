"""Faults and bad input against the running graph: refusals, safe actions, readable bags.

Each test starts its own short graph on a domain of its own (DomainLease), bounds every
wait, ends every process by its PID (ManagedProcess) and reads the bag back. The test
process itself plays the controller where a test needs to send bad commands (``probe``).

What each shows:
- lockstep: NaN/Inf, wrong length, unknown joint names, repeated / out-of-order /
  future stamps, undecodable bytes and unstamped Float64MultiArray commands are refused,
  counted per reason, logged at most once a second per reason, and never integrated
  (the states equal a plant stepped with the good commands only, clamped to the limit).
- realtime: the same plus stale stamps and bad Float64MultiArray commands; no applied
  torque is ever one of the bad commands.
- watchdog: a killed controller (SIGKILL) gives zero torque 50 ms after its last
  command; a stalled one (SIGSTOP) gives the damping brake, and commands resume after
  SIGCONT; both reported on /diagnostics and kept in the bag.
- lockstep with a killed controller: the run ends after command_timeout with exit 3 and
  an ERROR on /diagnostics instead of hanging.
- a recorder killed by SIGKILL leaves a bag that arm_controller.bags.recover turns into a
  complete one holding every step up to the last complete chunk, bit-identical to the
  in-process engine.
- realtime with jitter, drops, quantisation, ros2_control commands, TDE delay in time,
  effort limits in the controller and gap resets: the arm still tracks.
- bad values of the new parameters exit 2 with one line; arm-experiment reports a failed
  run (process and fault), scores the others and exits 1.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from graph_helpers import WAIT, Graph, output_lines, plant_values, probe, wait_file_size
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm_controller.bags.read import BagError, read_raw, read_run
from arm_controller.bags.recover import recover
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.paths import config_dir
from arm_controller.safety import EffortLimiter
from arm_controller.wire import diagnostics
from arm_controller.wire.cdr import JOINT_STATE, Float64MultiArrayCodec, JointStateCodec, decode
from arm_controller.wire.qos import LOCKSTEP_QOS
from arm_sim.params import to_parameters
from arm_sim.plant import ArmPlant, PlantConfig

NAMES = ("joint1", "joint2")
DT_NS = 100_000
MS = 1_000_000
BEST_EFFORT = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10, reliability=QoSReliabilityPolicy.BEST_EFFORT)
RELIABLE = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
GARBAGE = b"\x00\x01\x00\x00" + b"\xff" * 7
RUN_COMPLETE = re.compile(r"run complete: (\d+)/(\d+) steps, (\d+) command\(s\) refused(?: \(([^)]*)\))?")


def refusal_counts(log: str) -> dict[str, int]:
    match = RUN_COMPLETE.search(log)
    assert match, log
    return {k: int(v) for k, v in (item.rsplit(" ", 1) for item in (match.group(4) or "").split(", ") if item)}


def js(stamp: int, effort: tuple[float, ...], names: tuple[str, ...] = NAMES) -> bytes:
    return JointStateCodec(names).encode(stamp, (), (), effort)


def bag_messages(bag: Path, topic: str) -> list[dict]:
    return [decode(JOINT_STATE, raw) for raw in read_raw(bag, (topic,))[topic]]


def good(k: int) -> tuple[float, float]:
    return (0.8 * math.sin(0.3 * k), -0.7 * math.cos(0.2 * k))


# -- bad commands ------------------------------------------------------------------------------


def test_lockstep_refuses_bad_commands_and_integrates_only_good_ones(tmp_path: Path) -> None:
    steps = 50
    config = dataclasses.replace(PlantConfig(), duration=steps * 1e-4)
    limit = (0.5, 0.5)
    states: dict[int, dict] = {}
    codec = JointStateCodec(NAMES)
    with DomainLease() as lease, Graph(tmp_path, lease) as g, probe(lease) as node:
        pub = node.create_publisher(JointState, "robot_joint_commands", LOCKSTEP_QOS)
        arrays = node.create_publisher(Float64MultiArray, "effort_controller/commands", LOCKSTEP_QOS)

        def on_state(data: bytes) -> None:
            msg = codec.decode(data)
            s = msg["stamp"]
            if s in states:
                return  # a re-sent first state: answered once
            states[s] = msg
            k = s // DT_NS
            bad = [js(s, (math.nan, 0.1)), js(s, (0.1, math.inf)), js(s, (0.1, 0.2, 0.3)),
                   js(s, (0.1, 0.2), ("jointX", "joint2")), js(s + DT_NS, (99.0, 99.0)), GARBAGE]
            if k >= 1:
                bad.append(js(s - DT_NS, (99.0, 99.0)))  # repeated
            if k >= 2:
                bad.append(js(s - 2 * DT_NS, (99.0, 99.0)))  # out of order
            for raw in bad:
                pub.publish(raw)
            arrays.publish(Float64MultiArrayCodec(2).encode(good(k)))  # unstamped: refused in lockstep
            pub.publish(js(s, good(k)))

        node.create_subscription(JointState, "joint_states", on_state, LOCKSTEP_QOS, raw=True)
        g.start("recorder", {"output": str(tmp_path / "bag")})
        plant = g.start("plant", plant_values(config, expected_subscribers=2, effort_limit=list(limit),
                                              command_timeout=10.0))
        node.spin_until(lambda: not plant.running(), what="the plant to finish")
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.stop("recorder") == 0
    log = g.log("plant")
    counts = refusal_counts(log)
    assert {k: v for k, v in counts.items() if k != "unstamped"} == {
        "non_finite": 2 * steps, "wrong_length": steps, "unknown_joint": steps, "future": steps,
        "undecodable": steps, "repeated": steps - 1, "out_of_order": steps - 2,
    }
    assert steps - 1 <= counts["unstamped"] <= steps
    # Logged, but at most one line per reason and second.
    lines = [line for line in log.splitlines() if "refused command #" in line]
    assert len(lines) <= 2 * len(counts), lines
    # Never integrated: the states are those of a plant stepped with the (clamped) good commands only.
    reference = ArmPlant(config)
    limiter = EffortLimiter(limit)
    assert sorted(states) == [k * DT_NS for k in range(steps)]
    for k in range(steps):
        msg = states[k * DT_NS]
        q1, q2, v1, v2 = reference.state
        assert msg["position"] == (q1, q2) and msg["velocity"] == (v1, v2), k
        assert msg["effort"] == reference.applied, k
        reference.step(limiter(good(k))[0])  # type: ignore[arg-type]
    match = re.search(r"(\d+) clamped", log)
    assert match and int(match.group(1)) == sum(limiter(good(k))[1] for k in range(steps))
    # The bag is readable and holds the refusal report.
    bag = tmp_path / "bag"
    assert len(bag_messages(bag, "/joint_states")) == steps
    warnings = [d for d in diagnostics.read_bag(bag) if d["level"] == diagnostics.WARN]
    assert warnings and "refused command" in warnings[0]["message"]
    assert int(warnings[0]["values"]["refused"]) >= 1


# Wall-clock (realtime mode) tests: a loaded 2-core machine can starve the 1 kHz loop for
# tens of ms, which these tests would read as a fault. Re-run such a test before failing.
REALTIME = pytest.mark.flaky(reruns=2, reruns_delay=2)


@REALTIME
def test_realtime_refuses_bad_commands(tmp_path: Path) -> None:
    # 1.6 s at 1 kHz: the probe below answers a fraction of the states (best effort, a dozen
    # publishes from Python per state), 130-140 of 800 on a quiet 2-core machine here.
    config = dataclasses.replace(PlantConfig(), duration=1.6, enable_backlash=False)
    received: list[dict] = []
    codec = JointStateCodec(NAMES)
    arrays = Float64MultiArrayCodec(2)
    hold: dict[str, int] = {}
    sent: dict[tuple[float, float], int] = {}  # good JointState effort -> its stamp
    with DomainLease() as lease, Graph(tmp_path, lease) as g, probe(lease) as node:
        pub = node.create_publisher(JointState, "robot_joint_commands", RELIABLE)
        array_pub = node.create_publisher(Float64MultiArray, "effort_controller/commands", RELIABLE)

        def on_state(data: bytes) -> None:
            msg = codec.decode(data)
            s = msg["stamp"]
            received.append(msg)
            k = len(received)
            if k == 200:
                hold["stamp"] = s  # answer this one 30 ms late: stale
                return
            if "stamp" in hold:
                if s - hold["stamp"] < 30 * MS:
                    return
                pub.publish(js(hold.pop("stamp"), (99.0, 99.0)))
            # Commands may be lost (best effort): only a command seen applied (the state's effort)
            # is known to be accepted, so only its stamp makes a repeated / out-of-order command.
            accepted = sent.get(msg["effort"])
            if accepted is not None:
                pub.publish(js(accepted, (99.0, 99.0)))  # repeated (or out of order if a newer one came)
                pub.publish(js(accepted - 5 * MS, (99.0, 99.0)))  # out of order
            for raw in (js(s, (math.nan, 0.0)), js(s, (0.1, 0.2, 0.3)), js(s, (0.1, 0.2), ("jointX", "joint2")),
                        js(s + 10_000 * MS, (99.0, 99.0)), GARBAGE):
                pub.publish(raw)
            for raw in (arrays.encode((math.inf, 0.0)), Float64MultiArrayCodec(3).encode((0.1, 0.2, 0.3))):
                array_pub.publish(raw)
            u = (0.3 * math.sin(k / 50), 0.2 - 1e-4 * k)  # distinct at every state
            if k % 5 == 0:
                array_pub.publish(arrays.encode((u[0] * 0.5, u[1])))  # a good ros2_control command
            else:
                pub.publish(js(s, u))
                pub.publish(js(s, u))  # repeated (harmless if the first was lost: the same command)
                sent[u] = s

        node.create_subscription(JointState, "joint_states", on_state, BEST_EFFORT, raw=True)
        g.start("recorder", {"output": str(tmp_path / "bag")})
        plant = g.start("plant", plant_values(
            config, mode="realtime", expected_subscribers=2, state_reliability="reliable",
            effort_limit=[1.0, 1.0], watchdog_timeout=0.5,
        ))
        node.spin_until(lambda: not plant.running(), what="the plant to finish")
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.stop("recorder") == 0
    log = g.log("plant")
    counts = refusal_counts(log)
    n = len(received)
    assert n > 150, n  # the probe answers more slowly than 1 kHz on a loaded machine
    for reason, expected in (("non_finite", 2 * n), ("wrong_length", 2 * n), ("unknown_joint", n),
                             ("future", n), ("undecodable", n), ("out_of_order", 0.5 * n)):
        assert counts.get(reason, 0) >= 0.3 * expected, (reason, counts, n)
    assert counts.get("repeated", 0) >= 0.3 * n, counts
    assert counts.get("stale", 0) >= 1, counts
    assert "0 watchdog trip(s)" in log
    # No applied torque was ever a bad command (they would show as NaN or +-1 N m after the limit).
    applied = np.array([m["effort"] for m in bag_messages(tmp_path / "bag", "/joint_states")])
    assert len(applied) > 200 and np.isfinite(applied).all()  # the plant publishes 1600
    assert np.abs(applied).max() <= 0.3 + 1e-12, np.abs(applied).max()
    statuses = diagnostics.read_bag(tmp_path / "bag")
    assert any(s["level"] == diagnostics.WARN and "refused command" in s["message"] for s in statuses)


# -- watchdog ----------------------------------------------------------------------------------


def _realtime_graph(g: Graph, tmp_path: Path, safe_action: str, duration: float) -> tuple[PlantConfig, str]:
    plant = start_on_reference(
        dataclasses.replace(load_plant(config_dir(), {}), duration=duration, enable_backlash=False), "periodic")
    controller = load_controller(config_dir(), "nftsmc_tde", {})
    g.start("recorder", {"output": str(tmp_path / "bag")})
    g.start("controller", {**to_parameters(controller), "qos_profile": "realtime", "tde_delay_time": 0.001})
    g.start("plant", plant_values(plant, mode="realtime", expected_subscribers=2, state_reliability="reliable",
                                  safe_action=safe_action, brake_damping=[4.0, 3.0]))
    g.wait_log("plant", "graph matched")
    return plant, str(tmp_path / "bag")


def _trips(statuses: list[dict]) -> list[tuple[float, int]]:
    """(silence [ms], first safe step) of each watchdog trip on /diagnostics."""
    out = []
    for status in statuses:
        if status["level"] == diagnostics.ERROR and status["message"].startswith("watchdog:"):
            match = re.search(r"no command for ([\d.]+) ms; applying (\w+) from step (\d+)", status["message"])
            assert match, status
            out.append((float(match.group(1)), int(match.group(3))))
    assert out, statuses
    return out


@REALTIME
def test_watchdog_zero_torque_when_controller_is_killed(tmp_path: Path) -> None:
    with DomainLease() as lease, Graph(tmp_path, lease) as g:
        _realtime_graph(g, tmp_path, "zero", duration=1.0)
        time.sleep(0.4)
        g.procs["controller"].popen.send_signal(signal.SIGKILL)
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.stop("recorder") == 0
        assert g.procs["controller"].returncode == -signal.SIGKILL
    log = g.log("plant")
    assert "watchdog: no command for" in log and "watchdog trip(s)" in log
    bag = tmp_path / "bag"
    silence_ms, trip_step = _trips(diagnostics.read_bag(bag))[-1]  # (a loaded host may stall one earlier)
    assert 50.0 <= silence_ms <= 50.0 + 0.2, silence_ms  # the step the timeout falls in
    states = bag_messages(bag, "/joint_states")
    after = [m for m in states if m["stamp"] > trip_step * DT_NS]
    before = [m for m in states if m["stamp"] <= trip_step * DT_NS]
    assert len(after) > 100 and all(m["effort"] == (0.0, 0.0) for m in after)  # ~550 published
    assert any(m["effort"] != (0.0, 0.0) for m in before[-100:])
    last_command = bag_messages(bag, "/robot_joint_commands")[-1]["stamp"]
    assert 0 <= trip_step * DT_NS - last_command <= 70 * MS  # the timeout after the last command (+ latency)
    assert read_run(bag).steps > 200  # the bag stays readable and scorable


@REALTIME
def test_watchdog_brake_when_controller_stalls_then_resumes(tmp_path: Path) -> None:
    with DomainLease() as lease, Graph(tmp_path, lease) as g:
        _realtime_graph(g, tmp_path, "brake", duration=1.2)
        ctrl = g.procs["controller"].popen
        time.sleep(0.4)
        ctrl.send_signal(signal.SIGSTOP)
        time.sleep(0.3)
        ctrl.send_signal(signal.SIGCONT)
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.stop("recorder") == 0
    assert "differentiator and TDE history reset" in g.log("controller")  # the 300 ms gap
    bag = tmp_path / "bag"
    statuses = diagnostics.read_bag(bag)
    trips = _trips(statuses)
    resumed = [s for s in statuses if s["message"].startswith("watchdog: commands resumed")]
    assert len(resumed) == len(trips) and all(s["level"] == diagnostics.OK for s in resumed)
    # The stall: 300 ms without commands, the brake from 50 ms after the last one.
    stalls = [(t, int(re.search(r"at step (\d+)", r["message"]).group(1)))  # type: ignore[union-attr]
              for (_, t), r in zip(trips, resumed, strict=True)]
    trip_step, recover_step = max(stalls, key=lambda pair: pair[1] - pair[0])
    assert 2000 < recover_step - trip_step < 3500, stalls
    braked = [m for m in bag_messages(bag, "/joint_states") if trip_step * DT_NS < m["stamp"] <= recover_step * DT_NS]
    assert len(braked) > 50  # of about 250 published (a loaded recorder may lose some: KEEP_LAST)
    for m in braked:  # the brake: -D q', with q' of the step start (q' changes by a few % over one step)
        for u, v, d in zip(m["effort"], m["velocity"], (4.0, 3.0), strict=True):
            assert abs(u + d * v) < 0.02 + 0.05 * abs(d * v), (m, u, v)
    assert max(abs(m["effort"][0]) for m in braked) > 0.1  # it acted, against the motion (not against gravity)
    commands_after = [m for m in bag_messages(bag, "/robot_joint_commands") if m["stamp"] > recover_step * DT_NS]
    assert len(commands_after) > 200  # the controller took over again


def test_lockstep_missing_command_ends_run_with_report(tmp_path: Path) -> None:
    plant = start_on_reference(load_plant(config_dir(), {"duration": 1.0}), "periodic")
    controller = load_controller(config_dir(), "nftsmc", {})
    with DomainLease() as lease, Graph(tmp_path, lease) as g:
        g.start("recorder", {"output": str(tmp_path / "bag")})
        g.start("controller", to_parameters(controller))
        g.start("plant", plant_values(plant, expected_subscribers=2, max_lead_steps=500, command_timeout=1.0,
                                      progress_period=0.01))
        g.wait_log("plant", r"step [1-9]\d{3}/")  # some 1000 steps in
        g.procs["controller"].popen.send_signal(signal.SIGKILL)
        started = time.monotonic()
        assert g.wait_exit("plant") == 3, g.log("plant")
        assert time.monotonic() - started < 10.0
        assert g.stop("recorder") == 0
    (line,) = [x for x in g.log("plant").splitlines() if "run aborted" in x]
    step = int(re.search(r"no command for step (\d+)", line).group(1))  # type: ignore[union-attr]
    assert "within 1 s" in line and step < plant.steps
    bag = tmp_path / "bag"
    (status,) = diagnostics.read_bag(bag)
    assert status["level"] == diagnostics.ERROR and f"no command for step {step}" in status["message"]
    result = read_run(bag)
    assert step - 1 <= result.steps <= step + 1
    assert np.array_equal(np.round(result.time * 1e9).astype(np.int64), np.arange(result.steps) * DT_NS)


# -- recorder killed ----------------------------------------------------------------------------


def test_recorder_sigkill_leaves_a_recoverable_bag(tmp_path: Path) -> None:
    plant = start_on_reference(load_plant(config_dir(), {"duration": 1.0}), "periodic")
    controller = load_controller(config_dir(), "nftsmc_arbnn", {})
    bag = tmp_path / "bag"
    with DomainLease() as lease, Graph(tmp_path, lease) as g:
        recorder = g.start("recorder", {"output": str(bag)})
        g.start("controller", to_parameters(controller))
        g.start("plant", plant_values(plant, expected_subscribers=2, max_lead_steps=500))
        wait_file_size(lambda: sorted(bag.glob("*.mcap")), 3_200_000, recorder)  # three chunks of 1 MiB
        recorder.popen.send_signal(signal.SIGKILL)
        assert g.wait_exit("recorder") == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError):
        read_run(bag)
    out = recover(bag)
    assert out.output == tmp_path / "bag-recovered" and "EndOfFile" in out.stopped
    result = read_run(out.output)
    assert result.steps >= 3000
    # Every step up to the last complete chunk, consecutive, and what the in-process engine computes.
    counts = out.counts
    assert abs(counts["/joint_states"] - counts["/controller_state"]) <= 2
    reference = run_inprocess(dataclasses.replace(plant, duration=result.steps * 1e-4), controller)
    assert np.array_equal(result.time, reference.time)
    for name in ("position", "effort", "tde_estimate", "nn_output"):
        assert np.array_equal(result.signals[name], reference.signals[name]), name
    with AnyReader([out.output]) as reader:
        assert {c.topic for c in reader.connections} >= {"/joint_states", "/robot_joint_commands", "/controller_state"}
    from mcap.reader import make_reader

    (mcap_file,) = out.output.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None and summary.statistics.message_count == out.messages  # type: ignore[union-attr]
    # The command-line form says what it did.
    cli = subprocess.run([sys.executable, "-m", "arm_controller.cli.recover", str(bag), str(tmp_path / "again")],
                         capture_output=True, text=True, timeout=WAIT, check=False)
    assert cli.returncode == 0 and "message(s)" in cli.stdout, cli.stderr


# -- realtime end to end -------------------------------------------------------------------------


@REALTIME
def test_realtime_tracks_with_jitter_drops_and_ros2_control_commands(tmp_path: Path) -> None:
    plant = start_on_reference(load_plant(config_dir(), {"duration": 1.5}), "periodic")
    controller = load_controller(config_dir(), "nftsmc_tde", {})
    with DomainLease() as lease, Graph(tmp_path, lease) as g:
        g.start("recorder", {"output": str(tmp_path / "bag")})
        g.start("controller", {
            **to_parameters(controller), "qos_profile": "realtime", "command_interface": "effort_controller",
            "command_joints": ["joint2", "joint1"], "tde_delay_time": 0.001, "max_sample_gap": 0.0025,
            "effort_limit": [25.0, 7.5],
        })
        g.start("plant", plant_values(
            plant, mode="realtime", expected_subscribers=2, state_reliability="reliable", joints=["joint2", "joint1"],
            publish_jitter=0.0003, drop_probability=0.1, position_resolution=1e-5, velocity_resolution=1e-3,
        ))
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.stop("recorder") == 0
        assert g.stop("controller") == 0
    plant_log, ctrl_log = g.log("plant"), g.log("controller")
    assert "0 command(s) refused" in plant_log and "0 watchdog trip(s)" in plant_log
    assert "gap reset(s)" in ctrl_log and "clamped" in ctrl_log  # two drops in a row; switching peaks
    result = read_run(tmp_path / "bag")
    assert result.steps > 800  # states answered (1500 published, less 10 % dropped)
    dt = np.diff(result.time)
    assert dt.min() < 0.001 < dt.max()  # jitter and drops: irregular stamps
    effort = result.signals["effort"]
    assert (np.abs(effort) <= np.array([25.0, 7.5])).all()
    error = result.signals["position"] - result.signals["reference_position"]
    assert np.sqrt((error[len(error) // 3:] ** 2).mean(axis=0)).max() < 0.02, "lost tracking"


# -- bad parameters and the experiment ------------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "args", "names"),
    [
        ("plant", ["mode:=turbo"], ["'mode'", "turbo", "lockstep, realtime"]),
        ("plant", ["mode:=realtime", "publish_rate:=1000.0", "publish_jitter:=0.002"],
         ["'publish_jitter'", "1 / publish_rate"]),
        ("plant", ["publish_rate:=500.0"], ["'publish_rate'", "realtime plant only", "mode:=realtime"]),
        ("plant", ["mode:=realtime", "max_lead_steps:=5"], ["'max_lead_steps'", "lockstep plant only"]),
        ("plant", ["effort_limit:=[1.0, -1.0]"], ["'effort_limit'", "[0, inf)"]),
        ("controller", ["command_interface:=udp"], ["'command_interface'", "joint_state, effort_controller"]),
        ("controller", ["command_joints:=[joint1, jointX]"], ["'command_joints'", "permutation"]),
    ],
    ids=["mode", "jitter", "realtime-only", "lockstep-only", "limit", "interface", "joints"],
)
def test_bad_new_parameters_exit_2_with_one_line(module: str, args: list[str], names: list[str]) -> None:
    cmd = [sys.executable, "-m", f"arm_controller.nodes.{module}_node", "--ros-args"]
    for arg in args:
        cmd += ["-p", arg]
    with DomainLease() as lease:
        proc = subprocess.run(cmd, env=lease.env(), capture_output=True, text=True, timeout=WAIT, check=False)
    lines = output_lines(proc.stdout + proc.stderr)
    assert proc.returncode == 2 and len(lines) == 1, (proc.returncode, lines)
    for name in names:
        assert name in lines[0], (name, lines[0])


def test_experiment_reports_failed_run_and_scores_the_others(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "arm_controller.cli.experiment", "--controllers", "pid,nftsmc", "--trajectories",
           "periodic", "--duration", "0.02", "--format", "json", "--no-progress", "--output-dir", str(tmp_path),
           "--set", "pid.kp=[1000000000.0, 1000000000.0]"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 1, proc.stderr
    runs = json.loads(proc.stdout)["runs"]
    assert [r["controller"] for r in runs] == ["nftsmc"] and runs[0]["steps"] == 200
    (failure,) = [x for x in proc.stderr.splitlines() if "run failed" in x]
    assert "pid-periodic" in failure and "plant exited with status 4" in failure and "diverged" in failure
    assert "non-finite" in failure
