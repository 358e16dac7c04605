"""The controller driven by a planner: trajectory_msgs/JointTrajectory on joint_trajectory (reference: topic).

A graph (plant, controller, recorder processes on a leased domain) whose controller
follows a published JointTrajectory that samples the periodic reference every 10 ms with
positions, velocities and accelerations (a quintic per segment) gives the built-in
periodic run, within the interpolation error stated below.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from graph_helpers import Graph, plant_values, probe
from rosbags.highlevel import AnyReader
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from arm_controller.bags.read import read_run
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.graph import MAX_LEAD_STEPS
from arm_controller.engines.inprocess import run_inprocess, start_on_reference
from arm_controller.engines.isolation import DomainLease
from arm_controller.paths import config_dir
from arm_controller.trajectories import PeriodicReference
from arm_controller.wire.qos import TRAJECTORY_QOS
from arm_sim.params import to_parameters

DURATION = 0.5  # s of simulated time: 5000 lockstep steps
STEP = 0.01  # s between the published points
# Quintic Hermite interpolation of 0.5 sin / 0.5 cos between points h = 10 ms apart: the
# position error is at most max|f^(6)| / 6! (h/2)^6 = 0.5 / 720 * 0.005^6 ~ 1e-17 (so
# rounding, ~1e-16, dominates); each derivative loses about one power of h/2:
# velocity ~ 0.5 / 120 * 0.005^5 ~ 1e-14, acceleration ~ 0.5 / 24 * 0.005^4 ~ 1e-11.
# The bounds below leave a factor of 100 for rounding.
REFERENCE_BOUND = {"reference_position": 1e-13, "reference_velocity": 1e-12, "reference_acceleration": 1e-9}
# What such a reference error does to the closed loop in 0.5 s: far below 1e-9 rad.
POSITION_BOUND = 1e-9


def _point(t_ns: int, sample: tuple) -> JointTrajectoryPoint:
    p = JointTrajectoryPoint(positions=list(sample[0]), velocities=list(sample[1]), accelerations=list(sample[2]))
    p.time_from_start.sec, p.time_from_start.nanosec = divmod(t_ns, 1_000_000_000)
    return p


def periodic_trajectory(end_s: float, joints: tuple[str, ...] = ("joint1", "joint2")) -> JointTrajectory:
    """The periodic reference sampled every STEP up to ``end_s``, stamped 0 (start at the first state)."""
    ref = PeriodicReference()
    msg = JointTrajectory(joint_names=list(joints))
    for k in range(round(end_s / STEP) + 1):
        t_ns = k * round(STEP * 1e9)
        msg.points.append(_point(t_ns, ref.sample(t_ns * 1e-9)))
    return msg


def test_a_published_trajectory_sampling_the_periodic_one_gives_the_periodic_run(tmp_path: Path) -> None:
    plant = start_on_reference(load_plant(config_dir(), {"duration": DURATION}), "periodic")
    controller = load_controller(config_dir(), "nftsmc_tde", {"trajectory": "periodic"})
    builtin = run_inprocess(plant, controller)
    bag = tmp_path / "bag"
    with DomainLease() as lease, Graph(tmp_path, lease) as g, probe(lease) as node:
        pub = node.create_publisher(JointTrajectory, "joint_trajectory", TRAJECTORY_QOS)
        g.start("recorder", {"output": str(bag)})
        # The trajectory field is unused with reference: topic (aperiodic: nothing may come from it).
        g.start("controller", {**to_parameters(controller), "trajectory": "aperiodic", "reference": "topic"})
        node.spin_until(lambda: pub.get_subscription_count() >= 2, what="controller and recorder on joint_trajectory")
        pub.publish(periodic_trajectory(DURATION + 0.1))
        g.wait_log("controller", r"trajectory #1 accepted: 61 point")
        # A malformed one after it is refused and counted, and the good one goes on.
        bad = periodic_trajectory(1.0, joints=("joint1", "elbow"))
        pub.publish(bad)
        g.wait_log("controller", r"refused trajectory #1 \(unknown_joint\): joint_names \['joint1', 'elbow'\]")
        # Flow control: the run starts once the recorder has a publisher on every lockstep topic, so it
        # records the first steps' /controller_state too (without it, 34 of 5000 were lost once in CI).
        proc = g.start("plant", plant_values(plant, expected_subscribers=2, max_lead_steps=MAX_LEAD_STEPS))
        node.spin_until(lambda: not proc.running(), timeout=120.0, what="the plant to finish")
        assert g.wait_exit("plant") == 0, g.log("plant")
        assert g.stop("recorder") == 0
        assert g.stop("controller") == 0
    assert "1 trajectory(ies) followed, 1 refused (unknown_joint 1)" in g.log("controller")
    result = read_run(bag)
    assert result.steps == builtin.steps
    for name, bound in REFERENCE_BOUND.items():
        error = np.max(np.abs(result.signals[name] - builtin.signals[name]))
        assert error <= bound, (name, error)
    error = np.max(np.abs(result.signals["position"] - builtin.signals["position"]))
    assert error <= POSITION_BOUND, error
    # The recorder kept the reference messages, as they were published.
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_trajectory"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    assert [list(m.joint_names) for m in msgs] == [["joint1", "joint2"], ["joint1", "elbow"]]
    assert len(msgs[0].points) == 61 and list(msgs[0].points[3].positions) == list(
        periodic_trajectory(DURATION + 0.1).points[3].positions)
